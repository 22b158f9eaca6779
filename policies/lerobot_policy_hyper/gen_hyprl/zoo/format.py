"""The policy zoo on disk: a manifest plus one safetensors file per policy, readable from a folder or the Hub.

Layout of a zoo folder (also the layout of its Hub dataset repo):

    manifest.json                      architecture, task-parameter pattern, the tasks, one record per policy
    input_normalization.safetensors    `mean`, `std` of the featurised observation (part of the architecture)
    policies/<task>/seed<s>_step<n>.safetensors   `layer_<i>`: rows [W | b] of layer i, (out, in + 1)
    rollouts/                          a LeRobotDataset: each policy's own rollouts
    (`ZooEntry.rollout_episodes`)

Every policy of a zoo is an MLP of the one architecture in the manifest; loading checks each file against it.
Paths in a manifest are relative and must stay inside the zoo folder: a downloaded zoo cannot make the loader
read any other file. `lerobot-hyper-zoo` (`lerobot_hyper_envs.zoo`) builds zoos; this module only reads them.
"""

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import torch
from safetensors.torch import load_file
from torch import Tensor

from lerobot_hyper.errors import ConfigPathError
from lerobot_hyper.hub import local_snapshot
from lerobot_hyper.target_mlp import ACTIVATIONS, GeneratedWeights, MLPShape, check_weights_match

MANIFEST_NAME = "manifest.json"
NORMALIZATION_NAME = "input_normalization.safetensors"
ROLLOUTS_NAME = "rollouts"
FORMAT_VERSION = 2
READABLE_FORMAT_VERSIONS = (1, 2)  # version 1: no rollouts, no task list
OUTPUT_ACTIVATIONS = ("tanh", "identity")


class UnsafeZooPathError(ValueError):
    """A manifest names a file outside its zoo folder."""


def contained_path(root: Path, relative: str, what: str) -> Path:
    """`root / relative`, refused unless `relative` is a relative path that stays inside `root`."""
    parts = PurePosixPath(relative).parts
    if not relative or PurePosixPath(relative).is_absolute() or Path(relative).is_absolute() or ".." in parts:
        raise UnsafeZooPathError(
            f"{what}={relative!r} in {root / MANIFEST_NAME}: expected a relative path inside the zoo folder "
            "(no '..', not absolute); a zoo's files must stay inside it."
        )
    path = root / relative
    if not path.resolve().is_relative_to(root.resolve()):
        raise UnsafeZooPathError(
            f"{what}={relative!r} in {root / MANIFEST_NAME} resolves to {path.resolve()}, outside the zoo "
            "folder "
            f"{root.resolve()} (a symbolic link?); a zoo's files must stay inside it."
        )
    return path


class ZooArchitectureError(ValueError):
    """A zoo policy does not have the zoo's (or the generator's) architecture."""


class MissingZooTaskError(KeyError):
    """A task the generator must learn or act on has no policy in the zoo."""

    def __str__(self) -> str:  # KeyError would print the message with quotes
        return str(self.args[0])


@dataclass(frozen=True)
class ZooArchitecture:
    """The fixed policy architecture of a zoo: observation featuriser + MLP (`lerobot_hyper.target_mlp`
    layout)."""

    # MLP widths; dims[0] is the featuriser's output size, dims[-1] the action size.
    dims: tuple[int, ...]
    # Flat observation vectors concatenated after the image, in this order.
    state_keys: tuple[str, ...]
    # Camera key, or None for state-only policies. The image is resized to image_size x image_size and
    # flattened.
    image_key: str | None = None
    image_size: int = 0
    activation: str = "relu"
    # "tanh" keeps actions in [-1, 1] (SAC's squashed mean, clipped expert actions for BC).
    output_activation: str = "tanh"

    def __post_init__(self):
        object.__setattr__(self, "dims", tuple(self.dims))
        object.__setattr__(self, "state_keys", tuple(self.state_keys))
        if len(self.dims) < 2:
            raise ZooArchitectureError(f"dims={self.dims}: an MLP needs at least input and output sizes.")
        if self.activation not in ACTIVATIONS:
            raise ZooArchitectureError(
                f"activation={self.activation!r}: expected one of {sorted(ACTIVATIONS)}."
            )
        if self.output_activation not in OUTPUT_ACTIVATIONS:
            raise ZooArchitectureError(
                f"output_activation={self.output_activation!r}: expected one of {OUTPUT_ACTIVATIONS}."
            )
        if (self.image_key is None) != (self.image_size == 0):
            raise ZooArchitectureError(
                f"image_key={self.image_key!r} with image_size={self.image_size}: give both or neither."
            )

    @property
    def shape(self) -> MLPShape:
        return MLPShape(self.dims)

    @property
    def observation_keys(self) -> list[str]:
        """The batch keys a policy of this architecture reads, image first."""
        return ([self.image_key] if self.image_key else []) + list(self.state_keys)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ZooArchitecture":
        return cls(**data)


