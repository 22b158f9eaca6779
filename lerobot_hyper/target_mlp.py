"""MLPs whose weights are generated: their shapes, their initialisation, and their per-sample application.

Generated weights come with a leading "instruction" dimension U (one set per distinct instruction in the
batch); each sample picks its set through an index tensor, so a batch of B samples from U << B instructions
never materialises B weight copies.
"""

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from lerobot_hyper.grouped_rows import RowGroups

ACTIVATIONS = {"relu": F.relu, "gelu": F.gelu, "tanh": torch.tanh, "silu": F.silu}


@dataclass(frozen=True)
class MLPShape:
    """Layer widths of a target MLP: dims[0] inputs, dims[-1] outputs."""

    dims: tuple[int, ...]

    @classmethod
    def build(cls, in_dim: int, hidden_dim: int, num_hidden_layers: int, out_dim: int) -> "MLPShape":
        return cls((in_dim, *([hidden_dim] * num_hidden_layers), out_dim))

    @property
    def num_layers(self) -> int:
        return len(self.dims) - 1

    def layer(self, i: int) -> tuple[int, int]:
        """(in_features, out_features) of linear layer i."""
        return self.dims[i], self.dims[i + 1]

    @property
    def num_parameters(self) -> int:
        return sum(
            (fan_in + 1) * fan_out for fan_in, fan_out in zip(self.dims[:-1], self.dims[1:], strict=True)
        )


# Per layer: rows of [W | b], shape (U, out_features, in_features + 1). Row-major packing matches the row-wise
# parameter tokens of DeTaCH and keeps one tensor per layer for the optimiser during few-shot adaptation.
GeneratedWeights = list[Tensor]


def split_rows(layer_rows: Tensor) -> tuple[Tensor, Tensor]:
    """(U, out, in + 1) -> weight (U, out, in), bias (U, out)."""
    return layer_rows[..., :-1], layer_rows[..., -1]


def kaiming_rows(
    shape: MLPShape, count: int = 1, generator: torch.Generator | None = None
) -> GeneratedWeights:
    """Default torch.nn.Linear initialisation, packed as rows; used for learned shared initial weights."""
    rows = []
    for i in range(shape.num_layers):
        fan_in, fan_out = shape.layer(i)
        bound = 1.0 / math.sqrt(fan_in)
        rows.append(torch.empty(count, fan_out, fan_in + 1).uniform_(-bound, bound, generator=generator))
    return rows


def grouped_linear(x: Tensor, weight: Tensor, bias: Tensor, groups: RowGroups | None) -> Tensor:
    """y[k] = weight[g_k] @ x[k] + bias[g_k] for x (B, in), weight (U, out, in), bias (U, out), where g_k is
    the set of sample k in `groups` (None: the single set, U = 1).

    Samples are scattered into one block per set (`RowGroups`) and multiplied with one batched matmul, so the
    cost is that of U dense layers, not of B per-sample weight copies.
    """
    if groups is None:
        return F.linear(x, weight[0], bias[0])
    return groups.gather(torch.baddbmm(bias.unsqueeze(1), groups.scatter(x), weight.transpose(1, 2)))


def run_target_mlp(
    x: Tensor, weights: GeneratedWeights, group: Tensor | None = None, activation: str = "relu"
) -> Tensor:
    """Apply the generated MLP: sample k of x (B, in) uses weight set group[k] (None: the single set)."""
    act = ACTIVATIONS[activation]
    num_sets = weights[0].shape[0]
    # The samples' grouping is the same in every layer: built once per call.
    groups = None if group is None or num_sets == 1 else RowGroups.build(group, num_sets)
    for i, layer_rows in enumerate(weights):
        weight, bias = split_rows(layer_rows)
        x = grouped_linear(x, weight, bias, groups)
        if i < len(weights) - 1:
            x = act(x)
    return x


def check_weights_match(weights: GeneratedWeights, shape: MLPShape, what: str = "generated weights") -> None:
    """Clear error when weights (e.g. a zoo entry or a decoded latent) do not fit the target architecture."""
    if len(weights) != shape.num_layers:
        raise ValueError(
            f"{what}: {len(weights)} layers, expected {shape.num_layers} for MLP dims {shape.dims}"
        )
    for i, rows in enumerate(weights):
        fan_in, fan_out = shape.layer(i)
        if tuple(rows.shape[-2:]) != (fan_out, fan_in + 1):
            raise ValueError(
                f"{what}: layer {i} has rows of shape {tuple(rows.shape[-2:])}, expected "
                f"{(fan_out, fan_in + 1)} "
                f"for MLP dims {shape.dims}"
            )
