"""Rows of a batch grouped by the weight set each row uses, so that one batched matmul applies every set to
its rows.

A batch of n rows drawn from U << n weight sets (one set per distinct instruction) is sorted by set and
scattered into a (U, block_size, ...) tensor, one zero-padded block per set; `torch.bmm` then multiplies each
block by its own set at the cost of U dense products (never n weight copies), and the results are gathered
back into row order. The generated target MLPs (`target_mlp.grouped_linear`) and the per-sample LoRA updates
(`batched_lora.grouped_low_rank`) both run on it.
"""

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass
class RowGroups:
    """Where each row of a batch goes in the per-set blocks: built once per batch, used for every layer."""

    order: Tensor  # (n,) rows sorted by set (stable: rows of one set keep their order)
    group: Tensor  # (n,) the set of each sorted row
    slot: Tensor  # (n,) position of each sorted row inside its set's block
    num_groups: int
    block_size: int  # rows of the largest set

    @classmethod
    def build(cls, index: Tensor, num_groups: int) -> "RowGroups":
        """`index` (n,): the set (in [0, num_groups)) of each row."""
        counts = torch.bincount(index, minlength=num_groups)
        order = torch.argsort(index, stable=True)
        group = index[order]
        starts = torch.cumsum(counts, 0) - counts
        slot = torch.arange(index.shape[0], device=index.device) - starts[group]
        return cls(order, group, slot, num_groups, int(counts.max()))

    def scatter(self, rows: Tensor) -> Tensor:
        """rows (n, ...) -> blocks (num_groups, block_size, ...), zero past the last row of a smaller set."""
        blocks = rows.new_zeros(self.num_groups, self.block_size, *rows.shape[1:])
        blocks[self.group, self.slot] = rows[self.order]
        return blocks

    def gather(self, blocks: Tensor) -> Tensor:
        """blocks (num_groups, block_size, ...) -> rows (n, ...) in the batch's order, in the blocks' dtype
        (under autocast that of the products, which may be below the rows')."""
        rows = blocks.new_empty(self.order.shape[0], *blocks.shape[2:])
        rows[self.order] = blocks[self.group, self.slot]
        return rows
