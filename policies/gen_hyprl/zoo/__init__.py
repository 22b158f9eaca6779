"""The policy zoo: its on-disk format, the observation featuriser of its policies, and `lerobot-hyper-zoo`."""

from .featurizer import ZooFeaturizer, act
from .format import (
    MissingZooTaskError,
    PolicyZoo,
    ZooArchitecture,
    ZooArchitectureError,
    ZooEntry,
    ZooManifest,
    ZooWriter,
    flatten_weights,
    unflatten_weights,
)

__all__ = [
    "MissingZooTaskError",
    "PolicyZoo",
    "ZooArchitecture",
    "ZooArchitectureError",
    "ZooEntry",
    "ZooFeaturizer",
    "ZooManifest",
    "ZooWriter",
    "act",
    "flatten_weights",
    "unflatten_weights",
]
