"""Every Gen-HypRL results table, rendered from raw results (a recipe's RESULTS folder, or
docs/results/gen_hyprl_*/).

    python recipes/gen_hyprl_tables.py metaworld docs/results/gen_hyprl_metaworld
    python recipes/gen_hyprl_tables.py cheetah_vel docs/results/gen_hyprl_cheetah_vel
    python recipes/gen_hyprl_tables.py metaworld <folder> --page <a docs page with a table block of <folder>>
    python recipes/gen_hyprl_tables.py collect --domain=metaworld --out=outputs/gen_hyprl_metaworld
    --results=<folder>

A results folder holds what the recipes (recipes/gen_hyprl_metaworld.sh, recipes/gen_hyprl_cheetah_vel.sh)
wrote:

    settings.json                     the recipe's sizes (POLICIES: sampled policies per task, ...)
    zoo_summary.json                  the zoo's policies per task and what lerobot-hyper-zoo measured of each
    runs/[<split>/]<method>/seed<k>/eval/<eval split>/<hypformer|generator>/eval_info.json   lerobot-eval's
                                      own file, without its video_paths (the videos stay in the run's folder)
    runs/<method>/seed<k>/latent_pca.json                         Meta-World: recipes/gen_hyprl_latent_pca.py
    baselines/teacher.json, baselines/<split>/nearest_zoo.json    Cheetah-Vel:
    baselines/<split>/<method>/seed<k>/autoencoder.json           recipes/gen_hyprl_cheetah_vel_baselines.py

Evaluation episode e of a task ran sampled policy e mod POLICIES (one episode each): each policy's score is
its mean over its episodes; per task we report the mean over the sampled policies and the mean of the best 5
and best 10 (the paper's top-5 / top-10: picked by these same rollouts, so optimistic). Seeds are whole reruns
(zoo shared); tables give the mean over seeds and, after ±, their sample standard deviation. The paper's own
numbers are printed beside ours for reference (its Tables 1-4).
"""

import argparse
import contextlib
import io
import json
import re
import shutil
from pathlib import Path

import numpy as np

from lerobot_hyper.eval_results import mean_and_std, read_eval_info, update_page_table

TOP_K = (5, 10)
STATS = ("mean", *(f"top-{k}" for k in TOP_K))
VARIANTS = {"hypformer": "HypFormer", "generator": "w/o HypFormer"}

# The paper's reported numbers (Gen-HypRL, Tables 1-4), for comparison only: task -> (MAA, w/o HypFormer,
# HypFormer).
PAPER_SEEN = {
    "window-open-v3": (33, 51, 64),
    "door-open-v3": (27, 35, 62),
    "drawer-open-v3": (42, 40, 78),
    "dial-turn-v3": (23, 36, 48),
    "plate-slide-v3": (45, 66, 88),
    "button-press-v3": (32, 38, 58),
    "handle-press-v3": (50, 62, 82),
    "faucet-close-v3": (45, 77, 82),
}
PAPER_UNSEEN = {
    "drawer-close-v3": (55, 53, 80),
    "handle-press-side-v3": (4, 6, 0),
    "door-lock-v3": (13, 6, 6),
    "window-close-v3": (10, 0, 12),
    "reach-wall-v3": (13, 6, 10),
    "coffee-button-v3": (8, 3, 9),
    "button-press-wall-v3": (11, 2, 14),
    "faucet-open-v3": (16, 21, 27),
}
PAPER_TABLE_AVERAGES = {"seen": (36, 51, 70.3), "unseen": (16.25, 12.13, 19.8)}  # Tables 1 and 3, as printed
PAPER_AVERAGES = {  # Table 2: (seen, unseen)
    ("w/o HypFormer", "mean"): (51, 12.13),
    ("HypFormer", "mean"): (70.3, 19.8),
    ("w/o HypFormer", "top-10"): (100, 54.38),
    ("HypFormer", "top-10"): (100, 80.63),
    ("w/o HypFormer", "top-5"): (100, 75.1),
    ("HypFormer", "top-5"): (100, 87.5),
}
PAPER_CHEETAH = {35: -29.6, 10: -33.44}  # Table 4, Gen-HypRL w/o HypFormer by number of training velocities


