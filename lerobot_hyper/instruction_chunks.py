"""Per-instruction generation in bounded chunks, so that training memory does not grow with the number of
distinct instructions in a batch.

A hypernetwork's activations grow linearly with the instructions it generates for (paper-size DeTaCH: about
300 MiB per instruction, mostly its refinement steps), and a multi-task batch holds many (LIBERO-90 or ML45 at
batch 256: 50-90). Generating at most `max_per_chunk` instructions at a time, each chunk under activation
checkpointing, keeps only the chunks' outputs alive between forward and backward; backward recomputes one
chunk at a time. The result is the same computation, split along the instruction axis.

Only a module that is being trained is chunked (gradients enabled and some of its parameters require them): a
frozen generator (DeTaCH as the base of an adapter policy, whose forward hooks depend on the adapter's
context, which a recomputation in backward would not see) runs in one call, as at inference.
"""

from typing import Any

import torch
from torch import nn
from torch.utils import _pytree as pytree
from torch.utils.checkpoint import checkpoint

from .text_encoders import EncodedText


def generate_in_chunks(generator: nn.Module, text: EncodedText, max_per_chunk: int | None) -> Any:
    """`generator(text)` (a tree of tensors with the instruction axis first); while the generator trains,
    computed `max_per_chunk` instructions at a time, each chunk checkpointed."""
    training = torch.is_grad_enabled() and any(p.requires_grad for p in generator.parameters())
    if max_per_chunk is None or len(text) <= max_per_chunk or not training:
        return generator(text)

    def generate_chunk(tokens: torch.Tensor, mask: torch.Tensor) -> Any:
        return generator(EncodedText(tokens=tokens, mask=mask))

    parts = []
    for start in range(0, len(text), max_per_chunk):
        chunk = text[start : start + max_per_chunk]
        parts.append(checkpoint(generate_chunk, chunk.tokens, chunk.mask, use_reentrant=False))
    leaves, spec = zip(*(pytree.tree_flatten(part) for part in parts), strict=True)
    return pytree.tree_unflatten([torch.cat(column, dim=0) for column in zip(*leaves, strict=True)], spec[0])
