"""Stage 1a: the parameter autoencoder (paper Eq. 1), as in Make-An-Agent's `autoencoder/model_proj.py`.

A policy's flat parameter vector is split into chunks at layer boundaries; each chunk has its own bias-free
projection (depth 1 = one Linear) to a `latent_dim` token, the tokens are layer-normalised, and per-token
decoders map them back. Latents are clamped to [-1, 1]; training perturbs the input and the latent with noise.
"""

from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lerobot_hyper.target_mlp import MLPShape


def chunk_sizes(shape: MLPShape, split_after_layers: list[int]) -> list[int]:
    """Parameter counts of the chunks: a chunk ends after each listed layer index (and after the last
    layer)."""
    layer_sizes = [(shape.layer(i)[0] + 1) * shape.layer(i)[1] for i in range(shape.num_layers)]
    ends = sorted(set(split_after_layers))
    if any(not 0 <= end < shape.num_layers - 1 for end in ends):
        raise ValueError(
            f"autoencoder_split_after_layers={split_after_layers}: layer indices must be in [0, "
            f"{shape.num_layers - 2}]"
            f" for MLP dims {shape.dims}."
        )
    bounds = [0, *[end + 1 for end in ends], shape.num_layers]
    return [sum(layer_sizes[a:b]) for a, b in pairwise(bounds)]


def projection(in_dim: int, out_dim: int, hidden_dim: int, depth: int) -> nn.Sequential:
    dims = [in_dim, *[hidden_dim] * (depth - 1), out_dim]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(pairwise(dims)):
        if i:
            layers.append(nn.GELU())
        layers.append(nn.Linear(a, b, bias=False))
    return nn.Sequential(*layers)


def add_noise(x: Tensor, factor: float) -> Tensor:
    """Make-An-Agent's perturbation: x * (1 - factor) + N(0, 1) * factor."""
    return x * (1 - factor) + torch.randn_like(x) * factor if factor else x


class ParameterAutoencoder(nn.Module):
    def __init__(
        self,
        shape: MLPShape,
        split_after_layers: list[int],
        latent_dim: int,
        depth: int,
        input_noise: float,
        latent_noise: float,
    ):
        super().__init__()
        self.chunks = chunk_sizes(shape, split_after_layers)
        self.latent_dim = latent_dim
        self.encoders = nn.ModuleList(projection(size, latent_dim, latent_dim, depth) for size in self.chunks)
        self.decoders = nn.ModuleList(projection(latent_dim, size, latent_dim, depth) for size in self.chunks)
        self.norm = nn.LayerNorm(latent_dim)
        self.input_noise, self.latent_noise = input_noise, latent_noise

    @property
    def latent_shape(self) -> tuple[int, int]:
        return len(self.chunks), self.latent_dim

    def encode(self, parameters: Tensor) -> Tensor:
        """(N, num_parameters) -> latents (N, num_chunks, latent_dim) in [-1, 1]."""
        parts = torch.split(parameters, self.chunks, dim=1)
        tokens = self.norm(
            torch.stack([encoder(p) for encoder, p in zip(self.encoders, parts, strict=True)], dim=1)
        )
        # The decoder trains on clamped latents, so the latents handed on (to HypLatent) are clamped too.
        return tokens.clamp(-1.0, 1.0)

    def decode(self, latents: Tensor) -> Tensor:
        """(N, num_chunks, latent_dim) -> (N, num_parameters)."""
        return torch.cat([decoder(latents[:, i]) for i, decoder in enumerate(self.decoders)], dim=1)

    def reconstruct_for_training(self, parameters: Tensor) -> Tensor:
        latents = add_noise(self.encode(add_noise(parameters, self.input_noise)), self.latent_noise)
        return self.decode(latents.clamp(-1.0, 1.0))


def autoencoder_loss(reconstruction: Tensor, parameters: Tensor, weight: float) -> Tensor:
    """Eq. 1: lambda / M * sum (X_hat - X)^2 (the mean over parameters too, as Make-An-Agent's MSELoss)."""
    return weight * F.mse_loss(reconstruction, parameters)