# ---- reading
# ---------------------------------------------------------------------------------------------------
def episode_scores(info_path: Path, metric: str) -> dict[str, list[float]]:
    """Per task, lerobot-eval's per-episode scores (success in %, or return) in episode order. A task is keyed
    by its task group where that names it (a Meta-World task), else task_<task_id> (Cheetah-Vel, whose groups
    are --env.task's items: a split of several velocities, or one velocity's index).
    """
    tasks = read_eval_info(info_path)
    groups = [task.group for task in tasks]
    scores: dict[str, list[float]] = {}
    for task in tasks:
        named = len(set(groups)) == len(groups) and task.group != str(task.task_id)
        key = task.group if named else f"task_{task.task_id}"
        values = [100.0 * s for s in task.successes] if metric == "success" else list(task.sum_rewards)
        scores.setdefault(key, []).extend(values)
    return scores


def policy_summary(episode_scores_of_task: list[float], num_policies: int) -> dict[str, float]:
    """Mean over the sampled policies and over the best k (episode e ran policy e mod num_policies)."""
    count = min(num_policies, len(episode_scores_of_task))
    per_policy = [float(np.mean(episode_scores_of_task[p::num_policies])) for p in range(count)]
    ranked = sorted(per_policy, reverse=True)
    return {"mean": float(np.mean(per_policy)), **{f"top-{k}": float(np.mean(ranked[:k])) for k in TOP_K}}


def natural_order(name: str) -> list:
    """task_2 before task_15."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


class Results:
    """A results folder: settings, zoo summary, and the runs of every (split, method, seed)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        if not (self.root / "settings.json").is_file():
            raise SystemExit(
                f"{self.root} holds no settings.json: not a Gen-HypRL results folder (see --help)."
            )
        self.settings = json.loads((self.root / "settings.json").read_text())
        self.policies = int(self.settings["POLICIES"])
        zoo = self.root / "zoo_summary.json"
        self.zoo = json.loads(zoo.read_text()) if zoo.is_file() else None

    def seeds(self, run: Path) -> list[Path]:
        return sorted((p for p in run.glob("seed*") if p.is_dir()), key=lambda p: natural_order(p.name))

    def methods(self, under: Path) -> list[str]:
        order = ["paper", "before"]
        found = [p.name for p in under.iterdir() if p.is_dir()] if under.is_dir() else []
        return sorted(found, key=lambda m: (order.index(m) if m in order else len(order), m))

    def task_stats(
        self, run: Path, eval_split: str, variant: str, metric: str
    ) -> dict[str, dict[str, list[float]]]:
        """{task: {stat: [value per seed]}} of one (split, method) run folder."""
        table: dict[str, dict[str, list[float]]] = {}
        for seed in self.seeds(run):
            info = seed / "eval" / eval_split / variant / "eval_info.json"
            if not info.is_file():
                continue
            for task, scores in episode_scores(info, metric).items():
                for stat, value in policy_summary(scores, self.policies).items():
                    table.setdefault(task, {}).setdefault(stat, []).append(value)
        return table


def averages(stats: dict[str, dict[str, list[float]]], stat: str) -> list[float]:
    """The average over tasks, per seed (tasks in every seed only)."""
    per_seed = list(zip(*(values[stat] for values in stats.values()), strict=False))
    return [float(np.mean(seed)) for seed in per_seed]


def cell(values: list[float] | None) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    mean, std = mean_and_std(values)
    return f"{mean:.2f} ± {std:.2f}"


def print_table(title: str, header: list[str], rows: list[list[str]]) -> None:
    print(f"\n### {title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")


def print_settings(results: Results) -> None:
    print("Settings: " + ", ".join(f"{k}={v}" for k, v in results.settings.items()))
    if results.zoo:
        total = sum(task["policies"] for task in results.zoo["tasks"].values())
        print(
            f"Zoo: {total} policies, MLP {results.zoo['architecture']['dims']} on "
            f"{results.zoo['architecture']['state_keys']}, each with {results.zoo['rollouts_per_policy']} "
            "own "
            "rollout(s)"
        )


