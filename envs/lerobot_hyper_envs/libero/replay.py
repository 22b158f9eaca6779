"""Replay LIBERO's hdf5 demonstrations in the LIBERO simulator into a LeRobotDataset with the `lerobot/libero`
schema.

LIBERO has no scripted experts, so the demos are the human teleoperation files LIBERO distributes
(`<task>_demo.hdf5`: `data/demo_<i>/actions` and `.../states`, the flattened MuJoCo state before each action,
and `data.attrs["problem_info"]` with the instruction). Each demo is replayed the way OpenVLA regenerated the
datasets the Hub's LIBERO sets come from: LeRobot's own `LiberoEnv` (the env of `lerobot-eval
--env.type=libero`) is put into the demo's first state and steps through its actions; frames are what that env
then shows a policy (`schema.observation_to_frame`). A replay stops when the simulator reports success; demos
that never succeed are dropped unless `--keep_failed=true`. The summary reports how far each replay drifted
from the recorded states.

The dataset is written to `<root>.partial` and moved to `--dataset.root` when complete; an interrupted run
(SIGINT, SIGTERM) keeps its finished demos there and `--resume=true` continues it
(`lerobot_hyper_envs.dataset_writer`).

Example:
    lerobot-hyper-libero-replay --hdf5=/data/libero_90 --dataset.root=data/libero90_replayed \
        --dataset.repo_id=local/libero90
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import torch
from lerobot.configs import parser
from lerobot.utils.constants import ACTION
from lerobot.utils.utils import init_logging

from lerobot_hyper.deprecated_flags import accept_deprecated_flags
from lerobot_hyper.errors import ConfigError, ConfigPathError
from lerobot_hyper.interrupts import exit_on_interrupt

from ..dataset_writer import (
    DEPRECATED_DATASET_FLAGS,
    DatasetSpec,
    DatasetWriter,
    GroupSummary,
    SourceEpisode,
    flag_settings,
)
from .schema import FPS, ROBOT_TYPE, LiberoDatasetConfig, libero_features, observation_to_frame

# A no-op as OpenVLA's regeneration defines it: no arm motion and the gripper command unchanged.
NOOP_ARM_NORM = 1e-4


@dataclass
class LiberoReplayConfig:
    # Comma list of LIBERO hdf5 files and/or directories holding them (every `*.hdf5` inside).
    hdf5: str
    # The dataset written; its repo id defaults to `local/libero_replayed`.
    dataset: LiberoDatasetConfig = field(default_factory=LiberoDatasetConfig)
    # Continue the interrupted run of these flags from `<root>.partial`, skipping its finished demos.
    resume: bool = False
    # Keep demos whose replay never reaches success (counted as failed either way).
    keep_failed: bool = False
    # Leave out frames whose action is a no-op (OpenVLA's filter behind the `*_no_noops` Hub sets).
    drop_noops: bool = False
    # Replay at most this many demos per file (default: all).
    max_demos: int | None = None

    def __post_init__(self):
        if self.max_demos is not None and self.max_demos < 1:
            raise ConfigError(f"--max_demos must be positive, got {self.max_demos}.")
        self.files  # noqa: B018  (validates --hdf5 early)
        self.dataset.resolve("local/libero_replayed")

    @property
    def files(self) -> list[Path]:
        files = []
        for item in (part.strip() for part in self.hdf5.split(",") if part.strip()):
            path = Path(item)
            if path.is_dir():
                files += sorted(path.glob("*.hdf5"))
            elif path.is_file():
                files.append(path)
            else:
                raise ConfigPathError(f"--hdf5: {path} is neither an hdf5 file nor a directory.")
        if not files:
            raise ConfigPathError(f"--hdf5={self.hdf5!r} names no hdf5 file.")
        names = [path.name for path in files]
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:  # the summary and the resume bookkeeping know a file by its name
            raise ConfigError(
                f"--hdf5 names several files called {repeated}; give each file a distinct name."
            )
        return files


def demo_names(data: h5py.Group) -> list[str]:
    return sorted(data.keys(), key=lambda name: int(name.split("_")[-1]))


def find_task(bddl_name: str):
    """(suite, suite name, task id) of the LIBERO task whose bddl file is `bddl_name`."""
    from .config import libero_benchmark

    benchmark = libero_benchmark()
    for suite_name, suite_cls in benchmark.get_benchmark_dict().items():
        suite = suite_cls()
        for task_id, task in enumerate(suite.tasks):
            if task.bddl_file == bddl_name:
                return suite, suite_name, task_id
    raise ValueError(f"No installed LIBERO suite has a task with bddl file {bddl_name!r}.")


def bddl_file_of(data: h5py.Group, path: Path) -> str:
    """The bddl file name a LIBERO hdf5 records (its absolute path is that of the machine it was recorded
    on)."""
    if "bddl_file_name" in data.attrs:
        return Path(str(data.attrs["bddl_file_name"])).name
    if "env_args" in data.attrs:
        return Path(json.loads(data.attrs["env_args"])["env_kwargs"]["bddl_file_name"]).name
    raise KeyError(
        f"{path}: data.attrs has neither 'bddl_file_name' nor 'env_args'; is it a LIBERO demo file?"
    )


def is_noop(action: np.ndarray, previous: np.ndarray | None) -> bool:
    return np.linalg.norm(action[:-1]) < NOOP_ARM_NORM and previous is not None and action[-1] == previous[-1]


def replay_demo(writer: DatasetWriter, env, demo: h5py.Group, cfg: LiberoReplayConfig) -> tuple[bool, float]:
    """Replay one demo into the dataset's episode buffer. Returns (success, max state drift)."""
    actions = np.asarray(demo["actions"], dtype=np.float32)
    states = np.asarray(demo["states"])
    env.reset(
        seed=0
    )  # sets LeRobot's control mode; the demo's own first state replaces the scene right after
    observation = env._format_raw_obs(env._env.set_init_state(states[0]))
    drift, previous, success = 0.0, None, False
    for step, action in enumerate(actions):
        drift = max(drift, float(np.abs(env._env.sim.get_state().flatten() - states[step]).max()))
        if not (cfg.drop_noops and is_noop(action, previous)):
            writer.add_frame(
                {**observation_to_frame(observation), ACTION: action, "task": env.task_description}
            )
        previous = action
        observation, _, terminated, _, info = env.step(action)
        if terminated:
            success = bool(info["is_success"])
            break
    return success, drift


