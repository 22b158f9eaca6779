"""The tasks a zoo is built on, and the simulators its policies train, run and are recorded in.

A zoo task is one manifest `task` name with its LeRobot instruction: a Meta-World env name
(`--env.type=mw_multitask`, or LeRobot's `--env.type=metaworld` for measuring behaviour-cloning zoos) or a
Cheetah-Vel task index (`--env.type=cheetah_vel`). `make_task_env` gives one task's env with LeRobot's
observation keys whose episodes run on past success to the step limit: what SAC trains on (Meta-World's dense
reward keeps counting after success, so an episode that ended there would teach SAC to avoid succeeding) and
what rollouts are recorded in (the states after success are the post-success states of the behaviour
embedding, paper Eq. 2).
"""

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION

from lerobot_hyper.lerobot_compat import lerobot_metaworld_module
from lerobot_hyper_envs.cheetah_vel import GYM_ID as CHEETAH_VEL_GYM_ID, CheetahVelEnvConfig
from lerobot_hyper_envs.cheetah_vel.tasks import (
    VELOCITIES,
    instruction_for_velocity,
    velocity_from_instruction,
)
from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig
from lerobot_hyper_envs.metaworld.env import NEW_ROLLOUT_OPTION, MetaworldTaskEnv
from lerobot_policy_hyper.gen_hyprl.zoo.format import ZooArchitecture

RETURN_ONLY_ENV_TYPES = ("cheetah_vel",)  # envs without a success signal
METAWORLD_ENV_TYPES = ("metaworld", "mw_multitask")  # LeRobot's env and this package's faster one: same tasks
# Env types whose episodes can run past success: the ones zoo policies train and are recorded in.
SIMULATED_ENV_TYPES = ("mw_multitask", "cheetah_vel")
METAWORLD_TASK_DESCRIPTIONS = lerobot_metaworld_module().TASK_DESCRIPTIONS
_METAWORLD_TASK_OF_INSTRUCTION = {text: name for name, text in METAWORLD_TASK_DESCRIPTIONS.items()}


@dataclass(frozen=True)
class ZooTask:
    name: str  # the manifest's `task` and the `--env.task` value that runs it
    instruction: str
    task_parameter: float | None = None


def task_name_for(instruction: str) -> str:
    """A short task name for the manifest: the Meta-World env name if the instruction is a Meta-World one."""
    return _METAWORLD_TASK_OF_INSTRUCTION.get(instruction, instruction)


def env_task_for(env_cfg: EnvConfig, instruction: str) -> str:
    """The `--env.task` value that runs the task described by `instruction`."""
    if env_cfg.type in METAWORLD_ENV_TYPES:
        if instruction not in _METAWORLD_TASK_OF_INSTRUCTION:
            raise ValueError(
                f"Task {instruction!r} is not a Meta-World task description; cannot run it there."
            )
        return _METAWORLD_TASK_OF_INSTRUCTION[instruction]
    if env_cfg.type == "cheetah_vel":
        velocity = velocity_from_instruction(instruction)
        matches = [i for i, v in enumerate(VELOCITIES) if abs(v - velocity) < 5e-4]
        if not matches:
            raise ValueError(
                f"Target velocity {velocity} of {instruction!r} is not a Cheetah-Vel task velocity."
            )
        return str(matches[0])
    raise ValueError(
        f"--env.type={env_cfg.type}: zoo policies run on {', '.join(METAWORLD_ENV_TYPES)} or cheetah_vel."
    )


def zoo_tasks(env_cfg: EnvConfig) -> list[ZooTask]:
    """The tasks of `--env.task` (Cheetah-Vel indices and splits, Meta-World task names and splits)."""
    if isinstance(env_cfg, CheetahVelEnvConfig):
        return [
            ZooTask(str(i), instruction_for_velocity(VELOCITIES[i]), VELOCITIES[i])
            for i in env_cfg.task_indices
        ]
    if isinstance(env_cfg, MetaworldMultitaskEnvConfig):
        names = dict.fromkeys(task for tasks in env_cfg.task_groups.values() for task in tasks)
        return [ZooTask(name, METAWORLD_TASK_DESCRIPTIONS[name]) for name in names]
    raise ValueError(f"--env.type={env_cfg.type}: SAC zoos train on {', '.join(SIMULATED_ENV_TYPES)}.")


class _StartsRolloutOnReset(gym.Wrapper):
    """Every reset starts a new rollout (MetaworldTaskEnv otherwise replays an ended episode until told
    so)."""

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed, options={**(options or {}), NEW_ROLLOUT_OPTION: True})


def make_task_env(env_cfg: EnvConfig, task: str) -> gym.Env:
    """One env of `task`, LeRobot's raw observation keys, nothing rendered that no policy reads, episodes
    running past success to the step limit (`info["is_success"]` says when success was reached)."""
    if isinstance(env_cfg, CheetahVelEnvConfig):
        kwargs = {**env_cfg.kwargs_for_task(int(task)), "render_mode": None}
        return gym.make(CHEETAH_VEL_GYM_ID, disable_env_checker=True, **kwargs)
    if isinstance(env_cfg, MetaworldMultitaskEnvConfig):
        return _StartsRolloutOnReset(MetaworldTaskEnv(**env_cfg.env_kwargs(task), success_ends_episode=False))
    raise ValueError(
        f"--env.type={env_cfg.type}: zoo policies train and are recorded on "
        f"{', '.join(SIMULATED_ENV_TYPES)} (LeRobot's metaworld env ends episodes at success)."
    )


def zoo_input_keys(env_cfg: EnvConfig, architecture: ZooArchitecture) -> list[str]:
    """The env's raw observation keys that give the architecture's state inputs, in its order."""
    raw_of = {feature: raw for raw, feature in env_cfg.features_map.items() if raw != ACTION}
    missing = [key for key in architecture.state_keys if key not in raw_of]
    if missing or architecture.image_key:
        raise ValueError(
            f"State-only zoo policies read {architecture.state_keys}; --env.type={env_cfg.type} "
            f"observes {sorted(raw_of)} (set --env.obs_type / --env.full_state so it gives them)."
        )
    return [raw_of[key] for key in architecture.state_keys]


class ZooInputObservation(gym.ObservationWrapper):
    """The zoo policy's input vector as a flat Box observation (what SAC's actor reads): exactly the features
    `ZooFeaturizer` computes from LeRobot's observation for a state-only architecture with identity
    standardisation.
    """

    def __init__(self, env: gym.Env, raw_keys: list[str]):
        super().__init__(env)
        self.raw_keys = raw_keys
        boxes = [env.observation_space[key] for key in raw_keys]
        low = np.concatenate([box.low.ravel() for box in boxes]).astype(np.float32)
        high = np.concatenate([box.high.ravel() for box in boxes]).astype(np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def observation(self, observation: dict) -> np.ndarray:
        return np.concatenate([np.asarray(observation[key], np.float32).ravel() for key in self.raw_keys])
