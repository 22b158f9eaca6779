"""`--env.type=mw_multitask`: multi-task Meta-World v3 evaluation for `lerobot-eval` and `lerobot-train`.

`--env.task` is a comma list of task names (`reach-v3,push-v3`) and/or split names (MT10, MT50, ML10_train,
ML10_test, ML45_train, ML45_test, easy, medium, hard, very_hard; see `splits.py`). Each item is one group of
`eval_info.json` (`per_group`), with one vector env per task in it (`per_task`: `task_group`, `task_id` =
index of the task in its group). The type name avoids the substrings "metaworld" and "libero": LeRobot 0.4/0.5
route any type containing them to their own env builders.

LeRobot 0.7 builds it through its `envhub` integration (`sim_settings`, see `lerobot_hyper_envs.envhub`); on
LeRobot 0.4.4, building this config makes `make_env` call `build_vector_envs`
(`lerobot_hyper_envs.make_env_routing`). Either way one `lerobot-eval` or `lerobot-train` run reports every
task. In your own code, call
`lerobot_hyper_envs.register_env_types()` (importing `lerobot_policy_hyper` does) and build the envs with
LeRobot's
`lerobot.envs.factory.make_env(cfg, n_envs)`.

Example:
    lerobot-eval --policy.path=outputs/train/detach_mt10/checkpoints/last/pretrained_model \
        --env.type=mw_multitask --env.task=MT10 --eval.n_episodes=10 --eval.batch_size=10
"""

from dataclasses import dataclass, field
from functools import partial
from typing import ClassVar

import gymnasium as gym
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE

from lerobot_hyper.errors import ConfigError
from lerobot_hyper.extras import requires_extra

from ..envhub import EnvHubConfigMixin
from ..make_env_routing import route_to_build_vector_envs
from .constants import (
    ACTION_DIM,
    AGENT_POS_DIM,
    DEFAULT_SHADOW_SIZE,
    EPISODE_LENGTH,
    FPS,
    INSTRUCTION_TYPES,
    OBS_TYPES,
    RAW_OBS_DIM,
    default_render_size,
)

ENV_TYPE = "mw_multitask"
EXTRA = "metaworld"  # the extra of lerobot_policy_hyper that installs Meta-World and MuJoCo
GYM_ID = "lerobot_hyper/MetaworldTask-v0"


