"""Rollouts of zoo policies in LeRobot's envs, through the observation path `lerobot-eval` uses.

`lerobot-hyper-zoo` measures each saved policy (`ZooEvaluator`: success rate and average return, episodes
ending at success as in `lerobot-eval`) and records each saved policy's own rollouts (`record_rollouts`),
which Gen-HypRL pairs with that policy's parameters: the first frames give the behaviour embedding's
trajectory, the frames after success its post-success states.
"""

import dataclasses
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch
from lerobot.configs.types import FeatureType
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs import factory
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_hyper.lerobot_compat import episode_success, observation_to_batch
from lerobot_hyper.target_mlp import GeneratedWeights
from lerobot_policy_hyper.gen_hyprl.zoo.featurizer import ZooFeaturizer, act

from .tasks import RETURN_ONLY_ENV_TYPES, env_task_for, make_task_env

PolicyFn = Callable[[dict[str, Tensor]], Tensor]
# Rollout r of a zoo build (its episode index in the rollouts dataset) resets with seed + ROLLOUT_SEED_OFFSET
# + r: apart from the measurement episodes' seeds, and each rollout with its own object and goal positions.
ROLLOUT_SEED_OFFSET = 100_000


def make_vector_env(env_cfg: EnvConfig, task: str, n_envs: int) -> gym.vector.VectorEnv:
    # `factory.make_env` at call time: on LeRobot 0.4.4 building this package's env configs routes it.
    envs = factory.make_env(dataclasses.replace(env_cfg, task=task), n_envs=n_envs)
    (vector_env,) = [env for suite in envs.values() for env in suite.values()]
    return vector_env