def zoo_table(results: Results, metric: str) -> None:
    if not results.zoo:
        return
    field, scale = ("success", 100) if metric == "success" else ("mean_return", 1)
    rows = []
    for task, data in sorted(results.zoo["tasks"].items(), key=lambda item: natural_order(item[0])):
        values = [v * scale for v in data[field] if v is not None]
        rows.append(
            [
                task,
                str(data["policies"]),
                f"{np.mean(values):.2f}" if values else "-",
                f"{np.max(values):.2f}" if values else "-",
            ]
        )
    unit = "success %" if metric == "success" else "return"
    print_table(
        f"The zoo, measured by lerobot-hyper-zoo ({unit}, one episode per policy)",
        ["task", "policies", "mean", "best"],
        rows,
    )


# ---- Meta-World
# ------------------------------------------------------------------------------------------------
def metaworld(results: Results) -> None:
    print_settings(results)
    zoo_table(results, "success")
    runs = results.root / "runs"
    methods = results.methods(runs)
    if not methods:
        raise SystemExit(f"{runs} holds no method folders.")
    main = methods[0]
    splits = {"seen": PAPER_SEEN, "unseen": PAPER_UNSEEN}
    summaries = {}
    for split, paper in splits.items():
        stats = {variant: results.task_stats(runs / main, split, variant, "success") for variant in VARIANTS}
        summaries[(main, split)] = stats
        tasks = sorted({t for s in stats.values() for t in s})
        header = [
            "task (success %)",
            *(f"{VARIANTS[v]} mean" for v in VARIANTS),
            "paper HypFormer",
            "paper w/o HypFormer",
            "paper MAA",
        ]
        rows = []
        for task in [*tasks, "**average**"]:
            if task == "**average**":
                ours = [cell(averages(stats[v], "mean")) for v in VARIANTS]
                maa, without, with_hypformer = PAPER_TABLE_AVERAGES[split]
            else:
                ours = [cell(stats[v].get(task, {}).get("mean")) for v in VARIANTS]
                maa, without, with_hypformer = paper.get(task, ("-", "-", "-"))
            rows.append([task, *ours, str(with_hypformer), str(without), str(maa)])
        title = "Seen tasks (paper Table 1)" if split == "seen" else "Unseen tasks, zero-shot (paper Table 3)"
        print_table(f"{title}: method `{main}`, {results.policies} sampled policies per task", header, rows)

    header = [
        "method",
        *(f"{split} {VARIANTS[v]} {stat}" for split in splits for v in VARIANTS for stat in STATS),
    ]
    rows = []
    for method in methods:
        row = [f"`{method}`"]
        for split in splits:
            for variant in VARIANTS:
                stats = results.task_stats(runs / method, split, variant, "success")
                row += [cell(averages(stats, stat)) for stat in STATS]
        rows.append(row)
    rows.append(
        [
            "paper",
            *(
                str(PAPER_AVERAGES[(VARIANTS[v], stat)][column])
                for column in (0, 1)
                for v in VARIANTS
                for stat in STATS
            ),
        ]
    )
    print_table(
        "Average success % over tasks, every method (paper Table 2; `before`: --policy.pairing=task on "
        "the demos, h alone, the authors' MSE term)",
        header,
        rows,
    )
    latent_pca_table(results, methods)


