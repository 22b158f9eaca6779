"""A shared warm start for per-velocity SAC zoos: one SAC that reads the target velocity, trained on every
training velocity at once, then specialised to each velocity before that velocity's own SAC run.

Why: the paper trains SAC from scratch for 550k steps per velocity; on a 2-core CPU that is days for 35
velocities, and SAC from scratch for 15k steps does not learn to run. Cheetah-Vel's observation does not
depend on the target and its reward is a known function of (forward velocity, action, target), so every
transition is relabelled with a random training velocity when it is sampled (hindsight relabelling): one run
learns all training velocities. The zoo's policies are still per-velocity SAC runs with checkpoints along
training; they start from this shared actor and critic with the velocity input folded into the first layer's
bias (exact for a fixed velocity), and with the teacher's replay buffer relabelled to their velocity. Test
velocities are never sampled, so they stay unseen.

Because every zoo policy starts from this one teacher, the teacher itself run at a test velocity (its velocity
input set there: `teacher_policy_at`) is the reference a generator of those policies is measured against.

Stored without pickle, so a zoo shared with its warm start is safe to load: the networks as safetensors, the
replay buffer as NumPy arrays (`.npz`, read with allow_pickle=False), what they were trained with as JSON. A
folder is written under `<folder>.partial` and renamed when complete, so one left by an interrupted build is
always whole.
"""

import json
import logging
import shutil
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from safetensors.torch import load_file, save_file
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from torch import nn

from lerobot_hyper.target_mlp import GeneratedWeights
from lerobot_hyper_envs.cheetah_vel.env import STATE_KEY, cheetah_vel_reward

NETWORKS_FILE = "teacher.safetensors"
BUFFER_FILE = "replay_buffer.npz"
INFO_FILE = "warm_start.json"
NETWORKS = ("actor", "critic", "critic_target")
BUFFER_ARRAYS = (
    "observations",
    "next_observations",
    "actions",
    "rewards",
    "dones",
    "timeouts",
    "x_velocities",
)


