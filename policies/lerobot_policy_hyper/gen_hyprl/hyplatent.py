"""Stage 2: HypLatent, a conditional GAN over autoencoder latents (paper Eqs. 3-5, authors'
`modelDropout.py`).

The generator G maps [noise ; behaviour embedding] to a latent. The paper calls it a 1D U-Net; the authors'
code (`PolicyGeneratorUnet1D`) is an MLP U-Net: a linear lift to the latent size, a down path (Linear +
BatchNorm + GELU + Dropout) and an up path with additive skips. The discriminator F is an MLP with a real/fake
head and the auxiliary head Q, a 2-layer MLP (the paper; one Linear in the authors' code), that reconstructs
the condition from F's features (Eq. 5).
"""

from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def _block(in_dim: int, out_dim: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, out_dim), nn.BatchNorm1d(out_dim), nn.GELU(), nn.Dropout(dropout))


def mlp(dims: list[int], activate_last: bool = False) -> nn.Sequential:
    """Linear layers with GELU between them (and after the last one if `activate_last`)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(pairwise(dims)):
        layers.append(nn.Linear(a, b))
        if activate_last or i < len(dims) - 2:
            layers.append(nn.GELU())
    return nn.Sequential(*layers)


class LatentGenerator(nn.Module):
    """G(noise, condition) -> latent; hidden_dims is the down path (1024, 512, 256 in the authors' code)."""

    def __init__(
        self, noise_dim: int, condition_dim: int, latent_dim: int, hidden_dims: list[int], dropout: float
    ):
        super().__init__()
        self.noise_dim = noise_dim
        self.lift = nn.Linear(noise_dim + condition_dim, latent_dim)
        widths = [latent_dim, *hidden_dims]
        self.down = nn.ModuleList(_block(a, b, dropout) for a, b in pairwise(widths))
        # Up path mirrors the down path; its last layer is a plain Linear back to the latent size.
        self.up = nn.ModuleList(_block(b, a, dropout) for a, b in pairwise(widths[1:]))
        self.out = nn.Linear(widths[1], latent_dim)

    def forward(self, noise: Tensor, condition: Tensor) -> Tensor:
        skips = [self.lift(torch.cat([noise, condition], dim=-1))]
        for block in self.down:
            skips.append(block(skips[-1]))
        x = skips.pop()
        for block in reversed(self.up):
            x = block(x) + skips.pop()
        return self.out(x) + skips.pop()


class LatentDiscriminator(nn.Module):
    """F(latent) -> real/fake logit, and Q(features) -> reconstructed behaviour embedding."""

    def __init__(
        self, latent_dim: int, condition_dim: int, hidden_dims: list[int], auxiliary_hidden_dims: list[int]
    ):
        super().__init__()
        self.features = mlp([latent_dim, *hidden_dims], activate_last=True)
        self.real_head = nn.Linear(hidden_dims[-1], 1)
        self.auxiliary_head = mlp([hidden_dims[-1], *auxiliary_hidden_dims, condition_dim])

    def forward(self, latent: Tensor) -> tuple[Tensor, Tensor]:
        features = self.features(latent)
        return self.real_head(features).squeeze(-1), self.auxiliary_head(features)


def noisy_labels(like: Tensor, low: float, high: float, real: bool) -> Tensor:
    """One-sided noisy labels of the authors' code: real 1 - U(low, high), fake U(low, high)."""
    noise = torch.empty_like(like).uniform_(low, high)
    return 1.0 - noise if real else noise


def discriminator_loss(real_logits: Tensor, fake_logits: Tensor, label_noise: tuple[float, float]) -> Tensor:
    """Eq. 4 (maximised by F), written as the BCE it is minimised as."""
    real = F.binary_cross_entropy_with_logits(real_logits, noisy_labels(real_logits, *label_noise, real=True))
    fake = F.binary_cross_entropy_with_logits(
        fake_logits, noisy_labels(fake_logits, *label_noise, real=False)
    )
    return 0.5 * (real + fake)


def generator_adversarial_loss(fake_logits: Tensor, label_noise: tuple[float, float]) -> Tensor:
    """Eq. 3 in its non-saturating form (G maximises log F(Z_hat)), as the authors train it."""
    return F.binary_cross_entropy_with_logits(fake_logits, noisy_labels(fake_logits, *label_noise, real=True))
