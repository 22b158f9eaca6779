"""Demo-recording speed: frames per second `lerobot-hyper-record` saves, against LeRobot's own Meta-World env
(one run).

Every path runs Meta-World's scripted expert on the same tasks and episode seeds and writes a LeRobotDataset
v3.0 to disk (`add_frame` / `save_episode`, images as PNG in the parquet files), timed from the first reset to
the finished dataset:

- `lerobot_env`: the baseline, LeRobot's `MetaworldEnv` (what the recorder used before): every step
  rendered at its native 480x480 with 4x multisampling and a 4096 shadow map, resized to `--image_size`;
- `pixels`: `lerobot-hyper-record --image_size=<size>`: the mw_multitask env rendered once at its default size
  (`default_render_size`), no reflection pass;
- `pixels_workers`: the same with `--num_workers=2` (episodes recorded in 2 worker processes);
- `state`: `--obs_type=agent_pos --full_state=true`: no camera, nothing rendered.

Goals: pixels >= 5x and state >= 100x the baseline's frames per second, the saved frames within the eval env's
tolerance of the baseline's (tests/envs/metaworld/test_record_metaworld.py checks that).

    python bench/bench_recording.py                       # 2 tasks x 4 episodes, 64 px
    python bench/bench_recording.py --episodes 1          # smoke test
"""

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from common import command_line, print_machine, write_results
from datasets.utils.logging import disable_progress_bar
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_hyper.images import resize_uint8_hwc
from lerobot_hyper.lerobot_compat import lerobot_metaworld_module
from lerobot_hyper_envs.dataset_writer import OutputDatasetConfig
from lerobot_hyper_envs.metaworld.record import (
    FPS,
    ROBOT_TYPE,
    MetaworldRecordConfig,
    MetaworldTasksConfig,
    dataset_features,
    episode_seed,
    record,
)

GOALS = {"pixels": 5.0, "state": 100.0}


def record_with_lerobot_env(tasks: list[str], episodes: int, image_size: int, root: Path) -> int:
    """The baseline: LeRobot's Meta-World env at 480x480, each frame resized, written as the recorder
    writes."""
    cfg = MetaworldRecordConfig(
        env=MetaworldTasksConfig(task=",".join(tasks)),
        image_size=image_size,
        dataset=OutputDatasetConfig(root=root),
    )
    dataset = LeRobotDataset.create(
        repo_id="local/bench",
        fps=FPS,
        features=dataset_features(cfg),
        root=root,
        robot_type=ROBOT_TYPE,
        use_videos=False,
    )
    frames = 0
    for task in tasks:
        env = lerobot_metaworld_module().MetaworldEnv(task=task, obs_type="pixels_agent_pos")
        for k in range(episodes):
            seed = episode_seed(0, task, k)
            np.random.seed(seed)  # LeRobot 0.4.4's env draws positions from NumPy's global RNG
            observation, _ = env.reset(seed=seed)
            for _ in range(env._max_episode_steps):
                action = np.clip(env.expert_policy.get_action(env._env._get_obs()), -1, 1).astype(np.float32)
                dataset.add_frame(
                    {
                        "observation.image": resize_uint8_hwc(observation["pixels"], image_size),
                        "observation.state": observation["agent_pos"].astype(np.float32),
                        "action": action,
                        "task": env.task_description,
                    }
                )
                frames += 1
                observation, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
            dataset.save_episode()
        env.close()
    dataset.finalize()
    return frames


def record_with_recorder(tasks: list[str], episodes: int, root: Path, **flags) -> int:
    cfg = MetaworldRecordConfig(
        env=MetaworldTasksConfig(task=",".join(tasks)),
        episodes_per_task=episodes,
        dataset=OutputDatasetConfig(repo_id="local/bench", root=root),
        keep_failed=True,
        **flags,
    )
    return sum(summary.frames for summary in record(cfg))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tasks", nargs="+", default=["drawer-close-v3", "button-press-topdown-v3"])
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--image_size", type=int, default=64)
    args = parser.parse_args()
    machine = print_machine()
    torch.set_num_threads(1)  # as lerobot-hyper-record's main()
    disable_progress_bar()
    paths = {
        "lerobot_env": lambda root: record_with_lerobot_env(args.tasks, args.episodes, args.image_size, root),
        "pixels": lambda root: record_with_recorder(
            args.tasks, args.episodes, root, image_size=args.image_size
        ),
        "pixels_workers": lambda root: record_with_recorder(
            args.tasks, args.episodes, root, image_size=args.image_size, num_workers=2
        ),
        "state": lambda root: record_with_recorder(
            args.tasks, args.episodes, root, obs_type="agent_pos", full_state=True
        ),
    }
    rows = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name, run in paths.items():
            root = Path(scratch) / name
            start = time.perf_counter()
            frames = run(root)
            seconds = time.perf_counter() - start
            shutil.rmtree(root)
            rows[name] = {"frames": frames, "seconds": seconds, "fps": frames / seconds}
            print(f"{name:<16} {frames:>6} frames {seconds:8.1f} s {frames / seconds:9.1f} frames/s")
    base = rows["lerobot_env"]["fps"]
    for row in rows.values():
        row["speedup"] = row["fps"] / base
    goals = {
        name: {
            "target": target,
            "speedup": max(r["speedup"] for n, r in rows.items() if n.startswith(name)),
        }
        for name, target in GOALS.items()
    }
    for goal in goals.values():
        goal["met"] = goal["speedup"] >= goal["target"]
    for name, goal in goals.items():
        print(
            f"{name}: {goal['speedup']:.1f}x the baseline's frames per second (goal >= {goal['target']}x: "
            f"{'met' if goal['met'] else 'not met'})"
        )
    write_results(
        "recording",
        command_line("bench_recording.py"),
        {
            "settings": vars(args),
            "rows": rows,
            "goals": goals,
            "load_average_at_start": machine["load_average_at_start"],
        },
    )


if __name__ == "__main__":
    main()