@dataclass
class ZooEntry:
    """One policy of the zoo and what is known about it."""

    file: str  # relative to the zoo root
    task: str  # short task name: a Meta-World env name, a Cheetah-Vel task index, or the instruction itself
    instruction: str  # the LeRobot `task` string of that task (dataset frames and env `task_description`)
    source: str  # "bc" or "sac"
    seed: int
    step: int  # training step of the checkpoint
    task_parameter: float | None = None  # e.g. the target velocity of Cheetah-Vel
    success: float | None = None  # measured success rate in the simulator, if measured
    mean_return: float | None = None  # measured average return, if measured
    # Episode indices, in the zoo's rollouts dataset, of this policy's own rollouts: the trajectories whose
    # behaviour embedding Gen-HypRL pairs with this policy's parameters.
    rollout_episodes: list[int] = field(default_factory=list)


@dataclass
class ZooManifest:
    architecture: ZooArchitecture
    entries: list[ZooEntry] = field(default_factory=list)
    # Regex with one group that reads the task parameter from an instruction (unseen tasks of a parametric
    # family).
    task_parameter_pattern: str | None = None
    # The tasks the build was asked for, and those whose policies and rollouts are all written (in build
    # order).
    tasks: list[str] = field(default_factory=list)
    completed_tasks: list[str] = field(default_factory=list)
    # Folder of the rollouts LeRobotDataset (relative to the zoo root) and its repo id; None without rollouts.
    rollouts: str | None = None
    rollouts_repo_id: str | None = None
    # States recorded after the success step in each rollout (the post-success states of the paper's Eq. 2).
    post_success_steps: int = 0
    format_version: int = FORMAT_VERSION

    @property
    def complete(self) -> bool:
        """Every task built (and the rollouts dataset written, if the zoo has rollouts)."""
        has_rollouts = any(entry.rollout_episodes for entry in self.entries)
        return self.completed_tasks == self.tasks and (self.rollouts is not None or not has_rollouts)

    def to_dict(self) -> dict:
        data = dataclasses.asdict(self)
        data["architecture"] = self.architecture.to_dict()
        return {"format_version": data.pop("format_version"), **data}

    @classmethod
    def from_dict(cls, data: dict) -> "ZooManifest":
        version = data.get("format_version")
        if version not in READABLE_FORMAT_VERSIONS:
            raise ValueError(f"Zoo format_version={version}; this code reads {READABLE_FORMAT_VERSIONS}.")
        entries = [ZooEntry(**entry) for entry in data["entries"]]
        # Version 1 zoos were complete when their manifest was written; their tasks are those of their
        # entries.
        built = list(dict.fromkeys(entry.task for entry in entries))
        return cls(
            architecture=ZooArchitecture.from_dict(data["architecture"]),
            entries=entries,
            task_parameter_pattern=data.get("task_parameter_pattern"),
            tasks=data.get("tasks", built),
            completed_tasks=data.get("completed_tasks", built),
            rollouts=data.get("rollouts"),
            rollouts_repo_id=data.get("rollouts_repo_id"),
            post_success_steps=data.get("post_success_steps", 0),
        )


def weights_to_tensors(weights: GeneratedWeights) -> dict[str, Tensor]:
    """(1, out, in + 1) or (out, in + 1) rows per layer -> the tensors of one policy file."""
    return {
        f"layer_{i}": rows.detach().reshape(rows.shape[-2:]).contiguous().cpu()
        for i, rows in enumerate(weights)
    }


def tensors_to_weights(tensors: dict[str, Tensor]) -> GeneratedWeights:
    """The tensors of one policy file -> rows (1, out, in + 1) per layer, ready for `run_target_mlp`."""
    count = len(tensors)
    if sorted(tensors) != sorted(f"layer_{i}" for i in range(count)):
        raise ZooArchitectureError(
            f"A zoo policy file must hold layer_0 .. layer_<n>; it holds {sorted(tensors)}."
        )
    return [tensors[f"layer_{i}"].unsqueeze(0) for i in range(count)]


def flatten_weights(weights: GeneratedWeights) -> Tensor:
    """Rows per layer (U, out, in + 1) -> one flat parameter vector per policy (U, num_parameters)."""
    return torch.cat([rows.flatten(start_dim=1) for rows in weights], dim=1)


def unflatten_weights(flat: Tensor, shape: MLPShape) -> GeneratedWeights:
    """(U, num_parameters) -> rows per layer (U, out, in + 1): the inverse of `flatten_weights`."""
    if flat.shape[-1] != shape.num_parameters:
        raise ZooArchitectureError(
            f"{flat.shape[-1]} parameters do not fit MLP dims {shape.dims} ({shape.num_parameters} "
            "parameters)."
        )
    sizes = [(shape.layer(i)[0] + 1) * shape.layer(i)[1] for i in range(shape.num_layers)]
    return [
        chunk.reshape(flat.shape[0], shape.layer(i)[1], shape.layer(i)[0] + 1)
        for i, chunk in enumerate(torch.split(flat, sizes, dim=1))
    ]


