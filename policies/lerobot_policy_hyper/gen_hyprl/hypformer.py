"""Stage 3: HypFormer (paper Eqs. 6-9, authors' `transformer_encoder_residue.py`).

Tokens: a learnable token, the L latents sampled from the frozen generator and the behaviour embedding, each
projected to `dim`; one transformer encoder layer (no positional encoding) attends over them; a shared MLP
then feeds a latent head and a residue head, each averaged over the tokens into one latent Z_pred and one
residue. The refined latent is Z_pred + residue. Unlike the authors' code the layer is batch-first, so
attention runs over the tokens of each trajectory (their `nn.TransformerEncoderLayer` defaulted to
sequence-first and attended across the batch).
"""

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def _projection(in_dim: int, dim: int, out_dim: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, dim), nn.GELU(), nn.Dropout(dropout), nn.Linear(dim, out_dim))


class HypFormer(nn.Module):
    def __init__(
        self,
        latent_dim: int,
        condition_dim: int,
        dim: int,
        num_heads: int,
        feedforward_dim: int,
        dropout: float,
        attention_dropout: float,
    ):
        super().__init__()
        self.token = nn.Parameter(torch.randn(1, 1, latent_dim))
        self.latent_projection = _projection(latent_dim, dim, dim, dropout)
        self.condition_projection = nn.Linear(condition_dim, dim)
        self.token_mlp = _projection(dim, dim, dim, dropout)
        self.encoder = nn.TransformerEncoderLayer(
            dim, num_heads, feedforward_dim, attention_dropout, batch_first=True
        )
        self.shared_mlp = _projection(dim, dim, dim, dropout)
        self.latent_head = _projection(dim, dim, latent_dim, dropout)
        self.residue_head = _projection(dim, dim, latent_dim, dropout)

    def forward(self, latents: Tensor, condition: Tensor) -> tuple[Tensor, Tensor]:
        """latents (N, L, latent_dim), condition (N, condition_dim) -> (Z_pred, residue), each (N,
        latent_dim)."""
        tokens = torch.cat([self.token.expand(len(latents), -1, -1), latents], dim=1)
        tokens = torch.cat(
            [self.latent_projection(tokens), self.condition_projection(condition).unsqueeze(1)], dim=1
        )
        x = self.shared_mlp(self.encoder(self.token_mlp(tokens)))
        return self.latent_head(x).mean(1), self.residue_head(x).mean(1)

    def refine(self, latents: Tensor, condition: Tensor) -> Tensor:
        latent, residue = self(latents, condition)
        return latent + residue


def hypformer_losses(
    latent: Tensor,
    residue: Tensor,
    samples: Tensor,
    target: Tensor,
    residue_loss: str,
) -> dict[str, Tensor]:
    """Unweighted terms of Eq. 9 for Z_pred, residue (N, D), generator samples (N, L, D) and Z_gt (N, D).

    The residue target is the mean gap between the ground truth and the samples (authors' code).
    """
    residue_target = (target.unsqueeze(1) - samples).mean(1)
    residue_fn = F.smooth_l1_loss if residue_loss == "smooth_l1" else F.mse_loss
    return {
        "similarity": (1.0 - F.cosine_similarity(latent, target, dim=1, eps=1e-6)).mean(),  # Eq. 6
        "residue": residue_fn(residue, residue_target),  # Eq. 7
        "consistency": F.mse_loss(latent + residue, target),  # Eq. 8
    }