def latent_pca_table(results: Results, methods: list[str]) -> None:
    rows = []
    for method in methods:
        per_task: dict[str, dict[str, list[float]]] = {}
        for seed in results.seeds(results.root / "runs" / method):
            path = seed / "latent_pca.json"
            if not path.is_file():
                continue
            for task, row in json.loads(path.read_text())["tasks"].items():
                for name in ("HypLatent", "HypFormer"):
                    per_task.setdefault(task, {}).setdefault(name, []).append(row[name]["own_task_rate"])
                per_task[task].setdefault("chance", []).append(row["HypLatent"]["chance_rate"])
        for task, values in per_task.items():
            rows.append(
                [
                    f"`{method}`",
                    task,
                    cell(values["HypLatent"]),
                    cell(values["HypFormer"]),
                    cell(values["chance"]),
                ]
            )
    if rows:
        print_table(
            "Generated latents nearest to their own task's zoo latents (fraction; the paper's Fig. 4 as a "
            "number)",
            ["method", "task", "HypLatent", "HypFormer", "chance"],
            rows,
        )


# ---- Cheetah-Vel
# -----------------------------------------------------------------------------------------------
def baseline_returns(path: Path) -> dict[str, list[float]]:
    return {task: data["returns"] for task, data in json.loads(path.read_text())["tasks"].items()}


def autoencoder_returns(method_baselines: Path) -> dict[str, list[float]]:
    """{task: [mean return per seed]} of the nearest-zoo policies through each seed's autoencoder
    (`baselines/<split>/<method>/seed<k>/autoencoder.json`); empty where none was measured."""
    per_task: dict[str, list[float]] = {}
    for path in sorted(method_baselines.glob("seed*/autoencoder.json"), key=lambda p: natural_order(str(p))):
        for task, returns in baseline_returns(path).items():
            per_task.setdefault(task, []).append(float(np.mean(returns)))
    return per_task


def cheetah_vel(results: Results) -> None:
    print_settings(results)
    zoo_table(results, "return")
    runs = results.root / "runs"
    splits = sorted((p.name for p in runs.iterdir() if p.is_dir()), key=lambda s: -split_size(s))
    if not splits:
        raise SystemExit(f"{runs} holds no split folders.")
    teacher_path = results.root / "baselines" / "teacher.json"
    teacher = baseline_returns(teacher_path) if teacher_path.is_file() else {}
    largest = splits[0]
    methods = results.methods(runs / largest)
    main = methods[0]
    stats = {v: results.task_stats(runs / largest / main, "test", v, "return") for v in VARIANTS}
    nearest_path = results.root / "baselines" / largest / "nearest_zoo.json"
    nearest = baseline_returns(nearest_path) if nearest_path.is_file() else {}
    tasks = sorted({t for s in stats.values() for t in s}, key=natural_order)
    header = [
        "test velocity (return)",
        *(f"{VARIANTS[v]} {s}" for v in VARIANTS for s in ("mean", "top-5")),
        "nearest-zoo mean",
        "nearest-zoo best",
        "nearest-zoo through the autoencoder",
        "teacher",
    ]
    round_trip = autoencoder_returns(results.root / "baselines" / largest / main)
    rows = []
    for task in tasks:
        row = [task, *(cell(stats[v].get(task, {}).get(s)) for v in VARIANTS for s in ("mean", "top-5"))]
        row += [
            cell([float(np.mean(nearest[task]))]) if task in nearest else "-",
            cell([float(np.max(nearest[task]))]) if task in nearest else "-",
            cell(round_trip.get(task)),
            cell([float(np.mean(teacher[task]))]) if task in teacher else "-",
        ]
        rows.append(row)
    rows.append(
        [
            "**average**",
            *(cell(averages(stats[v], s)) for v in VARIANTS for s in ("mean", "top-5")),
            *baseline_averages(nearest, tasks),
            cell(averages({t: {"mean": r} for t, r in round_trip.items()}, "mean")),
            baseline_averages(teacher, tasks)[0],
        ]
    )
    print_table(
        f"Test velocities, {split_size(largest)} training velocities (`{largest}`), method `{main}`: "
        "the nearest zoo velocity's policies as they are and encoded and decoded by each seed's autoencoder; "
        "the teacher is the warm start every zoo policy was specialised from, run at the test velocity",
        header,
        rows,
    )

    split_name = f"{split_size(largest)} training velocities (`{largest}`)"
    for method in methods:
        seen_table(results, runs / largest / method, split_name)

    header = [
        "training velocities",
        "method",
        *(f"{VARIANTS[v]} mean" for v in VARIANTS),
        "nearest-zoo mean",
        "teacher",
        "paper w/o HypFormer",
    ]
    rows = []
    for split in splits:
        split_nearest_path = results.root / "baselines" / split / "nearest_zoo.json"
        split_nearest = baseline_returns(split_nearest_path) if split_nearest_path.is_file() else {}
        for method in results.methods(runs / split):
            split_stats = {
                v: results.task_stats(runs / split / method, "test", v, "return") for v in VARIANTS
            }
            rows.append(
                [
                    f"{split_size(split)} (`{split}`)",
                    f"`{method}`",
                    *(cell(averages(split_stats[v], "mean")) for v in VARIANTS),
                    baseline_averages(split_nearest, tasks)[0],
                    baseline_averages(teacher, tasks)[0],
                    str(PAPER_CHEETAH.get(split_size(split), "-")),
                ]
            )
    print_table(
        "Average return on the test velocities by number of training velocities (paper Table 4), every "
        "method run on each split",
        header,
        rows,
    )

    header = ["method", *(f"{VARIANTS[v]} {s}" for v in VARIANTS for s in ("mean", "top-5"))]
    rows = []
    for method in methods:
        method_stats = {v: results.task_stats(runs / largest / method, "test", v, "return") for v in VARIANTS}
        rows.append(
            [
                f"`{method}`",
                *(cell(averages(method_stats[v], s)) for v in VARIANTS for s in ("mean", "top-5")),
            ]
        )
    print_table(
        f"Average return on the test velocities, every method (`{largest}`; `before`: "
        "--policy.pairing=task and the authors' MSE term)",
        header,
        rows,
    )


