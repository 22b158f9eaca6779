"""Writes a policy zoo folder (`lerobot_policy_hyper.gen_hyprl.zoo.format`), so that an interrupted build
resumes.

What a build leaves on disk at any moment:

    build.json            the build's configuration; `--resume=true` continues only the same build
    .build_journal        every path the build created, written before the path is: what a resume may remove
    manifest.json         the tasks finished so far (`completed_tasks`) and their policies; rewritten
                          atomically after each task, so an interrupted build stays loadable
    policies/...          one file per policy, each written atomically
    rollouts_by_task/<t>  each finished task's rollouts (a LeRobotDataset; `<t>.partial` while being recorded)
    rollouts/             all tasks' rollouts in one LeRobotDataset, written at the end
                          (`rollouts.partial` first)

A resumed build keeps the finished tasks, and removes what the interrupted one created but did not finish
(journalled paths the manifest does not reference): nothing it did not create is ever removed or overwritten.
"""

import json
import logging
import re
import shutil
from collections.abc import Mapping
from pathlib import Path

import torch
from huggingface_hub import HfApi
from lerobot.datasets.aggregate import aggregate_datasets
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from safetensors.torch import load_file, save_file
from torch import Tensor

from lerobot_hyper.deprecated_flags import renamed_settings
from lerobot_hyper.files import atomic_path, write_text_atomically
from lerobot_hyper.target_mlp import GeneratedWeights, check_weights_match
from lerobot_policy_hyper.gen_hyprl.zoo.format import (
    MANIFEST_NAME,
    NORMALIZATION_NAME,
    ROLLOUTS_NAME,
    ZooArchitecture,
    ZooArchitectureError,
    ZooEntry,
    ZooManifest,
    weights_to_tensors,
)

BUILD_NAME = "build.json"
JOURNAL_NAME = ".build_journal"
ROLLOUT_PARTS = "rollouts_by_task"
PARTIAL_SUFFIX = ".partial"
# Written once and never referenced by the manifest; a resume keeps them (a warm start folder is complete by
# construction: it is renamed into place only once fully written).
KEPT_NAMES = (BUILD_NAME, JOURNAL_NAME, MANIFEST_NAME, NORMALIZATION_NAME)


class ZooResumeError(ValueError):
    """`--resume=true` cannot continue the folder's build."""


def _flat(settings: dict, prefix: str = "") -> dict:
    """Nested settings as {"env.task": ...}: a refused resume names the settings that differ, not whole
    groups."""
    flat = {}
    for key, value in settings.items():
        if isinstance(value, dict) and value:
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_")[:80] or "task"


