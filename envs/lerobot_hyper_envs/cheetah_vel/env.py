"""MuJoCo HalfCheetah (gymnasium v5) with the Cheetah-Vel target-velocity reward of MAML / MACAW / Prompt-DT.

reward = -|forward velocity - target velocity| - 0.05 * |action|^2, episodes of 200 steps, no termination.
Observations are gymnasium's 17-d HalfCheetah state (qpos without root x, qvel) under the key `agent_pos`,
which LeRobot maps to `observation.state`. Prompt-DT also appends the torso's centre of mass (20-d); its x
coordinate grows without bound over an episode and says nothing about the target, so it is left out here.
"""

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

from .configuration_cheetah_vel import EPISODE_LENGTH, RENDER_SIZE, STATE_KEY
from .tasks import instruction_for_velocity

CTRL_COST_WEIGHT = 0.05  # 0.5 * 1e-1 in the Prompt-DT / MACAW reward
# Shadows, reflections and the skybox make a frame about 4x slower on software OpenGL (no GPU), and
# lerobot-eval renders every step of up to 10 episodes per task.
RENDER_EFFECTS = (
    mujoco.mjtRndFlag.mjRND_SHADOW,
    mujoco.mjtRndFlag.mjRND_REFLECTION,
    mujoco.mjtRndFlag.mjRND_SKYBOX,
)


def cheetah_vel_reward(x_velocity, action, target_velocity):
    """Reward for running at `target_velocity`; broadcasts over arrays so replay buffers can relabel
    targets."""
    return -np.abs(x_velocity - target_velocity) - CTRL_COST_WEIGHT * np.sum(np.square(action), axis=-1)


class CheetahVelEnv(HalfCheetahEnv):
    """HalfCheetah rewarded for running at `target_velocity`; truncates itself after `episode_length` steps.

    The time limit lives here rather than in a `TimeLimit` wrapper so that LeRobot, which reads
    `task_description` and `_max_episode_steps` from the unwrapped sub-environments, sees them on the env
    itself.
    """

    def __init__(
        self,
        target_velocity: float = 1.0,
        task: str = "",
        episode_length: int = EPISODE_LENGTH,
        render_size: int = RENDER_SIZE,
        render_effects: bool = False,
        **kwargs,
    ):
        super().__init__(ctrl_cost_weight=CTRL_COST_WEIGHT, width=render_size, height=render_size, **kwargs)
        self._effects_to_disable = () if render_effects else RENDER_EFFECTS
        self.target_velocity = float(target_velocity)
        self.task = task
        self.task_description = instruction_for_velocity(self.target_velocity)
        self._max_episode_steps = episode_length
        self._elapsed_steps = 0
        state_space = self.observation_space
        self.observation_space = spaces.Dict({STATE_KEY: state_space})

    def _get_rew(self, x_velocity: float, action):
        ctrl_cost = self.control_cost(action)
        reward = float(cheetah_vel_reward(x_velocity, action, self.target_velocity))
        return reward, {"reward_forward": reward + ctrl_cost, "reward_ctrl": -ctrl_cost}

    def render(self):
        if self._effects_to_disable and self.render_mode in ("rgb_array", "depth_array"):
            scene = self.mujoco_renderer._get_viewer(
                self.render_mode
            ).scn  # gymnasium makes the viewer lazily
            for flag in self._effects_to_disable:
                scene.flags[flag] = 0
            self._effects_to_disable = ()
        return super().render()

    def reset(self, *, seed=None, options=None):
        self._elapsed_steps = 0
        observation, info = super().reset(seed=seed, options=options)
        return {STATE_KEY: observation}, {**info, "is_success": False}

    def step(self, action):
        observation, reward, terminated, _, info = super().step(action)
        self._elapsed_steps += 1
        truncated = self._elapsed_steps >= self._max_episode_steps
        info.update(target_velocity=self.target_velocity, is_success=False)
        return {STATE_KEY: observation}, reward, terminated, truncated, info
