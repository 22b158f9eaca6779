"""Where `lerobot-hyper-record`'s time goes, per recording mode (cProfile, one process, one thread).

For each mode it records the same tasks and episodes and prints the share of the recording's time spent in:
rendering (MuJoCo's renderer and reading its pixels), resizing frames, simulating (Meta-World's step and
reset, the scripted expert), LeRobot's dataset writing (`add_frame`, `save_episode`, and inside it
`embed_images`, a per-row `datasets.map` the package's writer skips for datasets without images), and the
rest.

    python bench/profile_recording.py                     # pixels at 64 px and state only, 2 tasks x 3
    episodes
"""

import argparse
import cProfile
import pstats
import shutil
import tempfile
from pathlib import Path

import torch
from common import command_line, print_machine, write_results
from datasets.utils.logging import disable_progress_bar

from lerobot_hyper_envs.dataset_writer import OutputDatasetConfig
from lerobot_hyper_envs.metaworld.record import MetaworldRecordConfig, MetaworldTasksConfig, record

# (label, substrings of "file:function" whose cumulative time is that part); the first match of a call tree
# wins, so nested parts (embed_images inside save_episode) are listed before their parents.
PARTS = (
    ("render", ("mjr_render", "mjr_readPixels")),
    ("resize", ("images.py:resize_uint8_hwc",)),
    ("dataset: embed_images", ("utils.py:embed_images",)),
    ("dataset: save_episode (rest)", ("lerobot_dataset.py:save_episode",)),
    ("dataset: add_frame", ("lerobot_dataset.py:add_frame",)),
    ("simulation and expert", ("sawyer_xyz_env.py:step", "sawyer_xyz_env.py:reset", "get_action")),
)


def cumulative(stats: pstats.Stats, needle: str) -> float:
    total = 0.0
    for (path, _, name), (_, _, _, cum, _) in stats.stats.items():
        if needle in f"{Path(path).name}:{name}" or needle == name:
            total += cum
    return total


def profile(cfg: MetaworldRecordConfig) -> dict[str, float]:
    profiler = cProfile.Profile()
    profiler.enable()
    record(cfg)
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = stats.total_tt
    shares, accounted = {}, 0.0
    for label, needles in PARTS:
        seconds = sum(cumulative(stats, needle) for needle in needles)
        if label == "dataset: save_episode (rest)":
            seconds -= shares["dataset: embed_images"] * total
        shares[label] = seconds / total
        accounted += seconds
    shares["other"] = max(0.0, 1 - accounted / total)
    shares["total_s"] = total
    return shares


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tasks", default="drawer-close-v3,button-press-topdown-v3")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--image_size", type=int, default=64)
    args = parser.parse_args()
    machine = print_machine()
    torch.set_num_threads(1)
    disable_progress_bar()
    modes = {
        "pixels": {"image_size": args.image_size},
        "state": {"obs_type": "agent_pos", "full_state": True},
    }
    results = {}
    with tempfile.TemporaryDirectory() as scratch:
        for mode, flags in modes.items():
            root = Path(scratch) / mode
            cfg = MetaworldRecordConfig(
                env=MetaworldTasksConfig(task=args.tasks),
                episodes_per_task=args.episodes,
                dataset=OutputDatasetConfig(repo_id="local/profile", root=root),
                keep_failed=True,
                **flags,
            )
            results[mode] = profile(cfg)
            shutil.rmtree(root)
            print(f"{mode} ({results[mode]['total_s']:.1f} s under cProfile):")
            for label, share in results[mode].items():
                if label != "total_s":
                    print(f"  {label:<32} {100 * share:5.1f} %")
    write_results(
        "profile_recording",
        command_line("profile_recording.py"),
        {
            "settings": vars(args),
            "shares": results,
            "load_average_at_start": machine["load_average_at_start"],
        },
    )


if __name__ == "__main__":
    main()