class ZooWriter:
    """Builds (or resumes) a zoo folder task by task: `start_task`, `add` per policy, `complete_task`,
    `finish`."""

    def __init__(
        self,
        root: Path,
        architecture: ZooArchitecture,
        input_mean: Tensor,
        input_std: Tensor,
        tasks: list[str],
        build_config: dict,
        resume: bool,
        task_parameter_pattern: str | None = None,
        rollout_features: dict | None = None,
        fps: int | None = None,
        post_success_steps: int = 0,
        kept_folders: tuple[str, ...] = (),
        deprecated_flags: Mapping[str, str] | None = None,
    ):
        """`deprecated_flags`: {old flag: new flag} of the build's CLI; a resumed build.json written under the
        old names is read under the new ones."""
        self.root = Path(root)
        self.deprecated_flags = deprecated_flags or {}
        if input_mean.shape != (architecture.dims[0],) or input_std.shape != (architecture.dims[0],):
            raise ZooArchitectureError(
                f"Input normalisation of shape {tuple(input_mean.shape)} does not fit "
                f"dims[0]={architecture.dims[0]}."
            )
        self.rollout_features, self.fps = rollout_features, fps
        self.kept_folders = kept_folders
        self._folders = {task: f"{i:03d}_{_slug(task)}" for i, task in enumerate(tasks)}
        self._pending: list[ZooEntry] = []
        self._task: str | None = None
        self._part: LeRobotDataset | None = None
        journal = self.root / JOURNAL_NAME
        self._journalled = set(journal.read_text().splitlines()) if resume and journal.exists() else set()
        if resume:
            self.manifest = self._resume(architecture, input_mean, input_std, tasks, build_config)
        else:
            if self.root.exists() and any(self.root.iterdir()):
                raise FileExistsError(
                    f"--output_dir={self.root} exists and is not empty; pass a new directory, or "
                    "--resume=true to continue an interrupted build there."
                )
            self.root.mkdir(parents=True, exist_ok=True)
            self.created_path(JOURNAL_NAME)
            self._write_json(BUILD_NAME, build_config)
            with self._atomic(NORMALIZATION_NAME) as tmp:
                save_file(
                    {"mean": input_mean.float().contiguous(), "std": input_std.float().contiguous()}, str(tmp)
                )
            self.manifest = ZooManifest(
                architecture,
                task_parameter_pattern=task_parameter_pattern,
                tasks=list(tasks),
                post_success_steps=post_success_steps,
            )
            self.write_manifest()

    # ---- paths the build creates
    # --------------------------------------------------------------------------------
    def created_path(self, relative: str) -> Path:
        """Record `relative` as created by this build (before creating it) and return its path.

        Refuses a path that exists without being in the journal: that file is not this build's to overwrite.
        """
        path = self.root / relative
        if relative not in self._journalled:
            if path.exists():
                raise FileExistsError(
                    f"{path} exists and was not written by this zoo build; move it away first."
                )
            with open(self.root / JOURNAL_NAME, "a") as journal:
                journal.write(relative + "\n")
            self._journalled.add(relative)
        return path

    def _atomic(self, relative: str):
        return atomic_path(self.created_path(relative))

    def _write_json(self, relative: str, data: dict) -> None:
        with self._atomic(relative) as tmp:
            tmp.write_text(json.dumps(data, indent=2))

    def write_manifest(self) -> None:
        write_text_atomically(self.root / MANIFEST_NAME, json.dumps(self.manifest.to_dict(), indent=2))

    # ---- resuming
    # -----------------------------------------------------------------------------------------------
    def _resume(
        self,
        architecture: ZooArchitecture,
        input_mean: Tensor,
        input_std: Tensor,
        tasks: list[str],
        build_config: dict,
    ) -> ZooManifest:
        missing = [
            name
            for name in (BUILD_NAME, MANIFEST_NAME, NORMALIZATION_NAME)
            if not (self.root / name).is_file()
        ]
        if missing:
            raise ZooResumeError(
                f"--resume=true: {self.root} holds no zoo build to resume (no {', '.join(missing)}); "
                "start a build there without --resume."
            )
        saved = renamed_settings(
            _flat(json.loads((self.root / BUILD_NAME).read_text())), self.deprecated_flags
        )
        wanted = _flat(build_config)
        changed = sorted(k for k in set(saved) | set(wanted) if saved.get(k) != wanted.get(k))
        if changed:
            details = "; ".join(f"{k}: {saved.get(k)!r} -> {wanted.get(k)!r}" for k in changed)
            raise ZooResumeError(
                f"--resume=true: {self.root} was built with other settings ({details}); resume it "
                "with the command that started it, or build into a new --output_dir."
            )
        manifest = ZooManifest.from_dict(json.loads((self.root / MANIFEST_NAME).read_text()))
        normalization = load_file(str(self.root / NORMALIZATION_NAME))
        if (
            manifest.architecture != architecture
            or manifest.tasks != list(tasks)
            or not torch.equal(normalization["mean"], input_mean.float())
            or not torch.equal(normalization["std"], input_std.float())
        ):
            raise ZooResumeError(
                f"--resume=true: the zoo in {self.root} has another architecture, task list or input "
                "normalisation than this build computes (were its demos changed?)."
            )
        self._remove_orphans(manifest)
        logging.info(
            f"Resuming the zoo build in {self.root}: {len(manifest.completed_tasks)} of {len(tasks)} tasks "
            f"done ({len(manifest.entries)} policies kept)"
        )
        return manifest

    def _remove_orphans(self, manifest: ZooManifest) -> None:
        referenced = {entry.file for entry in manifest.entries}
        referenced |= {f"{ROLLOUT_PARTS}/{self._folders[task]}" for task in manifest.completed_tasks}
        if manifest.rollouts is not None:
            referenced.add(manifest.rollouts)
        kept = set(KEPT_NAMES) | set(self.kept_folders)
        for relative in sorted(self._journalled - referenced - kept):
            path = self.root / relative
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
            else:
                continue
            logging.info(f"Removed {path}, left unfinished by the interrupted build")

    # ---- writing
    # ------------------------------------------------------------------------------------------------
    def is_completed(self, task: str) -> bool:
        return task in self.manifest.completed_tasks

    @property
    def complete(self) -> bool:
        return self.manifest.complete

    @property
    def committed_rollouts(self) -> int:
        """Rollout episodes of the finished tasks: where the open task's episodes start in the final
        dataset."""
        return sum(len(entry.rollout_episodes) for entry in self.manifest.entries)

    def start_task(self, task: str) -> LeRobotDataset | None:
        """Begin `task`; returns the dataset its policies' rollouts go to (None if the build records none)."""
        if self._task is not None:
            raise RuntimeError(f"Task {self._task!r} is still open; complete it first.")
        self._task, self._pending = task, []
        if self.rollout_features is None:
            return None
        relative = f"{ROLLOUT_PARTS}/{self._folders[task]}{PARTIAL_SUFFIX}"
        self._part = LeRobotDataset.create(
            repo_id=f"local/{self.root.name}_rollouts_{self._folders[task]}",
            fps=self.fps,
            root=self.created_path(relative),
            features=self.rollout_features,
            use_videos=False,
        )
        return self._part

    def add(self, weights: GeneratedWeights, rollout_episodes: list[int] = (), **record) -> ZooEntry:
        """Write one policy of the open task; `rollout_episodes` are its episodes in the task's rollouts
        dataset."""
        task = record["task"]
        if task != self._task:
            raise RuntimeError(f"add() for task {task!r} while task {self._task!r} is open.")
        check_weights_match(weights, self.manifest.architecture.shape, what=f"zoo policy of task {task!r}")
        relative = f"policies/{self._folders[task]}/seed{record['seed']}_step{record['step']:08d}.safetensors"
        with self._atomic(relative) as tmp:
            save_file(weights_to_tensors(weights), str(tmp))
        entry = ZooEntry(file=relative, rollout_episodes=list(rollout_episodes), **record)
        self._pending.append(entry)
        return entry

    def complete_task(self) -> None:
        """Commit the open task: its rollouts dataset moves into place, then the manifest lists its
        policies."""
        task, offset = self._task, self.committed_rollouts
        if self._part is not None:
            self._part.finalize()
            part = Path(self._part.root)
            part.rename(self.created_path(f"{ROLLOUT_PARTS}/{self._folders[task]}"))
            self._part = None
        for entry in self._pending:  # episode indices in the final dataset, where tasks follow in build order
            entry.rollout_episodes = [offset + e for e in entry.rollout_episodes]
        self.manifest.entries += self._pending
        self.manifest.completed_tasks.append(task)
        self.write_manifest()
        self._task, self._pending = None, []

    def finish(self) -> None:
        """After the last task: all tasks' rollouts into the one dataset the zoo's training reads."""
        parts = [self.root / ROLLOUT_PARTS / self._folders[task] for task in self.manifest.completed_tasks]
        if self.rollout_features is None or self.manifest.rollouts is not None or not parts:
            return
        staging = self.created_path(ROLLOUTS_NAME + PARTIAL_SUFFIX)
        repo_id = f"local/{self.root.name}_rollouts"
        aggregate_datasets(
            repo_ids=[f"local/{self.root.name}_rollouts_{part.name}" for part in parts],
            aggr_repo_id=repo_id,
            roots=parts,
            aggr_root=staging,
        )
        staging.rename(self.created_path(ROLLOUTS_NAME))
        self.manifest.rollouts, self.manifest.rollouts_repo_id = ROLLOUTS_NAME, repo_id
        self.write_manifest()
        for part in parts:  # copied into rollouts/
            shutil.rmtree(part)
        if not any((self.root / ROLLOUT_PARTS).iterdir()):
            (self.root / ROLLOUT_PARTS).rmdir()


def push_zoo_to_hub(root: Path, repo_id: str, private: bool = False) -> str:
    """Upload a zoo folder as a Hub dataset repo; `PolicyZoo(repo_id)` reads it back. The build's own
    bookkeeping (build.json, its journal) stays local."""
    api = HfApi()
    api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
    commit = api.upload_folder(
        folder_path=str(root),
        repo_id=repo_id,
        repo_type="dataset",
        commit_message="Upload policy zoo",
        ignore_patterns=[BUILD_NAME, JOURNAL_NAME],
    )
    return commit.commit_url
