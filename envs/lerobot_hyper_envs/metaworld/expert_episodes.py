"""Meta-World's scripted expert, one episode at a time in `MetaworldTaskEnv`, as the demo recorder stores it:
in this process or in worker processes.

Nothing here imports LeRobot's config, env or dataset modules, and a job is plain data
(`ExpertEpisodeSettings`): a worker imports only this module and the env (Meta-World, MuJoCo, torch for the
resize), about a third of what the recorder's own imports cost.
"""

import multiprocessing
import os
import signal
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE

from .env import NEW_ROLLOUT_OPTION, MetaworldTaskEnv


@dataclass(frozen=True)
class ExpertEpisodeSettings:
    """How every episode of a recording runs and what each of its frames stores."""

    # `MetaworldTaskEnv` arguments but the task.
    env_kwargs: dict
    # Store Meta-World's 39-d observation as `observation.environment_state`.
    full_state: bool
    # Stop an episode after this many steps (None: the env's own limit).
    max_episode_steps: int | None
    # Steps recorded after the success step (within the step limit); 0: episodes end at success.
    post_success_steps: int

    @property
    def with_camera(self) -> bool:
        return self.env_kwargs["obs_type"].startswith("pixels")


# One episode: (task, reset seed, settings).
ExpertJob = tuple[str, int, ExpertEpisodeSettings]


def make_frame(observation: dict, action: np.ndarray, task: str, settings: ExpertEpisodeSettings) -> dict:
    frame = {OBS_STATE: observation["agent_pos"].astype(np.float32), ACTION: action, "task": task}
    if settings.with_camera:
        frame[OBS_IMAGE] = observation["pixels"]
    if settings.full_state:
        frame[OBS_ENV_STATE] = observation["environment_state"].astype(np.float32)
    return frame


def run_expert_episode(
    env: MetaworldTaskEnv, seed: int, settings: ExpertEpisodeSettings
) -> tuple[bool, list[dict]]:
    """Run the expert for one episode from `reset(seed)`. Returns (success, frames)."""
    observation, _ = env.reset(seed=seed, options={NEW_ROLLOUT_OPTION: True})
    frames = []
    max_steps = settings.max_episode_steps or env._max_episode_steps
    success, steps_after_success = False, 0
    for _ in range(max_steps):
        action = np.clip(env.expert_policy.get_action(env.raw_observation), -1.0, 1.0).astype(np.float32)
        frames.append(make_frame(observation, action, env.task_description, settings))
        steps_after_success += success
        observation, _, terminated, truncated, info = env.step(action)
        success |= info["is_success"]
        # The env terminates on success (unless post-success steps are recorded) and truncates at its step
        # limit.
        if terminated or truncated or (success and steps_after_success >= settings.post_success_steps):
            return success, frames
    return success, frames


# One env per task in each process, built on its first episode.
_ENVS: dict[str, MetaworldTaskEnv] = {}


def _env_for(task: str, settings: ExpertEpisodeSettings) -> MetaworldTaskEnv:
    if task not in _ENVS:
        for other in _ENVS.values():
            other.close()
        _ENVS.clear()
        _ENVS[task] = MetaworldTaskEnv(task=task, **settings.env_kwargs)
    return _ENVS[task]


def _run_job(job: ExpertJob) -> tuple[bool, list[dict]]:
    task, seed, settings = job
    return run_expert_episode(_env_for(task, settings), seed, settings)


def single_threaded_torch() -> None:
    # Resizing one frame is tiny work: torch's intra-op threads only fight MuJoCo's renderer for the cores.
    torch.set_num_threads(1)


def _worker_init() -> None:
    # Each worker renders on one core: Mesa's software rasteriser would otherwise start a thread per core in
    # every worker (read when the worker's GL context is created, at its first frame).
    os.environ["LP_NUM_THREADS"] = "1"
    # Ctrl-C reaches the whole process group: the main process alone decides to stop (after the current
    # episode).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    single_threaded_torch()


def expert_episodes(jobs: list[ExpertJob], num_workers: int) -> Iterator[tuple[bool, list[dict]]]:
    """(success, frames) of each job, in job order; with workers, several episodes run at once."""
    if num_workers == 0:
        try:
            yield from map(_run_job, jobs)
        finally:
            for env in _ENVS.values():
                env.close()
            _ENVS.clear()
        return
    # forkserver: workers must not inherit this process's torch threads or GL contexts. They fork from a
    # server that has imported this module once.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([__name__])
    pool = ProcessPoolExecutor(num_workers, mp_context=context, initializer=_worker_init)
    try:
        yield from pool.map(_run_job, jobs)
    finally:  # a stopped recording waits for the running episodes only
        pool.shutdown(wait=True, cancel_futures=True)
