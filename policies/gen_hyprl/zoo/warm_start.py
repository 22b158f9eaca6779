"""A shared warm start for per-velocity SAC zoos: one SAC that reads the target velocity, trained on every training
velocity at once, then specialised to each velocity before that velocity's own SAC run.

Why: the paper trains SAC from scratch for 550k steps per velocity; on a 2-core CPU that is days for 35 velocities,
and SAC from scratch for 15k steps does not learn to run. Cheetah-Vel's observation does not depend on the target
and its reward is a known function of (forward velocity, action, target), so every transition is relabelled with a
random training velocity when it is sampled (hindsight relabelling): one run learns all training velocities. The
zoo's policies are still per-velocity SAC runs with checkpoints along training; they start from this shared actor
and critic with the velocity input folded into the first layer's bias (exact for a fixed velocity), and with the
teacher's replay buffer relabelled to their velocity. Test velocities are never sampled, so they stay unseen.
"""

import logging
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from torch import nn

from lerobot_hyper_envs.cheetah_vel.env import STATE_KEY, cheetah_vel_reward

TEACHER_FILE = "sac_teacher.zip"
TEACHER_BUFFER_FILE = "sac_teacher_replay_buffer.pkl"


class TargetVelocityInObservation(gym.Wrapper):
    """Cheetah-Vel with a training velocity drawn at every reset and appended to the 17-d state."""

    def __init__(self, env: gym.Env, velocities: list[float], seed: int):
        super().__init__(env)
        self.velocities = np.asarray(velocities, dtype=np.float32)
        self.rng = np.random.default_rng(seed)
        state_space = env.observation_space[STATE_KEY]
        self.observation_space = spaces.Box(
            np.append(state_space.low, 0.0).astype(np.float32), np.append(state_space.high, np.inf).astype(np.float32)
        )

    def _with_target(self, observation) -> np.ndarray:
        target = self.env.unwrapped.target_velocity
        return np.append(observation[STATE_KEY], target).astype(np.float32)

    def reset(self, **kwargs):
        self.env.unwrapped.target_velocity = float(self.rng.choice(self.velocities))
        observation, info = self.env.reset(**kwargs)
        return self._with_target(observation), info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return self._with_target(observation), reward, terminated, truncated, info


class VelocityRelabellingBuffer(ReplayBuffer):
    """SAC replay buffer whose samples get a random training velocity: last observation entry and reward rewritten."""

    def __init__(self, *args, velocities: list[float], **kwargs):
        super().__init__(*args, **kwargs)
        self.velocities = np.asarray(velocities, dtype=np.float32)
        self.x_velocities = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        self.x_velocities[self.pos] = [info["x_velocity"] for info in infos]
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds, env=None):
        # One env per teacher (n_envs=1), so column 0 is the transition that super() samples.
        samples = super()._get_samples(batch_inds, env)
        targets = np.random.choice(self.velocities, size=len(batch_inds))  # np.random, as super() draws indices
        rewards = cheetah_vel_reward(self.x_velocities[batch_inds, 0], self.actions[batch_inds, 0], targets)
        observations, next_observations = samples.observations.clone(), samples.next_observations.clone()
        observations[:, -1] = next_observations[:, -1] = self.to_torch(targets)
        return samples._replace(observations=observations, next_observations=next_observations,
                                rewards=self.to_torch(rewards.astype(np.float32)).reshape(-1, 1))

    def transitions_at(self, velocity: float) -> dict[str, np.ndarray]:
        """Every stored transition with the target set to `velocity`, the velocity column dropped."""
        n = self.buffer_size if self.full else self.pos
        return {
            "observations": self.observations[:n, :, :-1], "next_observations": self.next_observations[:n, :, :-1],
            "actions": self.actions[:n], "dones": self.dones[:n], "timeouts": self.timeouts[:n],
            "rewards": cheetah_vel_reward(self.x_velocities[:n], self.actions[:n], velocity).astype(np.float32),
        }


