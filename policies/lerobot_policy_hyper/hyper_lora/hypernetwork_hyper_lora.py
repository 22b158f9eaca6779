"""Hyper-LoRA's hypernetwork (paper §3.2, Appendix 5.3): instruction and layer index -> the LoRA matrices of a
layer.

A context encoder f turns (instruction, layer index) into a context embedding e: either an MLP over [pooled
instruction features ; learned layer embedding], or a Transformer over the instruction tokens plus one learned
token per layer index, whose outputs are the per-layer embeddings. Dropout on e (the paper's regulariser for
unseen instructions), then output heads shared across layers, one per kind of target module, emit W_down and
W_up.
"""

import math

import torch
from torch import Tensor, nn

from lerobot_hyper.attention import padding_mask
from lerobot_hyper.batched_lora import LoRATarget
from lerobot_hyper.text_encoders import EncodedText

CONTEXT_ENCODERS = ("mlp", "transformer")


class MLPContextEncoder(nn.Module):
    def __init__(self, text_dim: int, num_layers: int, dim: int, hidden_dim: int):
        super().__init__()
        self.layer_embedding = nn.Embedding(num_layers, dim)
        self.mlp = nn.Sequential(nn.Linear(text_dim + dim, hidden_dim), nn.GELU(), nn.Linear(hidden_dim, dim))

    def forward(self, text: EncodedText) -> Tensor:
        """(U, num_layers, dim) context embeddings for U instructions."""
        pooled = text.pooled()
        count, num_layers = pooled.shape[0], self.layer_embedding.num_embeddings
        pairs = torch.cat(
            [
                pooled.unsqueeze(1).expand(-1, num_layers, -1),
                self.layer_embedding.weight.unsqueeze(0).expand(count, -1, -1),
            ],
            dim=-1,
        )
        return self.mlp(pairs)


class TransformerContextEncoder(nn.Module):
    def __init__(
        self, text_dim: int, num_layers: int, dim: int, num_blocks: int, num_heads: int, ffn_dim: int
    ):
        super().__init__()
        self.text_proj = nn.Linear(text_dim, dim)
        self.layer_tokens = nn.Parameter(torch.randn(num_layers, dim) * 0.02)
        block = nn.TransformerEncoderLayer(
            dim, num_heads, dim_feedforward=ffn_dim, dropout=0.0, batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(
            block, num_blocks, norm=nn.LayerNorm(dim), enable_nested_tensor=False
        )

    def forward(self, text: EncodedText) -> Tensor:
        """(U, num_layers, dim): the outputs at the layer-index tokens, which attend to the instruction
        tokens."""
        words = self.text_proj(text.tokens)
        count, num_words = words.shape[:2]
        layers = self.layer_tokens.unsqueeze(0).expand(count, -1, -1)
        padding = torch.cat(
            [padding_mask(text.mask), text.mask.new_zeros(count, layers.shape[1], dtype=torch.bool)], dim=1
        )
        out = self.encoder(torch.cat([words, layers], dim=1), src_key_padding_mask=padding)
        return out[:, num_words:]


class LoRAHead(nn.Module):
    """Context embedding -> W_down (r, in) and W_up (out, r) of one kind of layer.

    Bias-HyperInit (as Text-to-LoRA): zero weight, bias = a standard LoRA initialisation (W_down
    kaiming-uniform as in peft, W_up = 0). The generated update W_up W_down is exactly zero at step 0, and
    W_up gets gradients at once.
    """

    def __init__(self, dim: int, rank: int, in_features: int, out_features: int):
        super().__init__()
        self.rank, self.in_features, self.out_features = rank, in_features, out_features
        self.linear = nn.Linear(dim, rank * (in_features + out_features))
        down = torch.empty(rank, in_features)
        nn.init.kaiming_uniform_(down, a=math.sqrt(5))
        with torch.no_grad():
            self.linear.weight.zero_()
            self.linear.bias.zero_()
            self.linear.bias[: rank * in_features] = down.flatten()

    def forward(self, context: Tensor) -> tuple[Tensor, Tensor]:
        down, up = self.linear(context).split(
            [self.rank * self.in_features, self.rank * self.out_features], dim=-1
        )
        return down.unflatten(-1, (self.rank, self.in_features)), up.unflatten(
            -1, (self.out_features, self.rank)
        )


class HyperLoraHypernetwork(nn.Module):
    def __init__(
        self,
        targets: list[LoRATarget],
        text_dim: int,
        context_encoder: str,
        dim: int,
        rank: int,
        dropout: float,
        mlp_hidden_dim: int,
        transformer_num_layers: int,
        transformer_num_heads: int,
        transformer_ffn_dim: int,
    ):
        super().__init__()
        num_layers = max(t.layer for t in targets) + 1
        if context_encoder == "mlp":
            self.context = MLPContextEncoder(text_dim, num_layers, dim, mlp_hidden_dim)
        else:
            self.context = TransformerContextEncoder(
                text_dim, num_layers, dim, transformer_num_layers, transformer_num_heads, transformer_ffn_dim
            )
        self.dropout = nn.Dropout(dropout)
        self.targets_of_kind: dict[str, list[LoRATarget]] = {}
        for target in targets:
            self.targets_of_kind.setdefault(target.kind, []).append(target)
        self.heads = nn.ModuleDict(
            {
                kind: LoRAHead(dim, rank, group[0].in_features, group[0].out_features)
                for kind, group in self.targets_of_kind.items()
            }
        )

    def forward(self, text: EncodedText) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        """Per target name: W_down (U, r, in) and W_up (U, out, r) for the U instructions of `text`."""
        context = self.dropout(self.context(text))
        down, up = {}, {}
        for kind, group in self.targets_of_kind.items():
            kind_down, kind_up = self.heads[kind](context[:, [t.layer for t in group]])
            for position, target in enumerate(group):
                down[target.name] = kind_down[:, position]
                up[target.name] = kind_up[:, position]
        return down, up
