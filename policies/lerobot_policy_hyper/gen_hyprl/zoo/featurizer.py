"""Observation -> input vector of a zoo policy. Part of the zoo's fixed architecture, so it has no learned
weights.

Zoo policies are complete policies: everything between the observation and the action is a generated MLP
weight. The observation is therefore featurised without learned parameters: the camera image (if the
architecture has one) is resized to `image_size` x `image_size` with `lerobot_hyper.images.resize_images` (the
resize the recorders use) and flattened, the state vectors are appended, and the result is standardised with
statistics stored in the zoo (identity for RL policies, which see raw states).
"""

import torch
from torch import Tensor, nn

from lerobot_hyper.finite import check_finite
from lerobot_hyper.images import resize_images
from lerobot_hyper.target_mlp import GeneratedWeights, run_target_mlp

from .format import ZooArchitecture


class ZooFeaturizer(nn.Module):
    def __init__(
        self, architecture: ZooArchitecture, input_mean: Tensor | None = None, input_std: Tensor | None = None
    ):
        super().__init__()
        self.architecture = architecture
        dim = architecture.dims[0]
        self.register_buffer(
            "input_mean", torch.zeros(dim) if input_mean is None else input_mean.float().clone()
        )
        self.register_buffer("input_std", torch.ones(dim) if input_std is None else input_std.float().clone())

    def raw_features(self, batch: dict[str, Tensor]) -> Tensor:
        """Unstandardised features (B, dims[0]); also used to fit the standardisation."""
        keys = self.architecture.observation_keys
        missing = [key for key in keys if key not in batch]
        if missing:
            raise KeyError(
                f"Zoo policies read {keys}, but the batch lacks {missing} (it has {sorted(batch)}). "
                "Map differently named observations with --rename_map."
            )
        parts = []
        if self.architecture.image_key:
            image = batch[self.architecture.image_key]
            check_finite(self.architecture.image_key, image)
            parts.append(resize_images(image, self.architecture.image_size).flatten(start_dim=1))
        for key in self.architecture.state_keys:
            check_finite(key, batch[key])
            parts.append(batch[key].float().flatten(start_dim=1))
        features = torch.cat(parts, dim=1)
        if features.shape[1] != self.architecture.dims[0]:
            raise ValueError(
                f"Observations {self.architecture.observation_keys} give {features.shape[1]} features, but "
                "the zoo's "
                f"policies take {self.architecture.dims[0]}: the dataset/env shapes differ from the zoo's."
            )
        return features

    def forward(self, batch: dict[str, Tensor]) -> Tensor:
        return (self.raw_features(batch) - self.input_mean) / self.input_std


def act(
    features: Tensor, weights: GeneratedWeights, architecture: ZooArchitecture, group: Tensor | None = None
) -> Tensor:
    """Actions of zoo-architecture policies: sample k uses weight set group[k] (None: the single set)."""
    out = run_target_mlp(features, weights, group, architecture.activation)
    return torch.tanh(out) if architecture.output_activation == "tanh" else out
