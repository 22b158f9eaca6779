"""`--env.type=maniskill3`: ManiSkill 3 tasks for `lerobot-eval` / `lerobot-train`, with SIMPLER-format
observations.

`--env.task` is a comma list of ManiSkill env ids (`PickCube-v1,StackCube-v1`; see `tasks.py`); each is one
group of `eval_info.json`. `--env.obs_format=bridge|fractal` picks the camera key and state layout of the
Bridge or fractal LeRobotDatasets (`formats.py`). The type name avoids the substrings "metaworld" and
"libero", which LeRobot 0.4/0.5 route to their own env builders. LeRobot 0.7 builds it through its `envhub`
integration (`sim_settings`, see `lerobot_hyper_envs.envhub`), LeRobot 0.4.4 through `build_vector_envs`
(`lerobot_hyper_envs.make_env_routing`). This module imports no ManiSkill: it is imported when an env is
built.

Example:
    lerobot-eval --policy.path=outputs/detach_ms/checkpoints/last/pretrained_model --env.type=maniskill3 \
        --env.task=PickCube-v1 --eval.n_episodes=10 --eval.batch_size=1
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
from .formats import ACTION_DIM, STATE_DIM, get_format
from .tasks import resolve_tasks

ENV_TYPE = "maniskill3"
EXTRA = "maniskill"  # the extra of lerobot_policy_hyper that installs ManiSkill 3
GYM_ID = "lerobot_hyper/ManiSkillTask-v0"
FPS = 20


def register_gym_env() -> None:
    """Make `gym.make(GYM_ID, task=..., ...)` build `ManiSkillTaskEnv` (done when a config of this type is
    built)."""
    if GYM_ID not in gym.registry:
        gym.register(
            id=GYM_ID,
            entry_point="lerobot_hyper_envs.maniskill.env:ManiSkillTaskEnv",
            order_enforce=False,
            disable_env_checker=True,
        )


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class ManiSkillEnvConfig(EnvHubConfigMixin, EnvConfig):
    control_mode: ClassVar[str] = "delta"  # pd_ee_delta_pose: end-effector pose deltas and the gripper

    task: str | None = "PickCube-v1"
    fps: int = FPS
    # "bridge" (observation.images.image_0, 256x256, euler state) or "fractal" (observation.images.image,
    # 256x320, quaternion state).
    obs_format: str = "bridge"
    # Steps before an episode is cut off (default: ManiSkill's own limit for the task, e.g. 50 for
    # PickCube-v1).
    episode_length: int | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        # Building the config, not importing it, readies what building its envs needs.
        register_gym_env()
        route_to_build_vector_envs(type(self))
        fmt = get_format(self.obs_format)
        self.tasks  # noqa: B018  (validates --env.task early)
        if self.episode_length is not None and self.episode_length < 1:
            raise ConfigError(f"--env.episode_length must be positive, got {self.episode_length}.")
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "pixels": PolicyFeature(type=FeatureType.VISUAL, shape=(fmt.height, fmt.width, 3)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
        }
        self.features_map = {ACTION: ACTION, "pixels": fmt.image_key, "agent_pos": OBS_STATE}

    @property
    def tasks(self) -> list[str]:
        return resolve_tasks(self.task)

    @property
    def package_name(self) -> str:
        return "lerobot_hyper_envs.maniskill.configuration"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    def env_kwargs(self, task: str) -> dict:
        return {"task": task, "obs_format": self.obs_format, "episode_length": self.episode_length}

    @property
    def gym_kwargs(self) -> dict:
        if len(self.tasks) != 1:
            raise ConfigError(
                f"--env.task={self.task!r} names {len(self.tasks)} tasks, and gym_kwargs describe one; "
                "build them with LeRobot's make_env (what lerobot-eval and lerobot-train do)."
            )
        return self.env_kwargs(self.tasks[0])

    def _env_factory(self, task: str):
        with requires_extra(EXTRA, f"--env.type={ENV_TYPE}"):
            from .env import ManiSkillTaskEnv

        return partial(ManiSkillTaskEnv, **self.env_kwargs(task))

    def vector_env_factories(self, n_envs: int) -> dict[str, dict[int, list]]:
        """{task: {0: `n_envs` factories of that task's env}}, for LeRobot 0.7."""
        return {task: {0: [self._env_factory(task)] * n_envs} for task in self.tasks}

    def build_vector_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{task: {0: vector env of `n_envs` copies of that task}}: LeRobot 0.4.4's envs."""
        if use_async_envs and n_envs > 1:
            raise ConfigError(
                "--eval.use_async_envs=true needs LeRobot >= 0.7: the rollout of this LeRobot reads the "
                "task from `env.envs[0]`, which only SyncVectorEnv has."
            )
        return {
            task: {
                0: gym.vector.SyncVectorEnv(
                    [self._env_factory(task)] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
                )
            }
            for task in self.tasks
        }
