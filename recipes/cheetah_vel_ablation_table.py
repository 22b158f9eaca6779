"""Print the Cheetah-Vel ablation table: average return on the test velocities per number of training velocities.

Each argument is one run folder of recipes/gen_hyprl_cheetah_vel.sh named after its training split (train, train_25,
...), with eval/hypformer and eval/generator from lerobot-eval; the nearest-zoo column runs the zoo's own policies of
the nearest training velocity of that split (recipes/zoo_nearest_baseline.py).

    python recipes/cheetah_vel_ablation_table.py --policies=10 --zoo=outputs/gen_hyprl_cheetah_vel/zoo \
        --test 2 7 15 23 26 --runs outputs/gen_hyprl_cheetah_vel/train outputs/gen_hyprl_cheetah_vel/train_10
"""

import argparse
from pathlib import Path

import numpy as np
from gen_hyprl_results import policy_summary, task_scores  # this folder is on sys.path when run as a script
from zoo_nearest_baseline import nearest_zoo_returns

from lerobot_hyper_envs.cheetah_vel.tasks import TEST_TASKS, resolve_task_indices
from lerobot_policy_hyper.gen_hyprl.zoo.format import PolicyZoo


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", type=Path, required=True, help="run folders, named after their split")
    parser.add_argument("--policies", type=int, required=True, help="--policy.num_sampled_policies of the runs")
    parser.add_argument("--zoo", type=Path, required=True)
    parser.add_argument("--test", nargs="+", type=int, default=list(TEST_TASKS), help="the runs' test task indices")
    args = parser.parse_args()
    for run in args.runs:
        try:
            resolve_task_indices(run.name)
        except ValueError as err:
            raise SystemExit(f"--runs {run}: the folder must be named after its training split. {err}") from err
    zoo = PolicyZoo(args.zoo)

    columns = ["HypFormer mean", "HypFormer top-5", "w/o HypFormer mean", "w/o HypFormer top-5", "nearest-zoo mean"]
    print("| training velocities (avg return on the test velocities) | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    for run in args.runs:
        row = []
        for method in ("hypformer", "generator"):
            scores = task_scores(run / "eval" / method, "return")
            summaries = [policy_summary(v, args.policies) for v in scores.values()]
            row += [np.mean([s["mean"] for s in summaries]), np.mean([s["top-5"] for s in summaries])]
        baseline = nearest_zoo_returns(zoo, run.name, args.test)
        row.append(np.mean([np.mean(returns) for _, returns in baseline.values()]))
        name = f"{len(resolve_task_indices(run.name))} (`{run.name}`)"
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in row) + " |")


if __name__ == "__main__":
    main()
