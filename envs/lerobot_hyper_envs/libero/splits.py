"""DeTaCH's LIBERO-90 split (paper Appendix A.6.1, Table 20): 10 held-out tasks for few-shot adaptation, 80
for training; and the episodes of a LIBERO-90 LeRobotDataset that belong to either side.

The paper writes scenes as `KITCHEN1`; LIBERO names them `KITCHEN_SCENE1`. Datasets carry instructions, not
task ids, and 12 LIBERO-90 instructions name tasks of several scenes (the held-out "open the top drawer of the
cabinet" among them), so episodes cannot be split by instruction. `split_episodes` reads a dataset whose
episodes come in task order, a fixed number per task (the unfiltered 90 x 50 layout of
yzembodied/libero_90_image, or `lerobot-hyper-libero- replay` of LIBERO's 90 files with every demo kept), and
checks every episode's instruction against its task.

Example (prints the `--dataset.episodes` and `--env.task_ids` values of a split):
    python -m lerobot_hyper_envs.libero.splits --dataset.repo_id=local/libero90 --dataset.root=data/libero90 \
        --split=train
"""

import argparse
import json
from pathlib import Path

from lerobot_hyper.deprecated_flags import accept_deprecated_flags

SUITE = "libero_90"
# The previous release's flags, accepted until the next one.
DEPRECATED_FLAGS = {"--repo_id": "--dataset.repo_id", "--root": "--dataset.root"}
HELD_OUT_SPATIAL = (
    "KITCHEN_SCENE1_open_the_top_drawer_of_the_cabinet_and_put_the_bowl_in_it",
    "KITCHEN_SCENE1_put_the_black_bowl_on_top_of_the_cabinet",
    "KITCHEN_SCENE1_put_the_black_bowl_on_the_plate",
    "KITCHEN_SCENE1_open_the_top_drawer_of_the_cabinet",
    "KITCHEN_SCENE1_open_the_bottom_drawer_of_the_cabinet",
)
HELD_OUT_GOAL = (
    "LIVING_ROOM_SCENE1_pick_up_the_ketchup_and_put_it_in_the_basket",
    "STUDY_SCENE1_pick_up_the_book_and_place_it_in_the_left_compartment_of_the_caddy",
    "KITCHEN_SCENE3_turn_on_the_stove_and_put_the_frying_pan_on_it",
    "KITCHEN_SCENE4_put_the_wine_bottle_in_the_bottom_drawer_of_the_cabinet",
    "KITCHEN_SCENE6_close_the_microwave",
)
HELD_OUT = HELD_OUT_SPATIAL + HELD_OUT_GOAL


def suite_tasks() -> list:
    from .config import libero_benchmark

    benchmark = libero_benchmark()
    return benchmark.get_benchmark_dict()[SUITE]().tasks


def split_task_ids(split: str) -> list[int]:
    """LIBERO-90 task ids of `train` (80), `held_out` (10), `held_out_spatial` or `held_out_goal` (5 each)."""
    names = [task.name for task in suite_tasks()]
    missing = [name for name in HELD_OUT if name not in names]
    if missing:
        raise ValueError(f"The installed LIBERO-90 lacks the held-out task(s) {missing}.")
    chosen = {"held_out": HELD_OUT, "held_out_spatial": HELD_OUT_SPATIAL, "held_out_goal": HELD_OUT_GOAL}
    if split == "train":
        return [i for i, name in enumerate(names) if name not in HELD_OUT]
    if split not in chosen:
        raise ValueError(f"--split={split!r}: expected train, {', '.join(chosen)}.")
    return sorted(names.index(name) for name in chosen[split])


def split_episodes(meta, split: str, episodes_per_task: int = 50) -> list[int]:
    """Episodes of `split` in a LIBERO-90 dataset (LeRobotDatasetMetadata) ordered by task,
    `episodes_per_task` each."""
    tasks = suite_tasks()
    if meta.total_episodes != episodes_per_task * len(tasks):
        raise ValueError(
            f"{meta.repo_id} has {meta.total_episodes} episodes; expected {len(tasks)} tasks x "
            f"--episodes_per_task={episodes_per_task} in task order."
        )
    for row in meta.episodes:
        episode = int(row["episode_index"])
        expected = tasks[episode // episodes_per_task].language
        if row["tasks"][0].strip().lower() != expected:
            raise ValueError(
                f"{meta.repo_id} episode {episode} is {row['tasks'][0]!r}, expected {expected!r} (task "
                f"{episode // episodes_per_task}): its episodes are not in LIBERO-90 task order."
            )
    chosen = set(split_task_ids(split))
    return [e for e in range(meta.total_episodes) if e // episodes_per_task in chosen]


def main() -> None:
    parser = argparse.ArgumentParser(
        description="DeTaCH's LIBERO-90 split as lerobot-train / lerobot-eval flags"
    )
    parser.add_argument("--dataset.repo_id", dest="repo_id", required=True)
    parser.add_argument("--dataset.root", dest="root", type=Path, default=None)
    parser.add_argument("--split", default="train")
    parser.add_argument("--episodes_per_task", type=int, default=50)
    accept_deprecated_flags(DEPRECATED_FLAGS, "lerobot_hyper_envs.libero.splits")
    args = parser.parse_args()
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(args.repo_id, root=args.root)
    print(
        json.dumps(
            {
                "dataset.episodes": split_episodes(meta, args.split, args.episodes_per_task),
                "env.task_ids": split_task_ids(args.split),
            }
        )
    )


if __name__ == "__main__":
    main()
