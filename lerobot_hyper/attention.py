"""Attention building blocks shared by the hypernetworks."""

import torch
from torch import Tensor, nn


class CrossAttentionBlock(nn.Module):
    """Pre-norm cross-attention with a feed-forward layer and residuals: queries attend over a key/value set.

    With `separate_values`, the values are a second token set aligned with the keys (CrossAttn(Q, K, V)), each
    normalised on its own.
    """

    def __init__(
        self, dim: int, num_heads: int, ffn_mult: int = 2, dropout: float = 0.0, separate_values: bool = False
    ):
        super().__init__()
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(dim)
        self.norm_v = nn.LayerNorm(dim) if separate_values else None
        self.attn = nn.MultiheadAttention(dim, num_heads, dropout=dropout, batch_first=True)
        self.norm_ffn = nn.LayerNorm(dim)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn_mult * dim), nn.GELU(), nn.Linear(ffn_mult * dim, dim))

    def forward(
        self,
        queries: Tensor,
        keys_values: Tensor,
        kv_padding_mask: Tensor | None = None,
        values: Tensor | None = None,
    ) -> Tensor:
        """queries (U, Nq, D), keys_values (U, Nk, D); kv_padding_mask (U, Nk) True where padded; values (U,
        Nk, D) only with `separate_values` (else the keys are the values)."""
        if (values is None) != (self.norm_v is None):
            raise ValueError("values are given exactly when the block was built with separate_values=True")
        keys = self.norm_kv(keys_values)
        values = keys if values is None else self.norm_v(values)
        attended, _ = self.attn(
            self.norm_q(queries), keys, values, key_padding_mask=kv_padding_mask, need_weights=False
        )
        x = queries + attended
        return x + self.ffn(self.norm_ffn(x))


def padding_mask(valid: Tensor) -> Tensor:
    """nn.MultiheadAttention wants True at padded positions; text encoders give True at real tokens."""
    return ~valid.bool()


def sinusoidal_positions(count: int, dim: int) -> Tensor:
    """Fixed position codes, so that row tokens of a layer are told apart without learning per-row
    embeddings."""
    position = torch.arange(count, dtype=torch.float32).unsqueeze(1)
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-torch.log(torch.tensor(10000.0)) / dim))
    codes = torch.zeros(count, dim)
    codes[:, 0::2] = torch.sin(position * freq)
    codes[:, 1::2] = torch.cos(position * freq[: dim // 2])
    return codes
