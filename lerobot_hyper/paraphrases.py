"""Paraphrase sets: per task, its instruction, the paraphrases training draws from and held-out (unseen) ones.

The language-variation protocol of DeTaCH (paper Sec. 4.4, App. A.7.1 and A.9.9): training replaces each
sampled frame's instruction by a paraphrase drawn from its task's pool, and evaluation gives the policy
paraphrases it never saw. A set is a JSON file:

    {"about": "free text (optional)",
     "tasks": {"<task name>": {"instruction": "<the instruction frames and envs carry>",
                              "train": ["<paraphrase>", ...], "unseen": ["<paraphrase>", ...]}, ...}}

Loading checks that no paraphrase repeats its own instruction, another task's instruction or any other
paraphrase, compared after case folding and dropping punctuation (so train and unseen are disjoint). Tasks
may share an instruction (LeRobot 0.4 describes push-v3 and push-back-v3 alike): frames carry only the
instruction, so such tasks share one training pool.

Shipped sets are named in `SHIPPED_SETS` (`metaworld`: every Meta-World v3 task of MT50, 20 training and 5
unseen paraphrases each, `lerobot_hyper_envs/metaworld/paraphrases.json`); anything else is read as a path.
"""

import json
import re
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

import torch

# name -> (package, resource) of the sets shipped as package data.
SHIPPED_SETS: dict[str, tuple[str, str]] = {"metaworld": ("lerobot_hyper_envs.metaworld", "paraphrases.json")}


def normalized(text: str) -> str:
    """The form in which two strings count as the same: case-folded, punctuation and extra spaces dropped."""
    return " ".join(re.sub(r"[^\w\s]", " ", text.casefold()).split())


@dataclass(frozen=True)
class TaskParaphrases:
    instruction: str
    train: tuple[str, ...]
    unseen: tuple[str, ...]


class ParaphraseSet:
    """The tasks of one paraphrase file, checked (see the module docstring); `source` names it in errors."""

    def __init__(self, tasks: dict[str, TaskParaphrases], source: str):
        self.tasks = tasks
        self.source = source
        owner: dict[str, str] = {}  # normalised paraphrase -> "task (split)"
        for name, entry in tasks.items():
            for split in ("train", "unseen"):
                for text in getattr(entry, split):
                    key = normalized(text)
                    if key in owner:
                        raise ValueError(
                            f"{source}: {name}'s {split} paraphrase {text!r} repeats {owner[key]}'s "
                            "paraphrase."
                        )
                    owner[key] = f"{name} ({split})"
        for name, entry in tasks.items():
            if normalized(entry.instruction) in owner:
                raise ValueError(
                    f"{source}: {owner[normalized(entry.instruction)]} has a paraphrase equal to the "
                    f"instruction of {name}, {entry.instruction!r}."
                )
        self._pools: dict[str, tuple[str, ...]] = {}
        for entry in tasks.values():
            pool = self._pools.get(entry.instruction, (entry.instruction,))
            self._pools[entry.instruction] = pool + entry.train

    @classmethod
    def from_json(cls, text: str, source: str) -> "ParaphraseSet":
        try:
            document = json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(f"{source} is not valid JSON: {err}") from err
        tasks = document.get("tasks") if isinstance(document, dict) else None
        if not isinstance(tasks, dict) or not tasks:
            raise ValueError(f'{source}: expected an object with a non-empty "tasks" object {{task: entry}}.')
        parsed = {}
        for name, entry in tasks.items():
            fields = {"instruction": str, "train": list, "unseen": list}
            if not isinstance(entry, dict) or any(not isinstance(entry.get(k), t) for k, t in fields.items()):
                raise ValueError(
                    f'{source}: task {name!r} must be {{"instruction": str, "train": [str, ...], '
                    f'"unseen": [str, ...]}}, got {entry!r:.200}.'
                )
            instruction, train, unseen = entry["instruction"], tuple(entry["train"]), tuple(entry["unseen"])
            if any(not isinstance(s, str) or not s.strip() for s in (instruction, *train, *unseen)):
                raise ValueError(
                    f"{source}: task {name!r} holds an empty or non-string instruction or paraphrase."
                )
            parsed[name] = TaskParaphrases(instruction, train, unseen)
        return cls(parsed, source)

    def task(self, name: str, field: str) -> TaskParaphrases:
        if name not in self.tasks:
            raise ValueError(
                f"{field}: the paraphrase set {self.source} has no task {name!r}; it has "
                f"{sorted(self.tasks)}."
            )
        return self.tasks[name]

    def training_pool(self, instruction: str, field: str) -> tuple[str, ...]:
        """The instruction and the training paraphrases of every task with that instruction."""
        if instruction not in self._pools:
            raise ValueError(
                f"{field}: the instruction {instruction!r} is not in the paraphrase set {self.source}; its "
                f"instructions: {sorted(self._pools)}."
            )
        return self._pools[instruction]


@lru_cache
def load_paraphrase_set(name_or_path: str, field: str) -> ParaphraseSet:
    """A shipped set by name (`SHIPPED_SETS`) or a JSON file by path; errors name `field`, the option."""
    if name_or_path in SHIPPED_SETS:
        package, resource = SHIPPED_SETS[name_or_path]
        text = files(package).joinpath(resource).read_text(encoding="utf-8")
        return ParaphraseSet.from_json(text, source=f"'{name_or_path}' ({package}/{resource})")
    path = Path(name_or_path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(
            f"{field}={name_or_path!r} is neither a shipped paraphrase set ({', '.join(SHIPPED_SETS)}) nor a "
            "JSON file (see lerobot_hyper/paraphrases.py for the format)."
        )
    return ParaphraseSet.from_json(path.read_text(encoding="utf-8"), source=str(path))


class ParaphraseSampler:
    """Replaces each instruction of a training batch by a paraphrase drawn uniformly from its training pool
    (the instruction included), with torch's global generator: reproducible under LeRobot's `set_seed`, and
    resumed with the training state's saved RNG state.

    `per_batch=None` draws for every sample independently (the paper's protocol, App. A.7.1). A hypernetwork
    generates once per distinct instruction of a batch, so those draws multiply its work (MT10 at batch 256:
    about 155 distinct strings instead of 10). `per_batch=k` first draws k distinct paraphrases of each
    instruction, then each sample one of those: every sample's paraphrase is still uniform over its pool, but
    a batch holds at most k paraphrases per instruction.
    """

    def __init__(self, paraphrases: ParaphraseSet, field: str, per_batch: int | None = None):
        self.paraphrases = paraphrases
        self.field = field
        self.per_batch = per_batch

    def __call__(self, instructions: list[str], inverse: torch.Tensor) -> list[str]:
        """Per sample k, a paraphrase of `instructions[inverse[k]]` (the distinct instructions of a batch)."""
        pools = [self.paraphrases.training_pool(text, self.field) for text in instructions]
        if self.per_batch is None:
            candidates = [torch.arange(len(pool)) for pool in pools]
        else:
            candidates = [torch.randperm(len(pool))[: self.per_batch] for pool in pools]
        picks = torch.empty(len(inverse), dtype=torch.long)
        for u, choices in enumerate(candidates):
            samples = inverse == u
            picks[samples] = choices[torch.randint(len(choices), (int(samples.sum()),))]
        return [pools[u][pick] for u, pick in zip(inverse.tolist(), picks.tolist(), strict=True)]