class PolicyZoo:
    """A zoo read from a local folder or a Hub dataset repo id (`lerobot_hyper.hub.local_snapshot`).

    `revision` is the Hub commit the files came from (None for a local folder): record it to pin the zoo.
    """

    def __init__(self, path_or_repo_id: str | Path, revision: str | None = None):
        self.root, self.revision = resolve_zoo_root(path_or_repo_id, revision)
        self.manifest = ZooManifest.from_dict(json.loads((self.root / MANIFEST_NAME).read_text()))
        if not self.manifest.entries:
            raise ValueError(f"The zoo at {self.root} has no policies.")
        for i, entry in enumerate(self.manifest.entries):
            contained_path(self.root, entry.file, f"entries[{i}].file")
        normalization = load_file(str(self.root / NORMALIZATION_NAME))
        self.input_mean, self.input_std = normalization["mean"], normalization["std"]

    @property
    def architecture(self) -> ZooArchitecture:
        return self.manifest.architecture

    @property
    def instructions(self) -> list[str]:
        return list(dict.fromkeys(entry.instruction for entry in self.manifest.entries))

    @property
    def rollouts_root(self) -> Path | None:
        """The folder of the rollouts LeRobotDataset (`--dataset.root` for training), if the zoo has one."""
        if self.manifest.rollouts is None:
            return None
        return contained_path(self.root, self.manifest.rollouts, "rollouts")

    def check_complete(self) -> None:
        manifest = self.manifest
        if not manifest.complete:
            missing = [task for task in manifest.tasks if task not in manifest.completed_tasks]
            raise ValueError(
                f"The zoo at {self.root} is incomplete: {len(manifest.completed_tasks)} of "
                f"{len(manifest.tasks)} "
                f"tasks built (missing {missing}{'' if missing else ', and its rollouts dataset'}). Finish "
                "it with "
                "the same lerobot-hyper-zoo command plus --resume=true."
            )

    def entries_for(self, instruction: str) -> list[ZooEntry]:
        entries = [entry for entry in self.manifest.entries if entry.instruction == instruction]
        if not entries:
            raise MissingZooTaskError(
                f"The zoo at {self.root} has no policy for task {instruction!r}; it covers "
                f"{self.instructions}. "
                "Build zoo policies for it with lerobot-hyper-zoo, or drop its episodes from the dataset."
            )
        return entries

    def check_covers(self, instructions: list[str], what: str) -> None:
        missing = [text for text in instructions if text not in set(self.instructions)]
        if missing:
            raise MissingZooTaskError(
                f"{what} has task(s) with no policy in the zoo at {self.root}: {missing}; the zoo covers "
                f"{self.instructions}. Build zoo policies for them with lerobot-hyper-zoo."
            )

    def entry_of_rollout_episodes(self) -> dict[int, int]:
        """{episode index in the rollouts dataset: row of the policy (manifest order) that produced it}."""
        owner: dict[int, int] = {}
        for row, entry in enumerate(self.manifest.entries):
            for episode in entry.rollout_episodes:
                if episode in owner:
                    raise ValueError(
                        f"{self.root / MANIFEST_NAME}: rollout episode {episode} is claimed by "
                        f"entries {owner[episode]} and {row}; a rollout belongs to one policy."
                    )
                owner[episode] = row
        return owner

    def load_weights(self, entry: ZooEntry) -> GeneratedWeights:
        weights = tensors_to_weights(load_file(str(contained_path(self.root, entry.file, "file"))))
        try:
            check_weights_match(weights, self.architecture.shape, what=f"zoo policy {entry.file}")
        except ValueError as err:
            raise ZooArchitectureError(
                f"{err}. All policies of a zoo must share the architecture in its manifest; rebuild this zoo "
                "with "
                "one --hidden_dim / --num_hidden_layers / observation set."
            ) from err
        return weights

    def flat_parameters(self) -> Tensor:
        """All policies as rows of one (num_policies, num_parameters) tensor, in manifest order."""
        return torch.cat([flatten_weights(self.load_weights(entry)) for entry in self.manifest.entries])


def resolve_zoo_root(path_or_repo_id: str | Path, revision: str | None = None) -> tuple[Path, str | None]:
    """(local folder of the zoo, the Hub commit it was downloaded at or None for a local folder)."""
    snapshot = local_snapshot(
        str(path_or_repo_id),
        revision,
        None,
        "--policy.zoo_path",
        "expected a zoo folder built by lerobot-hyper-zoo or a Hub dataset repo id (owner/name)",
        repo_type="dataset",
    )
    if not (snapshot.folder / MANIFEST_NAME).is_file():
        raise ConfigPathError(
            f"--policy.zoo_path='{path_or_repo_id}' has no {MANIFEST_NAME}: not a zoo built by "
            "lerobot-hyper-zoo."
        )
    return snapshot.folder, snapshot.revision
