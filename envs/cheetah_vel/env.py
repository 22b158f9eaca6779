"""MuJoCo HalfCheetah (gymnasium v5) with the Cheetah-Vel target-velocity reward of MAML / MACAW / Prompt-DT.

reward = -|forward velocity - target velocity| - 0.05 * |action|^2, episodes of 200 steps, no termination.
Observations are gymnasium's 17-d HalfCheetah state (qpos without root x, qvel) under the key `agent_pos`, which
LeRobot maps to `observation.state`. Prompt-DT also appends the torso's centre of mass (20-d); its x coordinate
grows without bound over an episode and says nothing about the target, so it is left out here.
"""

from gymnasium import spaces
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

from .tasks import instruction_for_velocity

EPISODE_LENGTH = 200
CTRL_COST_WEIGHT = 0.05  # 0.5 * 1e-1 in the Prompt-DT / MACAW reward
STATE_KEY = "agent_pos"


class CheetahVelEnv(HalfCheetahEnv):
    """HalfCheetah rewarded for running at `target_velocity`; truncates itself after `episode_length` steps.

    The time limit lives here rather than in a `TimeLimit` wrapper so that LeRobot, which reads `task_description`
    and `_max_episode_steps` from the unwrapped sub-environments, sees them on the env itself.
    """

    def __init__(self, target_velocity: float = 1.0, task: str = "", episode_length: int = EPISODE_LENGTH, **kwargs):
        super().__init__(ctrl_cost_weight=CTRL_COST_WEIGHT, **kwargs)
        self.target_velocity = float(target_velocity)
        self.task = task
        self.task_description = instruction_for_velocity(self.target_velocity)
        self._max_episode_steps = episode_length
        self._elapsed_steps = 0
        state_space = self.observation_space
        self.observation_space = spaces.Dict({STATE_KEY: state_space})

    def _get_rew(self, x_velocity: float, action):
        ctrl_cost = self.control_cost(action)
        forward_reward = -abs(x_velocity - self.target_velocity)
        return forward_reward - ctrl_cost, {"reward_forward": forward_reward, "reward_ctrl": -ctrl_cost}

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