def seen_table(results: Results, run: Path, split_name: str) -> None:
    """The generator at the training velocities nearest the test ones (`eval/seen/`), beside the zoo's own
    policies of those velocities: whether it reproduces what it was trained on."""
    stats = {v: results.task_stats(run, "seen", v, "return") for v in VARIANTS}
    tasks = sorted({t for s in stats.values() for t in s}, key=natural_order)
    if not tasks:
        return
    zoo_tasks = results.zoo["tasks"] if results.zoo else {}
    zoo = {f"task_{task}": data["mean_return"] for task, data in zoo_tasks.items()}
    rows = [
        [
            task,
            *(cell(stats[v].get(task, {}).get(s)) for v in VARIANTS for s in ("mean", "top-5")),
            f"{np.mean(zoo[task]):.2f}" if task in zoo else "-",
            f"{np.max(zoo[task]):.2f}" if task in zoo else "-",
        ]
        for task in tasks
    ]
    print_table(
        f"Training velocities nearest the test ones (seen), {split_name}, method `{run.name}`: the generator "
        "against the zoo policies of the same velocity",
        [
            "training velocity (return)",
            *(f"{VARIANTS[v]} {s}" for v in VARIANTS for s in ("mean", "top-5")),
            "zoo mean",
            "zoo best",
        ],
        rows,
    )


def split_size(split: str) -> int:
    from lerobot_hyper_envs.cheetah_vel.tasks import resolve_task_indices

    return len(resolve_task_indices(split))


def baseline_averages(returns: dict[str, list[float]], tasks: list[str]) -> list[str]:
    """[mean over tasks of the mean return, of the best return] of a baseline, on the tasks it has."""
    present = [t for t in tasks if t in returns]
    if not present:
        return ["-", "-"]
    return [
        f"{np.mean([np.mean(returns[t]) for t in present]):.2f}",
        f"{np.mean([np.max(returns[t]) for t in present]):.2f}",
    ]


