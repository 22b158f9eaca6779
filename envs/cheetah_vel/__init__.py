"""Cheetah-Vel (MuJoCo HalfCheetah with a target-velocity reward) as a gym env and `--env.type=cheetah_vel`.

Importing this package registers both; `lerobot_policy_hyper` imports it, so LeRobot's CLIs know the env type.
"""

from .configuration_cheetah_vel import GYM_ID, CheetahVelEnvConfig, register_gym_env
from .tasks import SPLITS, TEST_TASKS, TRAIN_TASKS, VELOCITIES, instruction_for_velocity, resolve_task_indices

register_gym_env()

__all__ = [
    "GYM_ID",
    "SPLITS",
    "TEST_TASKS",
    "TRAIN_TASKS",
    "VELOCITIES",
    "CheetahVelEnvConfig",
    "instruction_for_velocity",
    "resolve_task_indices",
]
