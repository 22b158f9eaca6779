"""This package's env types on LeRobot 0.7, built by LeRobot's own `envhub` integration.

LeRobot 0.7's `make_env` builds every env from `EnvConfig.sim_settings()`: the name of an integration module
`lerobot.sim.integrations.<type>`, the task and the integration's options (a config overriding `create_envs`
is a `TypeError`), and it wraps each task in a `LocalVectorEnv` (no autoreset, finished envs not stepped, one
worker process per env with `--eval.use_async_envs=true`). A plugin cannot add an integration module, so the
candidates were:

- `metaworld`, 0.7's Meta-World integration: renders 480x480 frames with LeRobot's settings and knows neither
  this package's splits, observation sizes, state-only mode nor Cheetah-Vel or ManiSkill.
- `gym`, `gym.make` of an id this package registers: one suite with one task keyed by the whole `--env.task`
  string, so `--env.task=MT10` would run one task and `lerobot-eval` could not report MT10's ten `per_task`
  rows.
- `envhub` (chosen): EnvHub accepts a local directory as its repository (`hub_path="<dir>:<file>"`). Its file
  (`envhub_env.py`, this package's `make_env` and `sim_settings`) returns `{suite: {task_id: SyncVectorEnv}}`
  with one suite per item of `--env.task` and one task per env, as 0.4.4's routed `make_env` does, so one
  `lerobot-eval` reports every task, its groups and the overall rate, with LeRobot's own vector env, worker
  processes, seeding and success handling. `trust_remote_code=True` is set by the config itself: the file is
  this installed package's own module, not code downloaded from the Hub, which is what that consent is about.

EnvHub reads the per-env factories from the returned vector envs, and calls the file's `make_env` once for
every task it builds, so each sub-env is a `DeferredEnv`, which builds its simulator at its first reset:
building the vector envs costs one simulator per task (to read its spaces, `prototype`), not one per task per
task.

LeRobot 0.7's `lerobot-eval` always records videos of 10 episodes, and takes their frames from the first
camera observation, never from `render()`: an env that observes no camera (state-only Meta-World,
Cheetah-Vel) would stop the evaluation ("This environment exposes no RGB observation"). So a `DeferredEnv` of
such an env adds the frame its `render()` draws to every observation as its camera (`pixels`: LeRobot keeps
only that key's images as images), and the env preprocessor of a config without a camera feature
(`get_env_processors`) drops it before the policy sees the observation. State-only Meta-World's frame is blank
unless `--env.render_videos=true`; Cheetah-Vel draws its frame at `--env.render_size` on every step (a
MuJoCo render costs far more than its physics step), where LeRobot 0.4.4 draws only the frames of the
episodes it records.
"""

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.configs.types import FeatureType
from lerobot.envs.configs import EnvConfig
from lerobot.processor import ObservationProcessorStep, PolicyProcessorPipeline
from lerobot.utils.constants import OBS_IMAGE

# The file EnvHub loads by path, and the options of `make_env` that name the config type.
HUB_FILE = "envhub_env.py"
ENV_TYPE_OPTION = "env_type"
# The observation key of the video frame of an env that observes no camera, and the key LeRobot maps it to.
VIDEO_FRAME = "pixels"
VIDEO_FRAME_OBS_KEY = OBS_IMAGE
BLANK_VIDEO_FRAME_SHAPE = (16, 16, 3)
# Options every EnvConfig has, which the envs do not take.
_BASE_FIELDS = frozenset(f.name for f in dataclasses.fields(EnvConfig))

EnvFactories = dict[str, dict[int, list[Callable[[], gym.Env]]]]


def hub_path() -> str:
    """`hub_path` of this package as an EnvHub repository: its installed folder and the file to load."""
    return f"{Path(__file__).parent}:{HUB_FILE}"


def env_options(config: EnvConfig) -> dict[str, Any]:
    """The config's own fields (besides EnvConfig's), which rebuild it inside `make_env`."""
    return {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name not in _BASE_FIELDS}


def envhub_settings(config: EnvConfig) -> dict[str, Any]:
    """`EnvConfig.sim_settings()` of this package's configs: LeRobot's `envhub` integration with this
    package."""
    return {
        "type": "envhub",
        "task": config.task or "",
        "kwargs": {
            "hub_path": hub_path(),
            "trust_remote_code": True,
            "make_env_kwargs": {ENV_TYPE_OPTION: config.type, "task": config.task, **env_options(config)},
        },
    }


class EnvHubConfigMixin:
    """`sim_settings()` of this package's env configs (mixed in before `EnvConfig`): LeRobot 0.7 builds them
    with its `envhub` integration. The config defines `control_mode`, `features`/`features_map` and
    `vector_env_factories`."""

    def sim_features(self) -> dict[str, tuple[int, ...]]:
        """Observation and action shapes with LeRobot's keys, as LeRobot 0.7 describes an env."""
        return {self.features_map[key]: feature.shape for key, feature in self.features.items()}

    def sim_settings(self) -> dict[str, Any]:
        return envhub_settings(self)

    def get_env_processors(self):
        """LeRobot 0.7's env pre- and postprocessor: an env without a camera feature has its video frame
        dropped."""
        has_camera_feature = any(feature.type is FeatureType.VISUAL for feature in self.features.values())
        steps = [] if has_camera_feature else [DropVideoFrameStep()]
        return PolicyProcessorPipeline(steps=steps), PolicyProcessorPipeline(steps=[])


