"""Record Meta-World scripted-expert demos as a LeRobotDataset v3.0 that matches `--env.type=metaworld` evaluation.

Frames come from LeRobot's own env class (`lerobot.envs.metaworld.MetaworldEnv`, `obs_type="pixels_agent_pos"`), so
the camera (corner2 with LeRobot's pose patch), the image flip, the object/goal randomisation and the task strings
are exactly those a policy sees under `lerobot-eval --env.type=metaworld`. Each step renders at the env's native
480x480 and is resized with `lerobot_hyper.images.resize_uint8_hwc`, the function the policies apply to evaluation
frames. Actions come from Meta-World's scripted expert (`metaworld.policies`), clipped to [-1, 1] as executed.

Seeds: episode k of task t resets with `seed + SEED_STRIDE * MT50.index(t) + k`, so no two tasks share a seed and a
task's demos do not depend on which other tasks are recorded in the same run.

Example:
    lerobot-hyper-record --env.task=MT10 --episodes_per_task=10 --root=data/metaworld_mt10
    lerobot-hyper-record --env.task=reach-v3,push-v3 --episodes_per_task=2 --full_state=true --root=/tmp/mw_demo
"""

import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.video_utils import VideoEncodingManager
from lerobot.envs.configs import MetaworldEnv as MetaworldEnvConfig
from lerobot.envs.metaworld import ACTION_DIM, OBS_DIM as AGENT_POS_DIM, MetaworldEnv
from lerobot.utils.constants import ACTION, HF_LEROBOT_HOME, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE
from lerobot.utils.utils import init_logging
from tqdm import tqdm

from lerobot_hyper.images import resize_uint8_hwc
from lerobot_hyper_envs.metaworld.splits import MT50, resolve_tasks
from lerobot_hyper_envs.recording_summary import print_recording_summary

FPS = MetaworldEnvConfig().fps  # what `--env.type=metaworld` declares (80)
ROBOT_TYPE = "sawyer"
SEED_STRIDE = 10_000  # seeds reserved per task: caps --episodes_per_task
# Meta-World's observation: hand xyz, gripper, object poses (one 18-d frame), the previous frame, goal xyz.
FRAME_DIM = 18
RAW_OBS_DIM = 39


@dataclass
class MetaworldTasksConfig:
    # Comma list of Meta-World v3 task names (e.g. `reach-v3,push-v3`) and/or named splits: MT10, MT50,
    # ML10_train, ML10_test, ML45_train, ML45_test, or LeRobot's groups easy, medium, hard, very_hard.
    task: str


@dataclass
class MetaworldRecordConfig:
    env: MetaworldTasksConfig
    # Expert episodes run per task. Failed ones are dropped unless `keep_failed`, so a task may end up with fewer.
    episodes_per_task: int = 10
    # Dataset id written to the metadata. Defaults to `local/metaworld_<tasks>`.
    repo_id: str | None = None
    # Output directory; must not exist yet. Defaults to `$HF_LEROBOT_HOME/<repo_id>`.
    root: Path | None = None
    # Base seed; see the module docstring for the per-episode scheme.
    seed: int = 0
    # Side of the square `observation.image` the 480x480 render is resized to.
    image_size: int = 128
    # Also store the raw 39-d Meta-World observation as `observation.environment_state`.
    full_state: bool = False
    # Store `observation.image` as an MP4 video feature instead of PNG images inside the parquet files.
    video: bool = False
    # Keep episodes in which the expert did not succeed (they are counted as failed either way).
    keep_failed: bool = False
    # Stop an episode after this many steps (default: the env's own limit, 500).
    max_episode_steps: int | None = None

    def __post_init__(self):
        if not 1 <= self.episodes_per_task <= SEED_STRIDE:
            raise ValueError(
                f"--episodes_per_task must be in [1, {SEED_STRIDE}], got {self.episodes_per_task}."
            )
        if self.image_size < 1:
            raise ValueError(f"--image_size must be positive, got {self.image_size}.")
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ValueError(f"--max_episode_steps must be positive, got {self.max_episode_steps}.")
        if self.repo_id is None:
            self.repo_id = "local/metaworld_" + self.env.task.replace(" ", "").replace(",", "_")
        self.root = HF_LEROBOT_HOME / self.repo_id if self.root is None else Path(self.root)


@dataclass
class TaskSummary:
    task: str
    recorded: int = 0  # episodes saved to the dataset
    failed: int = 0  # episodes in which the expert did not succeed (dropped unless --keep_failed)
    frames: int = 0  # frames saved to the dataset


def episode_seed(seed: int, task: str, episode_index: int) -> int:
    """The seed episode `episode_index` of `task` resets with (see the module docstring)."""
    return seed + SEED_STRIDE * MT50.index(task) + episode_index


def dataset_features(cfg: MetaworldRecordConfig) -> dict[str, dict]:
    features = {
        OBS_IMAGE: {
            "dtype": "video" if cfg.video else "image",
            "shape": (cfg.image_size, cfg.image_size, 3),
            "names": ["height", "width", "channels"],
        },
        OBS_STATE: {"dtype": "float32", "shape": (AGENT_POS_DIM,), "names": None},
        ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
    }
    if cfg.full_state:
        features[OBS_ENV_STATE] = {"dtype": "float32", "shape": (RAW_OBS_DIM,), "names": None}
    return features