def register_gym_env() -> None:
    """Make `gym.make(GYM_ID, task=..., ...)` build `MetaworldTaskEnv` (done when a config of this type is
    built)."""
    if GYM_ID not in gym.registry:
        # No wrappers: LeRobot reads `task_description` and `_max_episode_steps` off each sub-env directly.
        gym.register(
            id=GYM_ID,
            entry_point="lerobot_hyper_envs.metaworld.env:MetaworldTaskEnv",
            order_enforce=False,
            disable_env_checker=True,
        )


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class MetaworldMultitaskEnvConfig(EnvHubConfigMixin, EnvConfig):
    # Comma list of Meta-World v3 task names and/or split names (see the module docstring).
    control_mode: ClassVar[str] = "delta"  # actions are end-effector displacements and the gripper command

    task: str | None = "MT10"
    fps: int = FPS
    # "pixels_agent_pos": `observation.image` + 4-d `observation.state` (what `lerobot-hyper-record` stores);
    # "pixels": the image only; "agent_pos": the state only, and nothing is rendered.
    obs_type: str = "pixels_agent_pos"
    # Also observe Meta-World's 39-d observation as `observation.environment_state` (the recorder's
    # --full_state).
    full_state: bool = False
    # Side of the square `observation.image`: the policy's resolution.
    observation_size: int = 128
    # Side of the rendered frame, resized to `observation_size` with `resize_uint8_hwc` as the recorder does.
    # Default max(2 * observation_size, 256) (`default_render_size`): close to LeRobot's 480 ->
    # observation_size frames at a fraction of the cost.
    # observation_size renders directly (fastest, aliased edges); 480 with offsamples=4 and shadowsize=4096
    # gives the recorder's frames exactly.
    render_size: int | None = None
    # MuJoCo render quality. LeRobot's (and the recorder's) env uses Meta-World's 4 and 4096; these are
    # cheaper.
    offsamples: int = 0
    shadowsize: int = DEFAULT_SHADOW_SIZE
    # Steps before an episode is cut off (LeRobot's Meta-World env: 500).
    episode_length: int = EPISODE_LENGTH
    # Render the camera for lerobot-eval's videos. Default: only when the policy observes it; a state-only env
    # (obs_type="agent_pos") then renders nothing and its videos are blank.
    render_videos: bool | None = None
    # The instruction the policy gets as `task`: "original" (LeRobot's TASK_DESCRIPTIONS) or
    # "unseen_paraphrase": the episode seeded s gets the task's unseen paraphrase s mod n (n = 5 per task in
    # the shipped paraphrases.json), so n consecutive seeds (--eval.n_episodes >= n, any batch size) cover
    # them all.
    instruction_type: str = "original"
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "pixels": OBS_IMAGE,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
        }
    )

    def __post_init__(self):
        # Building the config, not importing it, readies what building its envs needs.
        register_gym_env()
        route_to_build_vector_envs(type(self))
        if self.obs_type not in OBS_TYPES:
            raise ConfigError(f"--env.obs_type={self.obs_type!r}: expected one of {', '.join(OBS_TYPES)}.")
        if self.observation_size < 1:
            raise ConfigError(f"--env.observation_size must be positive, got {self.observation_size}.")
        if self.render_size is None:
            self.render_size = default_render_size(self.observation_size)
        if self.render_size < self.observation_size:
            raise ConfigError(
                f"--env.render_size={self.render_size} must be >= "
                f"--env.observation_size={self.observation_size}."
            )
        if self.episode_length < 1:
            raise ConfigError(f"--env.episode_length must be positive, got {self.episode_length}.")
        if self.instruction_type not in INSTRUCTION_TYPES:
            raise ConfigError(
                f"--env.instruction_type={self.instruction_type!r}: expected one of "
                f"{', '.join(INSTRUCTION_TYPES)}."
            )
        self.task_groups  # noqa: B018  (validates --env.task early, with the list of valid names)
        self.features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))}
        if self.obs_type.startswith("pixels"):
            shape = (self.observation_size, self.observation_size, 3)
            self.features["pixels"] = PolicyFeature(type=FeatureType.VISUAL, shape=shape)
        if self.obs_type.endswith("agent_pos"):
            self.features["agent_pos"] = PolicyFeature(type=FeatureType.STATE, shape=(AGENT_POS_DIM,))
        if self.full_state:
            self.features["environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(RAW_OBS_DIM,))

    @property
    def task_groups(self) -> dict[str, list[str]]:
        """{item of --env.task: its tasks}: a split gives its tasks, a task name itself."""
        with requires_extra(EXTRA, f"--env.type={ENV_TYPE}"):
            from .splits import resolve_tasks

        resolve_tasks(self.task or "")  # one error naming every unknown item
        items = dict.fromkeys(item.strip() for item in self.task.split(",") if item.strip())
        return {item: resolve_tasks(item) for item in items}

    @property
    def package_name(self) -> str:
        return "lerobot_hyper_envs.metaworld.configuration"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    def env_kwargs(self, task: str) -> dict:
        """Keyword arguments of `MetaworldTaskEnv` (and of `gym.make(GYM_ID, ...)`) for one task."""
        return {
            "task": task,
            "obs_type": self.obs_type,
            "full_state": self.full_state,
            "observation_size": self.observation_size,
            "render_size": self.render_size,
            "offsamples": self.offsamples,
            "shadowsize": self.shadowsize,
            "episode_length": self.episode_length,
            "render_videos": self.render_videos,
            "instruction_type": self.instruction_type,
        }

    @property
    def gym_kwargs(self) -> dict:
        tasks = [task for tasks in self.task_groups.values() for task in tasks]
        if len(tasks) != 1:
            raise ConfigError(
                f"--env.task={self.task!r} names {len(tasks)} tasks, and gym_kwargs describe one; "
                "build them with LeRobot's make_env (what lerobot-eval and lerobot-train do)."
            )
        return self.env_kwargs(tasks[0])

    def vector_env_factories(self, n_envs: int) -> dict[str, dict[int, list]]:
        """{group: {task index in the group: `n_envs` factories of that task's env}}, for LeRobot 0.7's vector
        envs (which never autoreset: a reset always starts a new episode)."""
        with requires_extra(EXTRA, f"--env.type={ENV_TYPE}"):
            from .env import MetaworldTaskEnv

        return {
            group: {
                index: [partial(MetaworldTaskEnv, **self.env_kwargs(task), replay_after_end=False)] * n_envs
                for index, task in enumerate(tasks)
            }
            for group, tasks in self.task_groups.items()
        }

    def build_vector_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{group: {task index in the group: vector env of `n_envs` copies of that task}}: LeRobot 0.4.4's
        envs."""
        with requires_extra(EXTRA, f"--env.type={ENV_TYPE}"):
            from .env import make_vector_env

        return {
            group: {
                index: make_vector_env(n_envs=n_envs, use_async=use_async_envs, **self.env_kwargs(task))
                for index, task in enumerate(tasks)
            }
            for group, tasks in self.task_groups.items()
        }
