"""Task parameters read from instructions: the condition of an unseen task of a parametric family
(Cheetah-Vel)."""

import re

import torch
from torch import Tensor


def condition_from_instruction(instruction: str, pattern: str | None) -> Tensor:
    """(1, 1) task parameter parsed from `instruction` with `pattern` (one regex group)."""
    if pattern is None:
        raise KeyError(
            f"Instruction {instruction!r} is not a training task, and no --policy.task_parameter_pattern "
            "says how to "
            "read its task parameter from it (zoos built with --source=sac store one)."
        )
    match = re.search(pattern, instruction)
    if match is None:
        raise KeyError(f"Instruction {instruction!r} does not match task_parameter_pattern={pattern!r}.")
    return torch.tensor([[float(match.group(1))]])
