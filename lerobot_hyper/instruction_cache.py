"""Per-instruction caches: frozen text features, and anything generated once per distinct instruction.

Training batches hold many samples of few instructions, so work that depends only on the instruction (text
encoding, weight generation) is done once per distinct instruction and gathered back to the samples.
"""

from collections.abc import Callable, Iterable

import torch

from .text_encoders import EncodedText, FrozenTextEncoder


def unique_instructions(tasks: list[str], field_name: str = "task") -> tuple[list[str], torch.Tensor]:
    """Distinct instructions in first-seen order and, per sample, the index of its instruction."""
    if tasks is None:
        raise ValueError(f"The batch has no '{field_name}' entry: every frame needs its instruction string.")
    if isinstance(tasks, str):
        tasks = [tasks]
    index_of: dict[str, int] = {}
    inverse = []
    for position, task in enumerate(tasks):
        if not isinstance(task, str) or not task.strip():
            raise ValueError(
                f"'{field_name}' of sample {position} is {task!r}: expected a non-empty instruction string "
                "(LeRobotDataset frames carry it from meta/tasks.parquet; envs provide it via "
                "task_description)."
            )
        inverse.append(index_of.setdefault(task, len(index_of)))
    return list(index_of), torch.tensor(inverse, dtype=torch.long)


class TextFeatureCache:
    """Frozen text features per instruction, padded together on request. The encoder loads on first use."""

    def __init__(self, encoder_factory: Callable[[], FrozenTextEncoder]):
        self._encoder_factory = encoder_factory
        self._encoder: FrozenTextEncoder | None = None
        self._features: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}

    @property
    def encoder(self) -> FrozenTextEncoder:
        if self._encoder is None:
            self._encoder = self._encoder_factory()
        return self._encoder

    def _fill(self, instructions: Iterable[str]) -> None:
        # One instruction at a time: a padded batch rounds differently with its length and company, and the
        # features must not depend on which batch an instruction first appeared in (DDP ranks see other
        # batches).
        for text in dict.fromkeys(instructions):
            if text not in self._features:
                encoded = self.encoder.encode([text])
                self._features[text] = (encoded.tokens[0], encoded.mask[0])

    def __call__(self, instructions: list[str], device: torch.device | str) -> EncodedText:
        self._fill(instructions)
        tokens = torch.nn.utils.rnn.pad_sequence(
            [self._features[t][0] for t in instructions], batch_first=True
        )
        mask = torch.nn.utils.rnn.pad_sequence([self._features[t][1] for t in instructions], batch_first=True)
        return EncodedText(tokens=tokens.to(device), mask=mask.to(device))


def parameters_fingerprint(module: torch.nn.Module) -> tuple[int, ...]:
    """Changes whenever any parameter is modified in place (optimiser step, load_state_dict, copy_)."""
    return tuple(p._version for p in module.parameters())


class GeneratedCache:
    """Values generated per instruction at inference, dropped as soon as the generating module's weights
    change."""

    def __init__(self):
        self._values: dict[str, object] = {}
        self._fingerprint: tuple[int, ...] | None = None

    def get_or_create(self, module: torch.nn.Module, instruction: str, create: Callable[[], object]):
        fingerprint = parameters_fingerprint(module)
        if fingerprint != self._fingerprint:
            self._values.clear()
            self._fingerprint = fingerprint
        if instruction not in self._values:
            self._values[instruction] = create()
        return self._values[instruction]

    def clear(self) -> None:
        self._values.clear()
        self._fingerprint = None

    def __len__(self) -> int:
        return len(self._values)