def rollout(
    vector_env: gym.vector.VectorEnv,
    policy: PolicyFn,
    seed: int,
    on_step: Callable[[dict[str, Tensor], np.ndarray], None] | None = None,
    post_success_steps: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One episode per sub-env, as `lerobot-eval` runs it. Returns (success, sum of rewards) per sub-env.

    With `post_success_steps` (envs that run on past success), each sub-env's episode stops that many steps
    after its first success step; its return counts the rewards up to success, as an episode ending there
    would.
    """
    n = vector_env.num_envs
    observation, _ = vector_env.reset(seed=[seed + i for i in range(n)])
    done = np.zeros(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    steps_after_success = np.zeros(n, dtype=int)
    total_reward = np.zeros(n)
    for _ in range(vector_env.call("_max_episode_steps")[0]):
        batch = observation_to_batch(vector_env, observation)
        with torch.no_grad():
            action = policy(batch).numpy()
        if on_step is not None:
            on_step(batch, action)
        observation, reward, terminated, truncated, info = vector_env.step(action)
        total_reward += np.where(done | success, 0.0, reward)
        steps_after_success += success
        if post_success_steps is not None:
            success |= np.asarray(info["is_success"], dtype=bool)
            done |= steps_after_success >= post_success_steps
        ended = (terminated | truncated) & ~done
        success |= episode_success(info, ended)
        done |= ended
        if done.all():
            break
    return success, total_reward


def zoo_policy_fn(featurizer: ZooFeaturizer, weights: GeneratedWeights) -> PolicyFn:
    """Sub-env k runs weight set k (one env per policy)."""
    architecture = featurizer.architecture
    count = weights[0].shape[0]
    return lambda batch: act(featurizer(batch), weights, architecture, torch.arange(count))


@dataclasses.dataclass
class Measurement:
    success: float | None
    mean_return: float | None


class ZooEvaluator:
    """Measures sets of zoo policies of one task: one sub-env per policy, `episodes` episodes each."""

    def __init__(self, env_cfg: EnvConfig, featurizer: ZooFeaturizer, episodes: int, seed: int):
        self.env_cfg, self.featurizer, self.episodes, self.seed = env_cfg, featurizer, episodes, seed
        self._env: gym.vector.VectorEnv | None = None
        self._env_key: tuple[str, int] | None = None

    def _vector_env(self, task: str, n_envs: int) -> gym.vector.VectorEnv:
        if self._env_key != (task, n_envs):  # building Meta-World envs is slow: reuse them across checkpoints
            self.close()
            self._env, self._env_key = make_vector_env(self.env_cfg, task, n_envs), (task, n_envs)
        return self._env

    def measure(self, instruction: str, weights: GeneratedWeights) -> list[Measurement]:
        count = weights[0].shape[0]
        vector_env = self._vector_env(env_task_for(self.env_cfg, instruction), count)
        policy = zoo_policy_fn(self.featurizer, weights)
        results = [rollout(vector_env, policy, self.seed + e * count) for e in range(self.episodes)]
        success = np.mean([r[0] for r in results], axis=0)
        returns = np.mean([r[1] for r in results], axis=0)
        if not np.isfinite(returns).all():
            raise FloatingPointError(
                f"Zoo policies of {instruction!r} got non-finite returns {returns.tolist()}."
            )
        reports_success = self.env_cfg.type not in RETURN_ONLY_ENV_TYPES
        return [
            Measurement(float(s) if reports_success else None, float(r))
            for s, r in zip(success, returns, strict=True)
        ]

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env, self._env_key = None, None


def rollout_features(env_cfg: EnvConfig) -> dict[str, dict]:
    """LeRobotDataset features of recorded rollouts: every observation the env gives, under LeRobot's keys."""
    features = {}
    for raw_key, feature in env_cfg.features.items():
        key = env_cfg.features_map[raw_key]
        if feature.type is FeatureType.VISUAL:
            features[key] = {
                "dtype": "image",
                "shape": tuple(feature.shape),
                "names": ["height", "width", "channels"],
            }
        else:
            features[key] = {"dtype": "float32", "shape": tuple(feature.shape), "names": None}
    if ACTION not in features:
        raise ValueError(f"--env.type={env_cfg.type} declares no '{ACTION}' feature.")
    return features


def _frame_value(value: Tensor, spec: dict) -> np.ndarray:
    if (
        spec["dtype"] == "image"
    ):  # observation_to_batch made it float CHW in [0, 1]; stored as the env gave it
        return (value * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()
    return value.numpy().astype(np.float32)


class RolloutRecorder:
    """Records zoo policies' own rollouts into a LeRobotDataset, each episode running `post_success_steps`
    steps past its success (to the step limit if it never succeeds); one env per task, reused across
    checkpoints.
    """

    def __init__(self, env_cfg: EnvConfig, featurizer: ZooFeaturizer, post_success_steps: int):
        self.env_cfg, self.featurizer, self.post_success_steps = env_cfg, featurizer, post_success_steps
        self.features = rollout_features(env_cfg)
        self._env: gym.vector.VectorEnv | None = None
        self._task: str | None = None

    def record(
        self,
        dataset: LeRobotDataset,
        task: str,
        instruction: str,
        weights: GeneratedWeights,
        first_seed: int,
        episodes: int,
    ) -> list[int]:
        """Append `episodes` rollouts of one policy to `dataset`; returns their episode indices in it."""
        if self._task != task:
            self.close()
            self._env, self._task = (
                gym.vector.SyncVectorEnv([lambda: make_task_env(self.env_cfg, task)]),
                task,
            )

        def add_frame(batch: dict[str, Tensor], action: np.ndarray) -> None:
            frame = {
                key: _frame_value(batch[key][0], spec) for key, spec in self.features.items() if key != ACTION
            }
            dataset.add_frame({**frame, ACTION: action[0].astype(np.float32), "task": instruction})

        indices = []
        for episode in range(episodes):
            rollout(
                self._env,
                zoo_policy_fn(self.featurizer, weights),
                first_seed + episode,
                on_step=add_frame,
                post_success_steps=self.post_success_steps,
            )
            indices.append(dataset.meta.total_episodes)
            dataset.save_episode()
        return indices

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env, self._task = None, None
