"""Print the Gen-HypRL results table from `lerobot-eval` outputs and the zoo's own measurements.

Each `--runs NAME=DIR` is one method (e.g. with / without HypFormer): DIR holds one sub-folder per lerobot-eval
run, each with its `eval_info.json`. A task is keyed by its lerobot-eval task group (Meta-World task name), by
`task_<task_id>` where one group holds several tasks (Cheetah-Vel velocities), and by the run's folder name where a
run evaluated one task.

Evaluation episode e of a task ran sampled policy e mod K (`--policy.num_sampled_policies=K`), so each policy's
score is its mean over its episodes. Reported per task: the mean over all K sampled policies, and the mean of the
best 5 and best 10 policies (the paper's top-5 / top-10: policies picked by these same rollouts, so optimistic).

    python recipes/gen_hyprl_results.py --metric=success --policies=20 --zoo=outputs/zoo/mw \
        --runs "HypFormer=outputs/eval/mw/hypformer" "w/o HypFormer=outputs/eval/mw/generator"
"""

import argparse
import json
import re
from pathlib import Path

import numpy as np

METRIC_KEYS = {"success": "successes", "return": "sum_rewards"}
TOP_K = (5, 10)


def task_scores(run_dir: Path, metric: str) -> dict[str, list[float]]:
    """Per task, the per-episode scores (success in %, or return) of every eval run under run_dir."""
    scores: dict[str, list[float]] = {}
    for info_path in sorted(run_dir.glob("*/eval_info.json")):
        per_task = json.loads(info_path.read_text())["per_task"]
        groups = [task["task_group"] for task in per_task]
        for task in per_task:
            if len(per_task) == 1:
                key = info_path.parent.name
            else:
                key = task["task_group"] if len(set(groups)) == len(groups) else f"task_{task['task_id']}"
            values = [float(v) * (100 if metric == "success" else 1) for v in task["metrics"][METRIC_KEYS[metric]]]
            scores.setdefault(key, []).extend(values)
    if not scores:
        raise FileNotFoundError(f"No */eval_info.json under {run_dir}.")
    return scores


def policy_summary(episode_scores: list[float], num_policies: int) -> dict[str, float]:
    per_policy = [np.mean(episode_scores[p::num_policies]) for p in range(min(num_policies, len(episode_scores)))]
    ranked = sorted(per_policy, reverse=True)
    return {"mean": float(np.mean(per_policy)), **{f"top-{k}": float(np.mean(ranked[:k])) for k in TOP_K}}


def natural_order(name: str) -> list:
    """task_2 before task_15."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def zoo_summary(zoo_dir: Path, metric: str, only_tasks: list[str] | None = None) -> dict[str, tuple[float, float]]:
    """Per zoo task: (mean over its policies, best policy) of the measurements lerobot-hyper-zoo made."""
    field = "success" if metric == "success" else "mean_return"
    scale = 100 if metric == "success" else 1
    by_task: dict[str, list[float]] = {}
    for entry in json.loads((zoo_dir / "manifest.json").read_text())["entries"]:
        if entry[field] is not None and (only_tasks is None or entry["task"] in only_tasks):
            by_task.setdefault(entry["task"], []).append(entry[field] * scale)
    return {task: (float(np.mean(v)), float(np.max(v))) for task, v in by_task.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", required=True, help="NAME=DIR, one per method")
    parser.add_argument("--policies", type=int, required=True, help="--policy.num_sampled_policies of the runs")
    parser.add_argument("--metric", choices=sorted(METRIC_KEYS), default="success")
    parser.add_argument("--zoo", type=Path, help="zoo folder, for the zoo's own policies")
    parser.add_argument("--zoo_tasks", nargs="+", help="the zoo tasks the runs trained on (default: all)")
    args = parser.parse_args()

    methods = {name: task_scores(Path(path), args.metric) for name, path in (run.split("=", 1) for run in args.runs)}
    tasks = sorted({task for scores in methods.values() for task in scores}, key=natural_order)
    zoo = zoo_summary(args.zoo, args.metric, args.zoo_tasks) if args.zoo else {}
    zoo_columns = bool(set(zoo) & set(tasks))  # zero-shot tasks (e.g. Cheetah-Vel test velocities) have no zoo
    columns = [f"{name} {stat}" for name in methods for stat in ("mean", *(f"top-{k}" for k in TOP_K))]
    if zoo_columns:
        columns += ["zoo mean", "zoo best"]
    unit = "success %" if args.metric == "success" else "return"
    print(f"| task ({unit}) | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    rows = []
    for task in tasks:
        row = []
        for scores in methods.values():
            summary = policy_summary(scores[task], args.policies) if task in scores else {}
            row += [summary.get(stat, float("nan")) for stat in ("mean", *(f"top-{k}" for k in TOP_K))]
        if zoo_columns:
            row += list(zoo.get(task, (float("nan"), float("nan"))))
        rows.append(row)
        print(f"| {task} | " + " | ".join(f"{v:.2f}" for v in row) + " |")
    print("| **average** | " + " | ".join(f"{v:.2f}" for v in np.nanmean(np.array(rows), axis=0)) + " |")
    if zoo:
        print(f"zoo over all its tasks: mean {np.mean([m for m, _ in zoo.values()]):.2f}, "
              f"best per task {np.mean([b for _, b in zoo.values()]):.2f} ({unit}, measured by lerobot-hyper-zoo)")


if __name__ == "__main__":
    main()