class TargetVelocityInObservation(gym.Wrapper):
    """Cheetah-Vel with a training velocity drawn at every reset and appended to the 17-d state."""

    def __init__(self, env: gym.Env, velocities: list[float], seed: int):
        super().__init__(env)
        self.velocities = np.asarray(velocities, dtype=np.float32)
        self.rng = np.random.default_rng(seed)
        state_space = env.observation_space[STATE_KEY]
        self.observation_space = spaces.Box(
            np.append(state_space.low, 0.0).astype(np.float32),
            np.append(state_space.high, np.inf).astype(np.float32),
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
    """SAC replay buffer whose samples get a random training velocity: last observation entry and reward
    rewritten."""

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
        targets = np.random.choice(
            self.velocities, size=len(batch_inds)
        )  # np.random, as super() draws indices
        rewards = cheetah_vel_reward(self.x_velocities[batch_inds, 0], self.actions[batch_inds, 0], targets)
        observations, next_observations = samples.observations.clone(), samples.next_observations.clone()
        observations[:, -1] = next_observations[:, -1] = self.to_torch(targets)
        return samples._replace(
            observations=observations,
            next_observations=next_observations,
            rewards=self.to_torch(rewards.astype(np.float32)).reshape(-1, 1),
        )

    def transitions_at(self, velocity: float) -> dict[str, np.ndarray]:
        """Every stored transition with the target set to `velocity`, the velocity column dropped."""
        n = self.buffer_size if self.full else self.pos
        return {
            "observations": self.observations[:n, :, :-1],
            "next_observations": self.next_observations[:n, :, :-1],
            "actions": self.actions[:n],
            "dones": self.dones[:n],
            "timeouts": self.timeouts[:n],
            "rewards": cheetah_vel_reward(self.x_velocities[:n], self.actions[:n], velocity).astype(
                np.float32
            ),
        }


class LogProgress(BaseCallback):
    """Logs the step count, rate and time left every `every` steps: the warm start trains for tens of minutes
    on a CPU with nothing else printed."""

    def __init__(self, total_steps: int, every: int):
        super().__init__()
        self.total_steps, self.every = total_steps, every

    def _on_training_start(self) -> None:
        self.started = time.monotonic()

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            rate = self.n_calls / (time.monotonic() - self.started)
            left = (self.total_steps - self.n_calls) / rate
            logging.info(
                f"SAC warm start: step {self.n_calls}/{self.total_steps}, {rate:.0f} steps/s, "
                f"{left / 60:.0f} min left"
            )
        return True


def _teacher_info(
    velocities: list[float], steps: int, seed: int, policy_kwargs: dict, sac_kwargs: dict
) -> dict:
    return json.loads(
        json.dumps(
            {
                "velocities": [float(v) for v in velocities],
                "steps": steps,
                "seed": seed,
                "net_arch": policy_kwargs["net_arch"],
                "sac_kwargs": sac_kwargs,
            }
        )
    )


def _new_teacher(
    env: gym.Env, velocities: list[float], seed: int, policy_kwargs: dict, sac_kwargs: dict
) -> SAC:
    return SAC(
        "MlpPolicy",
        TargetVelocityInObservation(env, velocities, seed),
        seed=seed,
        device="cpu",
        verbose=0,
        policy_kwargs=policy_kwargs,
        replay_buffer_class=VelocityRelabellingBuffer,
        replay_buffer_kwargs={"velocities": list(velocities)},
        **sac_kwargs,
    )


def save_teacher(model: SAC, info: dict, folder: Path, staging: Path) -> None:
    """Write the teacher to `staging`, then rename it to `folder` (which must not exist)."""
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    tensors = {
        f"{name}.{key}": value.detach().contiguous()
        for name in NETWORKS
        for key, value in getattr(model, name).state_dict().items()
    }
    save_file(
        {**tensors, "log_ent_coef": model.log_ent_coef.detach().contiguous()}, str(staging / NETWORKS_FILE)
    )
    buffer = model.replay_buffer
    n = buffer.buffer_size if buffer.full else buffer.pos
    np.savez(staging / BUFFER_FILE, **{name: getattr(buffer, name)[:n] for name in BUFFER_ARRAYS})
    (staging / INFO_FILE).write_text(json.dumps({**info, "num_timesteps": model.num_timesteps}, indent=2))
    staging.rename(folder)


def load_teacher(folder: Path, env: gym.Env, info: dict, policy_kwargs: dict, sac_kwargs: dict) -> SAC:
    """The teacher saved in `folder` by `save_teacher`; refused unless it was trained as `info` says."""
    saved = json.loads((folder / INFO_FILE).read_text())
    num_timesteps = saved.pop("num_timesteps")
    if saved != info:
        changed = sorted(k for k in set(saved) | set(info) if saved.get(k) != info.get(k))
        raise ValueError(
            f"The SAC warm start in {folder} was trained with other settings ({changed}); build the zoo "
            "into a new --output_dir."
        )
    model = _new_teacher(env, info["velocities"], info["seed"], policy_kwargs, sac_kwargs)
    tensors = load_file(str(folder / NETWORKS_FILE))
    for name in NETWORKS:
        prefix = f"{name}."
        getattr(model, name).load_state_dict(
            {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
        )
    with torch.no_grad():
        model.log_ent_coef.copy_(tensors["log_ent_coef"])
    arrays = np.load(folder / BUFFER_FILE, allow_pickle=False)
    buffer = model.replay_buffer
    n = len(arrays["actions"])
    for name in BUFFER_ARRAYS:
        getattr(buffer, name)[:n] = arrays[name]
    buffer.pos, buffer.full = n % buffer.buffer_size, n == buffer.buffer_size
    model.num_timesteps = num_timesteps
    return model


def train_teacher(
    env: gym.Env,
    velocities: list[float],
    steps: int,
    seed: int,
    policy_kwargs: dict,
    sac_kwargs: dict,
    folder: Path,
    staging: Path,
) -> SAC:
    """SAC on all `velocities` at once (relabelled replay), saved to `folder`; reloaded from there if an
    earlier (interrupted) build of the same zoo saved it."""
    info = _teacher_info(velocities, steps, seed, policy_kwargs, sac_kwargs)
    if (folder / INFO_FILE).is_file():
        logging.info(f"Reusing the SAC warm start in {folder}")
        return load_teacher(folder, env, info, policy_kwargs, sac_kwargs)
    model = _new_teacher(env, velocities, seed, policy_kwargs, sac_kwargs)
    logging.info(f"SAC warm start: {steps} steps over {len(velocities)} training velocities")
    model.learn(total_timesteps=steps, callback=LogProgress(steps, every=max(1, steps // 20)))
    save_teacher(model, info, folder, staging)
    return model


def teacher_policy_at(folder: Path, velocity: float) -> GeneratedWeights:
    """The saved teacher's deterministic actor with its velocity input held at `velocity`, as zoo-architecture
    rows (1, out, in + 1) per layer: runnable by `ZooFeaturizer` / `act` like any zoo policy, at any velocity.
    """
    tensors = load_file(str(folder / NETWORKS_FILE))
    hidden = sorted({int(k.split(".")[2]) for k in tensors if k.startswith("actor.latent_pi.")})
    layers = [(tensors[f"actor.latent_pi.{i}.weight"], tensors[f"actor.latent_pi.{i}.bias"]) for i in hidden]
    layers.append((tensors["actor.mu.weight"], tensors["actor.mu.bias"]))
    layers[0] = fold_column(
        *layers[0], column=layers[0][0].shape[1] - 1, value=velocity
    )  # velocity: last input
    return [torch.cat([weight, bias[:, None]], dim=1).unsqueeze(0) for weight, bias in layers]


def fold_column(
    weight: torch.Tensor, bias: torch.Tensor, column: int, value: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """A Linear layer with input `column` held at `value`: that column moves into the bias (exact)."""
    return torch.cat([weight[:, :column], weight[:, column + 1 :]], dim=1), bias + value * weight[:, column]


def _fold_first_layer(sequential: nn.Sequential, column: int, velocity: float) -> dict[str, torch.Tensor]:
    """State dict of `sequential` with input `column` held at `velocity`."""
    state = {k: v.detach().clone() for k, v in sequential.state_dict().items()}
    first = next(name for name, module in sequential.named_children() if isinstance(module, nn.Linear))
    state[f"{first}.weight"], state[f"{first}.bias"] = fold_column(
        state[f"{first}.weight"], state[f"{first}.bias"], column, velocity
    )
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
