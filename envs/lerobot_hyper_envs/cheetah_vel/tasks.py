"""Cheetah-Vel tasks: the 40 target velocities of Prompt-DT and the train / test / ablation splits.

Protocol of Prompt-DT (Xu et al. 2022, `config/cheetah_vel/cheetah_vel_40.json`), which the Gen-HypRL paper
follows: 40 target velocities evenly spaced in [0.075, 3.0], test tasks 2, 7, 15, 23, 26 ("seeds" in the
paper), the other 35 are training tasks. The 10 / 20 / 25-velocity ablations train on the first k training
tasks of one fixed permutation (seed `ABLATION_SEED`), so the smaller training sets are nested in the larger
ones.
"""

import re

import numpy as np

from lerobot_hyper.errors import ConfigError

VELOCITIES: tuple[float, ...] = tuple(float(v) for v in np.linspace(0.075, 3.0, 40))
TEST_TASKS: tuple[int, ...] = (2, 7, 15, 23, 26)
TRAIN_TASKS: tuple[int, ...] = tuple(i for i in range(len(VELOCITIES)) if i not in TEST_TASKS)
ABLATION_SEED = 0
ABLATION_SIZES = (10, 20, 25)

_permuted_train = [TRAIN_TASKS[i] for i in np.random.default_rng(ABLATION_SEED).permutation(len(TRAIN_TASKS))]
SPLITS: dict[str, tuple[int, ...]] = {
    "train": TRAIN_TASKS,
    "test": TEST_TASKS,
    **{f"train_{k}": tuple(sorted(_permuted_train[:k])) for k in ABLATION_SIZES},
}

# The instruction carries the velocity, so a policy conditioned on the task parameter can read it back
# (Gen-HypRL conditions Cheetah-Vel on the velocity itself); three decimals represent every Prompt-DT velocity
# exactly.
INSTRUCTION_TEMPLATE = "run forward at a target velocity of {velocity:.3f}"
TASK_PARAMETER_PATTERN = r"target velocity of ([0-9]+(?:\.[0-9]+)?)"


def instruction_for_velocity(velocity: float) -> str:
    return INSTRUCTION_TEMPLATE.format(velocity=velocity)


def velocity_from_instruction(instruction: str) -> float:
    match = re.search(TASK_PARAMETER_PATTERN, instruction)
    if match is None:
        raise ValueError(
            f"Instruction {instruction!r} names no target velocity; expected e.g. "
            f"{instruction_for_velocity(1.5)!r}."
        )
    return float(match.group(1))


def resolve_task_indices(spec: str) -> list[int]:
    """Expand a comma list of task indices (0-39) and split names into task indices, first occurrence
    order."""
    items = [item.strip() for item in str(spec).split(",") if item.strip()]
    indices: list[int] = []
    for item in items:
        if item in SPLITS:
            indices += SPLITS[item]
        elif item.isdigit() and int(item) < len(VELOCITIES):
            indices.append(int(item))
        else:
            raise ConfigError(
                f"--env.task={spec!r}: {item!r} is neither a task index in [0, {len(VELOCITIES) - 1}] nor a "
                "split "
                f"({', '.join(SPLITS)})."
            )
    if not indices:
        raise ConfigError(f"--env.task={spec!r} names no Cheetah-Vel task.")
    return list(dict.fromkeys(indices))
