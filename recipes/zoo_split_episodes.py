"""Print the `--dataset.episodes` list of a Cheetah-Vel zoo's rollouts that belong to one training split.

The 10 / 20 / 25-velocity ablations reuse the 35-velocity zoo: lerobot-train then reads only the rollout
episodes (and so only the zoo policies) of the split's velocities.
    python recipes/zoo_split_episodes.py outputs/gen_hyprl_cheetah_vel/zoo/rollouts train_10
"""

import argparse

from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

from lerobot_hyper_envs.cheetah_vel.tasks import VELOCITIES, instruction_for_velocity, resolve_task_indices


def split_episodes(rollouts_root: str, split: str) -> list[int]:
    wanted = {instruction_for_velocity(VELOCITIES[i]) for i in resolve_task_indices(split)}
    meta = LeRobotDatasetMetadata("local/zoo_rollouts", root=rollouts_root)
    episodes = [row["episode_index"] for row in meta.episodes if wanted & set(row["tasks"])]
    found = {task for row in meta.episodes for task in row["tasks"]} & wanted
    if found != wanted:
        raise SystemExit(
            f"The zoo at {rollouts_root} has no rollouts of {sorted(wanted - found)}: build it on a "
            f"split that contains {split!r} (or its build stopped early: build it again)."
        )
    return episodes


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("rollouts_root")
    parser.add_argument("split")
    args = parser.parse_args()
    print("[" + ",".join(map(str, split_episodes(args.rollouts_root, args.split))) + "]")
