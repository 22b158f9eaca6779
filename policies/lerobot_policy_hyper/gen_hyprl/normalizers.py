"""Per-dimension min-max scaling to [-1, 1]: the "limits" normaliser the authors fit on latents and
conditions."""

import torch
from torch import Tensor, nn

RANGE_EPS = (
    1e-4  # dimensions with a smaller range are only centred (Diffusion Policy's LinearNormalizer rule)
)


class LimitsNormalizer(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("scale", torch.ones(dim))
        self.register_buffer("offset", torch.zeros(dim))

    def fit(self, values: Tensor) -> None:
        low, high = values.min(0).values, values.max(0).values
        constant = (high - low) < RANGE_EPS
        scale = torch.where(constant, torch.ones_like(low), 2.0 / (high - low).clamp_min(RANGE_EPS))
        offset = torch.where(constant, -low, -1.0 - scale * low)
        with torch.no_grad():
            self.scale.copy_(scale)
            self.offset.copy_(offset)

    def normalize(self, values: Tensor) -> Tensor:
        return values * self.scale + self.offset

    def denormalize(self, values: Tensor) -> Tensor:
        return (values - self.offset) / self.scale
