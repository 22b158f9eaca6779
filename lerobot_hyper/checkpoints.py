"""Checkpoints of this package's policies: loaded strictly, written only with finite weights.

LeRobot loads `model.safetensors` with strict=False and one warning, so a file that holds another model's
weights (or a config and weights that disagree) leaves randomly initialised modules behind. Here the state
dict is fully determined by the config, so any missing, unexpected or differently shaped key means the file
does not belong to it: `load_weights_strictly` raises an error naming the file and the first such keys. Before
that, the features the checkpoint was trained with (its config.json) are compared with this run's, because
LeRobot's `make_policy` replaces a checkpoint's action feature with the dataset's or env's.
"""

import json
from pathlib import Path

from lerobot.configs.types import FeatureType, PolicyFeature
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_model
from torch import nn

from .errors import ReportedLast
from .finite import NonFiniteError, is_finite
from .policy_config import FeatureShapeError, first_shape_mismatch

KEYS_SHOWN = 5
CONFIG_FILE = "config.json"


class CheckpointMismatchError(ReportedLast, ValueError):
    """A weights file that cannot be loaded into the model its config describes."""


def _first(keys) -> str:
    keys = sorted(keys)
    more = f" and {len(keys) - KEYS_SHOWN} more" if len(keys) > KEYS_SHOWN else ""
    return ", ".join(f"'{k}'" for k in keys[:KEYS_SHOWN]) + more


def load_weights_strictly(model: nn.Module, model_file: str | Path, device: str, what: str) -> None:
    """Load a safetensors file into `model`, refusing a file whose keys or shapes differ from the model's."""
    prefix = f"Cannot load {what} weights from {model_file}"
    expected = model.state_dict()
    try:
        with safe_open(str(model_file), framework="pt") as weights:
            shapes = {key: tuple(weights.get_slice(key).get_shape()) for key in weights.keys()}
    except (OSError, SafetensorError) as err:
        raise CheckpointMismatchError(f"{prefix}: {err}") from err
    reshaped = sorted(k for k, shape in shapes.items() if k in expected and tuple(expected[k].shape) != shape)
    if reshaped:
        shown = "; ".join(
            f"'{k}' is {shapes[k]} in the file, {tuple(expected[k].shape)} in the model"
            for k in reshaped[:KEYS_SHOWN]
        )
        raise CheckpointMismatchError(
            f"{prefix}: {len(reshaped)} tensor(s) have another shape ({shown}); "
            "the file was saved from a differently configured model."
        )
    # safetensors' own loader knows which missing keys are tied to saved ones.
    missing, unexpected = load_model(model, str(model_file), strict=False, device=device)
    if missing or unexpected:
        found = [f"missing {_first(missing)}"] * bool(missing)
        found += [f"unexpected {_first(unexpected)}"] * bool(unexpected)
        raise CheckpointMismatchError(
            f"{prefix}: the file does not hold this model's weights ({'; '.join(found)})."
        )


def saved_features(checkpoint_dir: Path) -> dict[str, PolicyFeature] | None:
    """The input and output features in a checkpoint's config.json (None without one)."""
    path = checkpoint_dir / CONFIG_FILE
    if not path.is_file():
        return None
    config = json.loads(path.read_text())
    features = {**(config.get("input_features") or {}), **(config.get("output_features") or {})}
    return {
        key: PolicyFeature(type=FeatureType(f["type"]), shape=tuple(f["shape"]))
        for key, f in features.items()
    }


def check_checkpoint_features(config, checkpoint_dir: Path) -> None:
    saved = saved_features(checkpoint_dir)
    if saved is None:
        return
    mismatch = first_shape_mismatch(saved, {**config.input_features, **config.output_features})
    if mismatch:
        key, trained, now = mismatch
        raise FeatureShapeError(
            f"The checkpoint {checkpoint_dir} was trained with '{key}' of shape {trained}, but this run's "
            f"dataset/env gives {now}: use data (or an env) with the checkpoint's shapes, or train a new "
            "policy (--policy.type)."
        )


def check_finite_weights(model: nn.Module, where: Path) -> None:
    for key, tensor in model.state_dict().items():
        if not is_finite(tensor):
            raise NonFiniteError(
                f"Refusing to write a checkpoint to {where}: '{key}' holds NaN or inf values."
            )


class StrictCheckpoints:
    """Mixin for the PreTrainedPolicy subclasses of this package (listed before PreTrainedPolicy): strict
    loading whatever `strict` LeRobot passes, and no checkpoint with non-finite weights."""

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        check_checkpoint_features(model.config, Path(model_file).parent)
        load_weights_strictly(model, model_file, map_location, cls.name)
        return model

    def _save_pretrained(self, save_directory: Path) -> None:
        check_finite_weights(self, Path(save_directory))
        super()._save_pretrained(save_directory)
