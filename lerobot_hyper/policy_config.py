"""The checks every policy of this package runs on its config before it builds anything: `--policy.path`
pointing at another policy type's checkpoint, and dataset features whose shapes differ from the ones the
policy was built for, must fail with a message that names both sides, not deep inside a constructor or a
normaliser.
"""

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature

try:  # LeRobot >= 0.6 moved it
    from lerobot.utils.feature_utils import dataset_to_policy_features
except ImportError:
    from lerobot.datasets.utils import dataset_to_policy_features

from .errors import ReportedLast


class FeatureShapeError(ReportedLast, ValueError):
    """A dataset's or env's feature has another shape than the policy's config (or checkpoint) expects."""


def check_policy_config(policy_class: type, config: PreTrainedConfig) -> None:
    expected = policy_class.config_class
    if not isinstance(config, expected):
        raise TypeError(
            f"{policy_class.__name__} needs a {expected.__name__}, got {type(config).__name__} (type "
            f"'{getattr(config, 'type', '?')}'): --policy.path must point at a {policy_class.name} "
            "checkpoint."
        )


def comparable_shape(feature: PolicyFeature) -> tuple[int, ...]:
    # Cameras are resized by the policies (and by ACT-style backbones): only their channel count is fixed.
    return tuple(feature.shape[:1]) if feature.type is FeatureType.VISUAL else tuple(feature.shape)


def first_shape_mismatch(expected: dict[str, PolicyFeature], found: dict[str, PolicyFeature]):
    """(key, expected shape, found shape) of the first feature in both with another shape, else None."""
    for key, feature in expected.items():
        if key in found and comparable_shape(found[key]) != comparable_shape(feature):
            return key, tuple(feature.shape), tuple(found[key].shape)
    return None


def check_dataset_features(config: PreTrainedConfig, dataset_meta, policy_name: str) -> None:
    """Compare the dataset's feature shapes with the config's before any normaliser sees a batch. Keys the
    dataset lacks are left to `--rename_map` (the policy names them at its first batch)."""
    if dataset_meta is None:
        return
    found = dataset_to_policy_features(dataset_meta.features)
    mismatch = first_shape_mismatch({**config.input_features, **config.output_features}, found)
    if mismatch:
        key, expected, actual = mismatch
        raise FeatureShapeError(
            f"The dataset {dataset_meta.repo_id} has '{key}' of shape {actual}, but this {policy_name} "
            f"policy expects {expected}" + (" channels first" if len(expected) == 3 else "") + ": train on "
            "data with that shape, or start a new policy from scratch (--policy.type) instead of "
            "--policy.path."
        )
