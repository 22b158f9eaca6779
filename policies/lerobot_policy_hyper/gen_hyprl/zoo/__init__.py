"""The policy zoo as Gen-HypRL reads it: its on-disk format and the observation featuriser of its policies.

The zoo builder, `lerobot-hyper-zoo`, is a tool of the env plugins (`lerobot_hyper_envs.zoo`): acting and
training need only what is here, and import no simulator or RL library.
"""

from .featurizer import ZooFeaturizer, act
from .format import (
    MissingZooTaskError,
    PolicyZoo,
    UnsafeZooPathError,
    ZooArchitecture,
    ZooArchitectureError,
    ZooEntry,
    ZooManifest,
    flatten_weights,
    unflatten_weights,
)

__all__ = [
    "MissingZooTaskError",
    "PolicyZoo",
    "UnsafeZooPathError",
    "ZooArchitecture",
    "ZooArchitectureError",
    "ZooEntry",
    "ZooFeaturizer",
    "ZooManifest",
    "act",
    "flatten_weights",
    "unflatten_weights",
]