def train_teacher(env: gym.Env, velocities: list[float], steps: int, seed: int, policy_kwargs: dict,
                  sac_kwargs: dict, cache_dir: Path) -> SAC:
    """SAC on all `velocities` at once (relabelled replay); reloaded from `cache_dir` if a run already saved it."""
    teacher_path, buffer_path = cache_dir / TEACHER_FILE, cache_dir / TEACHER_BUFFER_FILE
    wrapped = TargetVelocityInObservation(env, velocities, seed)
    if teacher_path.exists() and buffer_path.exists():
        logging.info(f"Reusing the SAC warm start in {cache_dir}")
        model = SAC.load(teacher_path, env=wrapped, device="cpu")
        model.load_replay_buffer(buffer_path)
        saved_velocities = model.replay_buffer.velocities
        if model.num_timesteps == steps and np.array_equal(saved_velocities, np.asarray(velocities, np.float32)):
            return model
        logging.info(f"Saved warm start has {model.num_timesteps} steps on other velocities: training a new one")
    model = SAC(
        "MlpPolicy", wrapped, seed=seed, device="cpu", verbose=0, policy_kwargs=policy_kwargs,
        replay_buffer_class=VelocityRelabellingBuffer, replay_buffer_kwargs={"velocities": list(velocities)},
        **sac_kwargs,
    )
    logging.info(f"SAC warm start: {steps} steps over {len(velocities)} training velocities")
    model.learn(total_timesteps=steps)
    cache_dir.mkdir(parents=True, exist_ok=True)
    # Written to temporary names first, so an interrupted save never leaves a teacher that looks complete.
    model.save(cache_dir / f"tmp_{TEACHER_FILE}")
    model.save_replay_buffer(cache_dir / f"tmp_{TEACHER_BUFFER_FILE}")
    (cache_dir / f"tmp_{TEACHER_BUFFER_FILE}").replace(buffer_path)
    (cache_dir / f"tmp_{TEACHER_FILE}").replace(teacher_path)
    return model


def _fold_first_layer(sequential: nn.Sequential, column: int, velocity: float) -> dict[str, torch.Tensor]:
    """State dict of `sequential` with input `column` held at `velocity`: that column moves into the bias."""
    state = {k: v.detach().clone() for k, v in sequential.state_dict().items()}
    first = next(name for name, module in sequential.named_children() if isinstance(module, nn.Linear))
    weight = state[f"{first}.weight"]
    state[f"{first}.bias"] = state[f"{first}.bias"] + velocity * weight[:, column]
    state[f"{first}.weight"] = torch.cat([weight[:, :column], weight[:, column + 1 :]], dim=1)
    return state


def specialise(teacher, velocity: float, student) -> None:
    """Load `teacher` (velocity as last state entry) into `student` (state only) for one fixed `velocity`."""
    column = teacher.observation_space.shape[0] - 1  # critics read [state, velocity, action]
    student.actor.latent_pi.load_state_dict(_fold_first_layer(teacher.actor.latent_pi, column, velocity))
    for head in ("mu", "log_std"):
        getattr(student.actor, head).load_state_dict(getattr(teacher.actor, head).state_dict())
    for critic in ("critic", "critic_target"):
        for k, q_net in enumerate(getattr(teacher, critic).q_networks):
            getattr(student, critic).q_networks[k].load_state_dict(_fold_first_layer(q_net, column, velocity))
    with torch.no_grad():
        student.log_ent_coef.copy_(teacher.log_ent_coef)
    buffer, transitions = student.replay_buffer, teacher.replay_buffer.transitions_at(velocity)
    n = min(len(transitions["actions"]), buffer.buffer_size)
    for name, values in transitions.items():
        getattr(buffer, name)[:n] = values[-n:]
    buffer.pos, buffer.full = n % buffer.buffer_size, n == buffer.buffer_size