def raw_observation(env: MetaworldEnv, previous: np.ndarray | None = None) -> np.ndarray:
    """The 39-d Meta-World observation behind LeRobot's `agent_pos`; the expert policies act on it.

    Call after `env.reset()` (LeRobot 0.6 builds the simulator `env._env` lazily there). `_get_obs()` stacks the
    current frame onto the last frame it built, and `step` has built the current one already, so the earlier half
    is restored from `previous` (this step's predecessor) to match what Meta-World's `step` returns.
    """
    raw = env._env._get_obs()
    if previous is not None:
        raw[FRAME_DIM : 2 * FRAME_DIM] = previous[:FRAME_DIM]
    return raw


def make_frame(
    observation: dict, raw_obs: np.ndarray, action: np.ndarray, task: str, cfg: MetaworldRecordConfig
) -> dict:
    frame = {
        OBS_IMAGE: resize_uint8_hwc(observation["pixels"], cfg.image_size),
        OBS_STATE: observation["agent_pos"].astype(np.float32),
        ACTION: action,
        "task": task,
    }
    if cfg.full_state:
        frame[OBS_ENV_STATE] = raw_obs.astype(np.float32)
    return frame


def record_episode(
    dataset: LeRobotDataset, env: MetaworldEnv, seed: int, cfg: MetaworldRecordConfig
) -> tuple[bool, int]:
    """Run the expert for one episode, adding each frame to the dataset's episode buffer. Returns (success, frames)."""
    # LeRobot 0.4.4's env draws object and goal positions from NumPy's global RNG; 0.6 seeds them from `reset(seed)`.
    np.random.seed(seed)
    observation, _ = env.reset(seed=seed)
    raw_obs = raw_observation(env)
    max_steps = cfg.max_episode_steps or env._max_episode_steps
    for step in range(1, max_steps + 1):
        action = np.clip(env.expert_policy.get_action(raw_obs), -1.0, 1.0).astype(np.float32)
        dataset.add_frame(make_frame(observation, raw_obs, action, env.task_description, cfg))
        observation, _, terminated, truncated, info = env.step(action)
        # LeRobot's env terminates on success and truncates at its step limit.
        if terminated or truncated:
            return info["is_success"], step
        raw_obs = raw_observation(env, previous=raw_obs)
    return False, max_steps


def record_task(
    dataset: LeRobotDataset, task: str, cfg: MetaworldRecordConfig, progress: tqdm
) -> TaskSummary:
    summary = TaskSummary(task)
    env = MetaworldEnv(task=task, obs_type="pixels_agent_pos")
    try:
        for episode_index in range(cfg.episodes_per_task):
            success, num_frames = record_episode(
                dataset, env, episode_seed(cfg.seed, task, episode_index), cfg
            )
            summary.failed += not success
            if success or cfg.keep_failed:
                dataset.save_episode()
                summary.recorded += 1
                summary.frames += num_frames
            else:
                dataset.clear_episode_buffer()
            progress.set_postfix(task=task, failed=summary.failed)
            progress.update()
    finally:
        env.close()
    return summary


@parser.wrap()
def record(cfg: MetaworldRecordConfig) -> list[TaskSummary]:
    tasks = resolve_tasks(cfg.env.task)
    if cfg.root.exists():
        raise FileExistsError(f"--root={cfg.root} already exists; pass a directory that does not exist yet.")
    logging.info(f"Recording {cfg.episodes_per_task} expert episode(s) per task for {len(tasks)} task(s)")

    dataset = LeRobotDataset.create(
        repo_id=cfg.repo_id,
        fps=FPS,
        features=dataset_features(cfg),
        root=cfg.root,
        robot_type=ROBOT_TYPE,
        use_videos=cfg.video,
    )
    progress = tqdm(total=len(tasks) * cfg.episodes_per_task, desc="expert episodes", unit="episode")
    # Finalizes the dataset (closes its parquet writers) even if recording is interrupted.
    with VideoEncodingManager(dataset), progress:
        summaries = [record_task(dataset, task, cfg, progress) for task in tasks]

    print_recording_summary(f"Meta-World expert demos, repo_id={cfg.repo_id}", "task",
                            [(s.task, s.recorded, s.failed, s.frames) for s in summaries], cfg.root, cfg.keep_failed,
                            with_total=True)
    if not any(summary.recorded for summary in summaries):
        shutil.rmtree(cfg.root)
        raise RuntimeError(
            f"The expert failed all {sum(s.failed for s in summaries)} episode(s), so no dataset was written "
            f"(removed {cfg.root}). Check --max_episode_steps, or pass --keep_failed=true to keep failed episodes."
        )
    return summaries


def main():
    init_logging()
    # Resizing one frame is tiny work: torch's intra-op threads only fight MuJoCo's CPU renderer for the cores
    # (about 30x slower resizes on a busy 2-core machine). Results are identical with any thread count.
    torch.set_num_threads(1)
    record()


if __name__ == "__main__":
    main()