class DropVideoFrameStep(ObservationProcessorStep):
    """Removes the video frame of an env without a camera (`VIDEO_FRAME_OBS_KEY`) from the observation."""

    def observation(self, observation: dict) -> dict:
        observation.pop(VIDEO_FRAME_OBS_KEY, None)
        return observation

    def transform_features(self, features):
        return features


def config_from_options(options: dict[str, Any]) -> EnvConfig:
    from lerobot_hyper_envs import register_env_types

    register_env_types()
    options = dict(options)
    return EnvConfig.get_choice_class(options.pop(ENV_TYPE_OPTION))(**options)


@dataclasses.dataclass(frozen=True)
class EnvPrototype:
    """What LeRobot reads off a sub-env before it runs it: spaces, metadata, task strings, step limit."""

    observation_space: gym.Space
    action_space: gym.Space
    metadata: dict
    render_mode: str | None
    task: str
    task_description: str
    max_episode_steps: int | None


def _factory_key(make: Callable[[], gym.Env]) -> Any:
    """Factories are equal when they build the same env: the configs' factories are partials with plain
    values."""
    if isinstance(make, functools.partial):
        return make.func, make.args, tuple(sorted(make.keywords.items()))
    return make


_PROTOTYPES: dict[Any, EnvPrototype] = {}


def _prototype(make: Callable[[], gym.Env]) -> EnvPrototype:
    """The attributes of `make()`'s env, built once per process and kind of env."""
    key = _factory_key(make)
    if key not in _PROTOTYPES:
        _PROTOTYPES[key] = _read_prototype(make)
    return _PROTOTYPES[key]


def _read_prototype(make: Callable[[], gym.Env]) -> EnvPrototype:
    env = make()
    try:
        return EnvPrototype(
            env.observation_space,
            env.action_space,
            dict(env.metadata),
            env.render_mode,
            str(env.task),
            str(env.task_description),
            getattr(env, "_max_episode_steps", None),
        )
    finally:
        env.close()


def observes_a_camera(space: gym.Space) -> bool:
    """Whether an observation space has an RGB image (HWC uint8, possibly in a nested dict: several cameras),
    which LeRobot 0.7 draws videos from."""
    if isinstance(space, gym.spaces.Dict):
        return any(observes_a_camera(sub) for sub in space.spaces.values())
    return isinstance(space, gym.spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3


class DeferredEnv(gym.Env):
    """`make()`'s env, built at the first reset; until then it shows the attributes of `prototype(make)`."""

    def __init__(self, make: Callable[[], gym.Env]):
        prototype = _prototype(make)
        self._make = make
        self._env: gym.Env | None = None
        self.observation_space = prototype.observation_space
        self.action_space = prototype.action_space
        self.metadata = prototype.metadata
        self.render_mode = prototype.render_mode
        self.task = prototype.task
        self.task_description = prototype.task_description
        self._max_episode_steps = prototype.max_episode_steps
        self._adds_video_frame = not observes_a_camera(self.observation_space)
        # An env built without rgb_array rendering (`--env.render_mode=null`) cannot draw: blank videos.
        self._draws_video_frame = self.render_mode == "rgb_array"

    def _built(self) -> gym.Env:
        if self._env is None:
            self._env = self._make()
        return self._env

    def _with_video_frame(self, observation: dict) -> dict:
        if self._adds_video_frame:
            drawn = self._draws_video_frame
            frame = self._env.render() if drawn else np.zeros(BLANK_VIDEO_FRAME_SHAPE, dtype=np.uint8)
            observation = {**observation, VIDEO_FRAME: frame}
        return observation

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        observation, info = self._built().reset(seed=seed, options=options)
        return self._with_video_frame(observation), info

    def step(self, action):
        observation, *transition = self._built().step(action)
        return self._with_video_frame(observation), *transition

    def render(self):
        return self._built().render()

    def close(self):
        if self._env is not None:
            self._env.close()
            self._env = None


def make_env(
    n_envs: int, use_async_envs: bool = False, **options: Any
) -> dict[str, dict[int, gym.vector.VectorEnv]]:
    """EnvHub's `make_env`: `{suite: {task_id: SyncVectorEnv of n_envs DeferredEnv}}` for the config `options`
    describe. EnvHub takes the per-env factories and runs them in LeRobot's own vector env (in worker
    processes with `use_async_envs`), so the vector env here is only their carrier."""
    factories: EnvFactories = config_from_options(options).vector_env_factories(n_envs)
    return {
        suite: {
            task_id: gym.vector.SyncVectorEnv([functools.partial(DeferredEnv, make) for make in makes])
            for task_id, makes in tasks.items()
        }
        for suite, tasks in factories.items()
    }


def sim_settings(suite: str, /, **options: Any) -> dict[str, Any]:
    """EnvHub's `sim_settings` for one suite (the same for all of them): fps, what an action commands, and the
    observation and action shapes with LeRobot's keys, so LeRobot describes the env without building it."""
    config = config_from_options(options)
    return {
        "fps": config.fps,
        "control_mode": config.control_mode,
        "semantics": f"{config.type}-{config.control_mode.replace('_', '-')}-v1",
        "features": {name: list(shape) for name, shape in config.sim_features().items()},
    }
