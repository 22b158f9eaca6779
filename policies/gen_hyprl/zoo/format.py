"""The policy zoo on disk: a manifest plus one safetensors file per policy, readable from a folder or the Hub.

Layout of a zoo folder (also the layout of its Hub dataset repo):

    manifest.json                      architecture, task-parameter pattern, one record per policy
    input_normalization.safetensors    `mean`, `std` of the featurised observation (part of the architecture)
    policies/<task>/seed<s>_step<n>.safetensors   `layer_<i>`: rows [W | b] of layer i, (out, in + 1)

Every policy of a zoo is an MLP of the one architecture in the manifest; loading checks each file against it.
"""

import dataclasses
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import torch
from huggingface_hub import HfApi, snapshot_download
from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError
from safetensors.torch import load_file, save_file
from torch import Tensor

from lerobot_hyper.target_mlp import ACTIVATIONS, GeneratedWeights, MLPShape, check_weights_match

MANIFEST_NAME = "manifest.json"
NORMALIZATION_NAME = "input_normalization.safetensors"
FORMAT_VERSION = 1
OUTPUT_ACTIVATIONS = ("tanh", "identity")


class ZooArchitectureError(ValueError):
    """A zoo policy does not have the zoo's (or the generator's) architecture."""


class MissingZooTaskError(KeyError):
    """A task the generator must learn or act on has no policy in the zoo."""

    def __str__(self) -> str:  # KeyError would print the message with quotes
        return str(self.args[0])


@dataclass(frozen=True)
class ZooArchitecture:
    """The fixed policy architecture of a zoo: observation featuriser + MLP (`lerobot_hyper.target_mlp` layout)."""

    # MLP widths; dims[0] is the featuriser's output size, dims[-1] the action size.
    dims: tuple[int, ...]
    # Flat observation vectors concatenated after the image, in this order.
    state_keys: tuple[str, ...]
    # Camera key, or None for state-only policies. The image is resized to image_size x image_size and flattened.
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
            raise ZooArchitectureError(f"activation={self.activation!r}: expected one of {sorted(ACTIVATIONS)}.")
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


@dataclass
class ZooManifest:
    architecture: ZooArchitecture
    entries: list[ZooEntry] = field(default_factory=list)
    # Regex with one group that reads the task parameter from an instruction (unseen tasks of a parametric family).
    task_parameter_pattern: str | None = None
    format_version: int = FORMAT_VERSION

    def to_dict(self) -> dict:
        return {
            "format_version": self.format_version,
            "architecture": self.architecture.to_dict(),
            "task_parameter_pattern": self.task_parameter_pattern,
            "entries": [dataclasses.asdict(entry) for entry in self.entries],
        }

    @classmethod
    def from_dict(cls, data: dict) -> "ZooManifest":
        if data.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"Zoo format_version={data.get('format_version')}; this code reads {FORMAT_VERSION}.")
        return cls(
            architecture=ZooArchitecture.from_dict(data["architecture"]),
            entries=[ZooEntry(**entry) for entry in data["entries"]],
            task_parameter_pattern=data.get("task_parameter_pattern"),
        )


def weights_to_tensors(weights: GeneratedWeights) -> dict[str, Tensor]:
    """(1, out, in + 1) or (out, in + 1) rows per layer -> the tensors of one policy file."""
    return {f"layer_{i}": rows.detach().reshape(rows.shape[-2:]).contiguous().cpu() for i, rows in enumerate(weights)}


def tensors_to_weights(tensors: dict[str, Tensor]) -> GeneratedWeights:
    """The tensors of one policy file -> rows (1, out, in + 1) per layer, ready for `run_target_mlp`."""
    count = len(tensors)
    if sorted(tensors) != sorted(f"layer_{i}" for i in range(count)):
        raise ZooArchitectureError(f"A zoo policy file must hold layer_0 .. layer_<n>; it holds {sorted(tensors)}.")
    return [tensors[f"layer_{i}"].unsqueeze(0) for i in range(count)]


def flatten_weights(weights: GeneratedWeights) -> Tensor:
    """Rows per layer (U, out, in + 1) -> one flat parameter vector per policy (U, num_parameters)."""
    return torch.cat([rows.flatten(start_dim=1) for rows in weights], dim=1)


def unflatten_weights(flat: Tensor, shape: MLPShape) -> GeneratedWeights:
    """(U, num_parameters) -> rows per layer (U, out, in + 1): the inverse of `flatten_weights`."""
    if flat.shape[-1] != shape.num_parameters:
        raise ZooArchitectureError(
            f"{flat.shape[-1]} parameters do not fit MLP dims {shape.dims} ({shape.num_parameters} parameters)."
        )
    sizes = [(shape.layer(i)[0] + 1) * shape.layer(i)[1] for i in range(shape.num_layers)]
    return [
        chunk.reshape(flat.shape[0], shape.layer(i)[1], shape.layer(i)[0] + 1)
        for i, chunk in enumerate(torch.split(flat, sizes, dim=1))
    ]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_")[:80] or "task"


