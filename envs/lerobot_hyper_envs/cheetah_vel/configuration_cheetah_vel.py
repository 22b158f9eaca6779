"""`--env.type=cheetah_vel`: the LeRobot env config of Cheetah-Vel.

`--env.task` is a comma list of Prompt-DT task indices (0-39) and split names (`train`, `test`, `train_10`,
`train_20`, `train_25`; see `tasks.py`). Each item is one group of `eval_info.json` (`per_group`) with one
vector env per velocity (`per_task`: `task_group` = the item, `task_id` = the velocity's task index), so a
single `lerobot-eval --env.task=test` reports each velocity and their average: on LeRobot 0.7 through its
`envhub` integration (`sim_settings`, see `lerobot_hyper_envs.envhub`), on 0.4.4 through `build_vector_envs`
(`lerobot_hyper_envs.make_env_routing`). This module imports no simulator: MuJoCo is imported when an env is
built.
"""

from dataclasses import dataclass, field
from functools import partial
from typing import ClassVar

import gymnasium as gym
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_hyper.errors import ConfigError
from lerobot_hyper.extras import requires_extra

from ..envhub import EnvHubConfigMixin
from ..make_env_routing import route_to_build_vector_envs
from .tasks import VELOCITIES, resolve_task_indices

ENV_TYPE = "cheetah_vel"
EXTRA = "cheetah_vel"  # the extra of lerobot_policy_hyper that installs MuJoCo
EPISODE_LENGTH = 200
STATE_KEY = "agent_pos"
RENDER_SIZE = 240
GYM_NAMESPACE = "lerobot_hyper"
GYM_ID = f"{GYM_NAMESPACE}/CheetahVel-v0"
STATE_DIM = 17
ACTION_DIM = 6
FPS = 20  # MuJoCo timestep 0.01 s x frame skip 5


def register_gym_env() -> None:
    """Make `gym.make(GYM_ID, target_velocity=..., ...)` build `CheetahVelEnv`.

    Done when a config of this type is built."""
    if GYM_ID not in gym.registry:
        # No wrappers: LeRobot reads `task_description` and `_max_episode_steps` off each sub-env directly.
        gym.register(
            id=GYM_ID,
            entry_point="lerobot_hyper_envs.cheetah_vel.env:CheetahVelEnv",
            order_enforce=False,
            disable_env_checker=True,
        )


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class CheetahVelEnvConfig(EnvHubConfigMixin, EnvConfig):
    control_mode: ClassVar[str] = "position"  # LeRobot's default: actions are the six joint torques

    task: str | None = "2"
    fps: int = FPS
    episode_length: int = EPISODE_LENGTH
    render_mode: str = "rgb_array"
    # lerobot-eval's videos: frame size, and MuJoCo's shadows / reflections / skybox (about 4x slower without
    # a GPU).
    render_size: int = RENDER_SIZE
    render_effects: bool = False
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
        }
    )
    features_map: dict[str, str] = field(default_factory=lambda: {ACTION: ACTION, STATE_KEY: OBS_STATE})

    def __post_init__(self):
        # Building the config, not importing it, readies what building its envs needs.
        register_gym_env()
        route_to_build_vector_envs(type(self))
        resolve_task_indices(self.task)  # validates --env.task early
        if self.episode_length < 1:
            raise ConfigError(f"--env.episode_length must be positive, got {self.episode_length}.")

    @property
    def task_indices(self) -> list[int]:
        return resolve_task_indices(self.task)

    @property
    def task_groups(self) -> dict[str, list[int]]:
        """{item of --env.task: its task indices}: a split gives its tasks, an index itself."""
        items = dict.fromkeys(item.strip() for item in str(self.task).split(",") if item.strip())
        return {item: resolve_task_indices(item) for item in items}

    @property
    def package_name(self) -> str:
        return "lerobot_hyper_envs.cheetah_vel"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    def kwargs_for_task(self, index: int) -> dict:
        return {
            "target_velocity": VELOCITIES[index],
            "task": str(index),
            "episode_length": self.episode_length,
            "render_mode": self.render_mode,
            "render_size": self.render_size,
            "render_effects": self.render_effects,
        }

    @property
    def gym_kwargs(self) -> dict:
        indices = self.task_indices
        if len(indices) != 1:
            raise ConfigError(
                f"--env.task={self.task!r} names {len(indices)} velocities; gym_kwargs describes one. Build "
                "several "
                f"with LeRobot's make_env (what lerobot-eval calls) or pass one task index "
                f"({', '.join(map(str, indices))})."
            )
        return self.kwargs_for_task(indices[0])

    def _env_factory(self, index: int):
        with requires_extra(EXTRA, f"--env.type={ENV_TYPE}"):
            from .env import CheetahVelEnv

        return partial(CheetahVelEnv, **self.kwargs_for_task(index))

    def vector_env_factories(self, n_envs: int) -> dict[str, dict[int, list]]:
        """{group: {task index: `n_envs` factories of that velocity's env}}, for LeRobot 0.7."""
        return {
            group: {index: [self._env_factory(index)] * n_envs for index in indices}
            for group, indices in self.task_groups.items()
        }

    def build_vector_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{group: {task index: vector env of `n_envs` copies of that velocity's env}}: LeRobot 0.4.4's
        envs."""
        env_cls = gym.vector.AsyncVectorEnv if use_async_envs and n_envs > 1 else gym.vector.SyncVectorEnv
        return {
            group: {
                index: env_cls(
                    [self._env_factory(index)] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
                )
                for index in indices
            }
            for group, indices in self.task_groups.items()
        }