# ---- collecting a recipe's outputs
# -----------------------------------------------------------------------------
def zoo_summary(zoo_dir: Path) -> dict:
    manifest = json.loads((zoo_dir / "manifest.json").read_text())
    tasks: dict[str, dict] = {}
    for entry in manifest["entries"]:
        task = tasks.setdefault(
            entry["task"],
            {
                "instruction": entry["instruction"],
                "policies": 0,
                "success": [],
                "mean_return": [],
                "task_parameter": entry["task_parameter"],
            },
        )
        task["policies"] += 1
        task["success"].append(entry["success"])
        task["mean_return"].append(entry["mean_return"])
    build = json.loads((zoo_dir / "build.json").read_text()) if (zoo_dir / "build.json").is_file() else {}
    rollouts = {len(entry.get("rollout_episodes", [])) for entry in manifest["entries"]}
    return {
        "architecture": manifest["architecture"],
        "rollouts_per_policy": max(rollouts),
        "tasks": tasks,
        "build": {
            k: build.get(k)
            for k in (
                "source",
                "steps",
                "save_from_step",
                "save_every",
                "seeds_per_task",
                "sac_warm_start_steps",
                "post_success_steps",
                "hidden_dim",
            )
        },
    }


def without_video_paths(data):
    if isinstance(data, dict):
        return {k: without_video_paths(v) for k, v in data.items() if k != "video_paths"}
    if isinstance(data, list):
        return [without_video_paths(v) for v in data]
    return data


def collect(domain: str, out: Path, results: Path, settings: list[str]) -> None:
    """Copy a recipe's raw results (eval_info.json, latent_pca.json, baselines) into `results`, with the zoo's
    summary and the recipe's settings. A folder holding results of other settings is refused before anything
    is copied; of other splits only, it keeps them (SPLITS lists both)."""
    values = {"domain": domain, **dict(item.split("=", 1) for item in settings)}
    settings_path = results / "settings.json"
    if settings_path.is_file():
        earlier = json.loads(settings_path.read_text())
        for key, value in values.items():
            if key != "SPLITS" and key in earlier and earlier[key] != value:
                raise SystemExit(
                    f"{key}={value}: {results} holds results made with {key}={earlier[key]}; expected the "
                    "same settings, or another RESULTS folder for these."
                )
        if "SPLITS" in values:
            splits = [*earlier.get("SPLITS", "").split(), *values["SPLITS"].split()]
            values["SPLITS"] = " ".join(dict.fromkeys(splits))
    results.mkdir(parents=True, exist_ok=True)
    patterns = [
        "runs/**/eval_info.json",
        "runs/**/latent_pca.json",
        "runs/**/latent_pca_*.png",
        "baselines/**/*.json",
    ]
    for pattern in patterns:
        for path in out.glob(pattern):
            target = results / path.relative_to(out)
            target.parent.mkdir(parents=True, exist_ok=True)
            if path.name == "eval_info.json":
                target.write_text(json.dumps(without_video_paths(json.loads(path.read_text())), indent=1))
            else:
                shutil.copyfile(path, target)
    (results / "zoo_summary.json").write_text(json.dumps(zoo_summary(out / "zoo"), indent=2))
    settings_path.write_text(json.dumps(values, indent=2))
    print(f"collected {domain} results into {results}")


def tables(domain: str, folder: Path) -> str:
    """Every table of a results folder as the printer prints it: also what a docs page's block of it holds."""
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        {"metaworld": metaworld, "cheetah_vel": cheetah_vel}[domain](Results(folder))
    return printed.getvalue().strip()


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True)
    for name in ("metaworld", "cheetah_vel"):
        printer = commands.add_parser(name)
        printer.add_argument("results", type=Path)
        printer.add_argument("--page", type=Path, help="a docs page whose table of these results is replaced")
    gather = commands.add_parser("collect")
    gather.add_argument("--domain", choices=("metaworld", "cheetah_vel"), required=True)
    gather.add_argument("--out", type=Path, required=True, help="the recipe's OUT")
    gather.add_argument("--results", type=Path, required=True)
    gather.add_argument("--settings", nargs="*", default=[], help="KEY=VALUE of the recipe's sizes")
    args = parser.parse_args()
    if args.command == "collect":
        collect(args.domain, args.out, args.results, args.settings)
    else:
        printed = tables(args.command, args.results)
        print(printed)
        if args.page:
            update_page_table(args.page, args.results, printed)


if __name__ == "__main__":
    main()
