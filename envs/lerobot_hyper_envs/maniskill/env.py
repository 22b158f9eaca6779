"""One ManiSkill 3 task as a gym env with LeRobot's observation keys (`pixels`, `agent_pos`) and a task
string.

ManiSkill runs here on its CPU simulator and CPU renderer with one sub-environment; observations are converted
to numpy in the layout of `formats.py`. `task_description` and `_max_episode_steps` sit on the env itself
because LeRobot reads them off each sub-env of a vector env.
"""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .formats import ACTION_DIM, STATE_DIM, end_effector_state, get_format
from .tasks import INSTRUCTIONS

CONTROL_MODE = "pd_ee_delta_pose"
FPS = 20  # ManiSkill's default control frequency for these tasks


def make_maniskill_env(
    task: str, control_mode: str, height: int, width: int, max_episode_steps: int | None = None
):
    """ManiSkill's own env on the CPU simulator and renderer, RGB camera observations at `height` x
    `width`."""
    import mani_skill.envs  # noqa: F401  registers ManiSkill's tasks with gymnasium

    kwargs = {"max_episode_steps": max_episode_steps} if max_episode_steps else {}
    return gym.make(
        task,
        obs_mode="rgb",
        control_mode=control_mode,
        sim_backend="cpu",
        render_backend="cpu",
        sensor_configs=dict(width=width, height=height),
        num_envs=1,
        **kwargs,
    )


def episode_step_limit(env: gym.Env) -> int:
    """The step limit of an env from `make_maniskill_env`.

    Not `env.spec.max_episode_steps`, which is None here: ManiSkill's own TimeLimitWrapper takes the place of
    gymnasium's TimeLimit and keeps the limit (`max_episode_steps=` or the task's default) as
    `_max_episode_steps`.
    """
    layer = env
    while layer is not None:
        limit = getattr(layer, "_max_episode_steps", None)
        if limit is not None:
            return int(limit)
        layer = getattr(layer, "env", None)
    raise ValueError(f"{env} has no step limit; pass max_episode_steps to make_maniskill_env.")


def first_camera_frame(observation: dict) -> np.ndarray:
    """The (H, W, 3) uint8 frame of the task's first camera (base_camera, or SIMPLER's 3rd_view_camera)."""
    return next(iter(observation["sensor_data"].values()))["rgb"][0].cpu().numpy()


class ManiSkillTaskEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(
        self,
        task: str,
        obs_format: str = "bridge",
        episode_length: int | None = None,
        render_mode: str = "rgb_array",
    ):
        self.format = get_format(obs_format)
        self._env = make_maniskill_env(
            task, CONTROL_MODE, self.format.height, self.format.width, episode_length
        )
        self.task = task
        self.task_description = INSTRUCTIONS[task]
        self._max_episode_steps = episode_step_limit(self._env)  # LeRobot's rollout reads it
        self.render_mode = render_mode
        image = spaces.Box(0, 255, (self.format.height, self.format.width, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict({self.format.camera: image}),
                "agent_pos": spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
        self._frame = None

    def _observation(self, observation: dict) -> dict:
        self._frame = first_camera_frame(observation)
        return {
            "pixels": {self.format.camera: self._frame},
            "agent_pos": end_effector_state(self._env.unwrapped.agent, self.format),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        observation, _ = self._env.reset(seed=seed, options=options)
        return self._observation(observation), {"is_success": False}

    def step(self, action):
        observation, reward, terminated, truncated, info = self._env.step(
            np.asarray(action, dtype=np.float32)
        )
        success = bool(info["success"][0]) if "success" in info else False
        return (
            self._observation(observation),
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            {"is_success": success},
        )

    def render(self):
        return self._frame

    def close(self):
        self._env.close()