class ZooWriter:
    """Builds a zoo folder; the manifest is rewritten after every task, so an interrupted build stays loadable."""

    def __init__(self, root: Path, architecture: ZooArchitecture, input_mean: Tensor, input_std: Tensor,
                 task_parameter_pattern: str | None = None):
        self.root = Path(root)
        if self.root.exists() and any(self.root.iterdir()):
            raise FileExistsError(f"--output_dir={self.root} exists and is not empty; pass a new directory.")
        if input_mean.shape != (architecture.dims[0],) or input_std.shape != (architecture.dims[0],):
            raise ZooArchitectureError(
                f"Input normalisation of shape {tuple(input_mean.shape)} does not fit dims[0]={architecture.dims[0]}."
            )
        self.root.mkdir(parents=True, exist_ok=True)
        save_file({"mean": input_mean.float().contiguous(), "std": input_std.float().contiguous()},
                  str(self.root / NORMALIZATION_NAME))
        self.manifest = ZooManifest(architecture, task_parameter_pattern=task_parameter_pattern)
        self._task_folders: dict[str, str] = {}

    def add(self, weights: GeneratedWeights, **record) -> ZooEntry:
        check_weights_match(weights, self.manifest.architecture.shape, what=f"zoo policy of task {record['task']!r}")
        # Numbered folders keep tasks apart even if their names slugify alike.
        folder = self._task_folders.setdefault(
            record["task"], f"{len(self._task_folders):03d}_{_slug(record['task'])}"
        )
        relative = f"policies/{folder}/seed{record['seed']}_step{record['step']:08d}.safetensors"
        (self.root / relative).parent.mkdir(parents=True, exist_ok=True)
        save_file(weights_to_tensors(weights), str(self.root / relative))
        entry = ZooEntry(file=relative, **record)
        self.manifest.entries.append(entry)
        return entry

    def write_manifest(self) -> None:
        path = self.root / MANIFEST_NAME
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.manifest.to_dict(), indent=2))
        tmp.replace(path)


class PolicyZoo:
    """A zoo read from a local folder or a Hub dataset repo id (downloaded with `huggingface_hub.snapshot_download`)."""

    def __init__(self, path_or_repo_id: str | Path, revision: str | None = None):
        self.root = resolve_zoo_root(path_or_repo_id, revision)
        self.manifest = ZooManifest.from_dict(json.loads((self.root / MANIFEST_NAME).read_text()))
        if not self.manifest.entries:
            raise ValueError(f"The zoo at {self.root} has no policies.")
        normalization = load_file(str(self.root / NORMALIZATION_NAME))
        self.input_mean, self.input_std = normalization["mean"], normalization["std"]

    @property
    def architecture(self) -> ZooArchitecture:
        return self.manifest.architecture

    @property
    def instructions(self) -> list[str]:
        return list(dict.fromkeys(entry.instruction for entry in self.manifest.entries))

    def entries_for(self, instruction: str) -> list[ZooEntry]:
        entries = [entry for entry in self.manifest.entries if entry.instruction == instruction]
        if not entries:
            raise MissingZooTaskError(
                f"The zoo at {self.root} has no policy for task {instruction!r}; it covers {self.instructions}. "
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

    def load_weights(self, entry: ZooEntry) -> GeneratedWeights:
        weights = tensors_to_weights(load_file(str(self.root / entry.file)))
        try:
            check_weights_match(weights, self.architecture.shape, what=f"zoo policy {entry.file}")
        except ValueError as err:
            raise ZooArchitectureError(
                f"{err}. All policies of a zoo must share the architecture in its manifest; rebuild this zoo with "
                "one --hidden_dim / --num_hidden_layers / observation set."
            ) from err
        return weights

    def flat_parameters(self) -> Tensor:
        """All policies as rows of one (num_policies, num_parameters) tensor, in manifest order."""
        return torch.cat([flatten_weights(self.load_weights(entry)) for entry in self.manifest.entries])


def resolve_zoo_root(path_or_repo_id: str | Path, revision: str | None = None) -> Path:
    local = Path(path_or_repo_id).expanduser()
    if local.is_dir():
        if not (local / MANIFEST_NAME).is_file():
            raise FileNotFoundError(f"{local} has no {MANIFEST_NAME}: not a zoo built by lerobot-hyper-zoo.")
        return local
    if local.exists() or str(path_or_repo_id).count("/") != 1:
        raise FileNotFoundError(f"Zoo {str(path_or_repo_id)!r} is neither a local zoo folder nor a Hub repo id.")
    try:
        return Path(snapshot_download(repo_id=str(path_or_repo_id), repo_type="dataset", revision=revision))
    except (HfHubHTTPError, LocalEntryNotFoundError) as err:
        raise FileNotFoundError(
            f"Zoo {str(path_or_repo_id)!r}: no such local folder, and the Hub dataset repo could not be fetched "
            f"({type(err).__name__}; offline runs need a local zoo folder or a cached repo)."
        ) from err


def push_zoo_to_hub(root: Path, repo_id: str, private: bool = False) -> str:
    """Upload a zoo folder as a Hub dataset repo; `PolicyZoo(repo_id)` reads it back."""
    api = HfApi()
    api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
    commit = api.upload_folder(folder_path=str(root), repo_id=repo_id, repo_type="dataset",
                               commit_message="Upload policy zoo")
    return commit.commit_url