def replay_file(
    writer: DatasetWriter, path: Path, episodes: list[SourceEpisode], cfg: LiberoReplayConfig
) -> None:
    """Replay the pending demos (`episodes`, numbered in `demo_names` order) of one hdf5 file."""
    from lerobot.envs.libero import LiberoEnv

    with h5py.File(path, "r") as f:
        data = f["data"]
        suite, suite_name, task_id = find_task(bddl_file_of(data, path))
        # No LIBERO init states and no settling steps: the demo's own first state is the start.
        env = LiberoEnv(
            task_suite=suite,
            task_id=task_id,
            task_suite_name=suite_name,
            init_states=False,
            num_steps_wait=0,
            obs_type="pixels_agent_pos",
        )
        names = demo_names(data)
        try:
            for episode in writer.until_stopped(episodes):
                success, drift = replay_demo(writer, env, data[names[episode.index]], cfg)
                writer.finish_episode(episode, success, max_state_drift=drift)
        finally:
            env.close()


def demo_count(path: Path, max_demos: int | None) -> int:
    with h5py.File(path, "r") as f:
        return len(demo_names(f["data"])[:max_demos])


@parser.wrap()
def replay(cfg: LiberoReplayConfig) -> list[GroupSummary]:
    files = cfg.files
    logging.info(f"Replaying the demos of {len(files)} LIBERO hdf5 file(s)")
    spec = DatasetSpec(
        repo_id=cfg.dataset.repo_id,
        root=cfg.dataset.root,
        fps=FPS,
        features=libero_features(cfg.dataset.video),
        robot_type=ROBOT_TYPE,
        use_videos=cfg.dataset.video,
    )
    writer = DatasetWriter(
        "lerobot-hyper-libero-replay",
        spec,
        flag_settings(cfg),
        cfg.resume,
        cfg.keep_failed,
        title="LIBERO demo replay",
        nothing_recorded="No replay succeeded ({failed} failed)",
        group_header="file",
        failed_what="demos whose replay never succeeded",
    )
    episodes = [SourceEpisode(path.name, k) for path in files for k in range(demo_count(path, cfg.max_demos))]
    with writer:
        pending = writer.pending(episodes)
        for path in files:
            mine = [e for e in pending if e.group == path.name]
            if mine and not writer.stop_requested:
                replay_file(writer, path, mine, cfg)
    return writer.summaries


def main():
    init_logging()
    torch.set_num_threads(1)  # frame conversion is tiny; torch threads would only compete with the renderer
    accept_deprecated_flags(DEPRECATED_DATASET_FLAGS, "lerobot-hyper-libero-replay")
    exit_on_interrupt(replay)


if __name__ == "__main__":
    main()
