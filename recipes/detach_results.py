"""The tables of the DeTaCH experiments, printed from the committed raw lerobot-eval results.

    python recipes/detach_results.py docs/results/detach_mt10_state [--methods detach_t3 monolithic ...] \
        [--page docs/results/detach_mt10.md]

Reads `<results>/<method>/seed<k>/eval_info.json` (what recipes/detach_mt10.sh and detach_fewshot.sh commit),
and prints one markdown table: per method the seeds, the success rate over all tasks (mean +- std over seeds)
and each task's success rate (mean over seeds); where runs also evaluated their intermediate checkpoints
(`<method>/seed<k>/learning_curve/step<N>/eval_info.json`, the recipe's CURVE_SEEDS), a second table gives
those runs' success over all tasks by training step. Methods are printed in the order given (default: the
recipe's order, then any others found). With --page, the tables also replace those between the page's
`<!-- table: <results> -->` and `<!-- end table -->` lines (tests/recipes/test_result_printers.py checks that
every such block is what this prints).
"""

import argparse
from pathlib import Path

from lerobot_hyper.eval_results import (
    learning_curve_results,
    mean_and_std,
    overall_success_rate,
    seed_results,
    update_page_table,
)

METHOD_ORDER = (
    "detach_t3",
    "detach_t1",
    "win_only",
    "no_win",
    "hyperzero",
    "monolithic",
    "act",
    "detach_adapted",
    "detach_zero_shot",
    "detach_scratch",
    "monolithic_adapted",
)
METHOD_NAMES = {
    "detach_t3": "detach (WIN + T=3)",
    "detach_t1": "detach (WIN + T=1)",
    "win_only": "WIN only (T=0)",
    "no_win": "w/o WIN (T=3)",
    "hyperzero": "HyperZero",
    "monolithic": "monolithic (fused language)",
    "act": "ACT (no language)",
    "detach_adapted": "detach adapted (K demos)",
    "detach_zero_shot": "detach zero-shot",
    "detach_scratch": "target MLP from scratch (K demos)",
    "monolithic_adapted": "monolithic fine-tuned (K demos)",
}


def results_table(results: Path, methods: list[str] | None = None) -> str:
    found = sorted(p.name for p in results.iterdir() if p.is_dir() and any(p.glob("seed*/eval_info.json")))
    if not found:
        raise FileNotFoundError(f"No <method>/seed<k>/eval_info.json under {results}.")
    methods = methods or [m for m in METHOD_ORDER if m in found] + [m for m in found if m not in METHOD_ORDER]
    runs = {method: seed_results(results / method) for method in methods}
    tasks = list(
        dict.fromkeys(t.group for seeds in runs.values() for outcomes in seeds.values() for t in outcomes)
    )
    lines = [
        "| method | seeds | all tasks (%) | " + " | ".join(tasks) + " |",
        "|---|---|---|" + "---|" * len(tasks),
    ]
    for method, seeds in runs.items():
        if not seeds:
            lines.append(f"| {METHOD_NAMES.get(method, method)} | 0 | not evaluated |" + " |" * len(tasks))
            continue
        mean, std = mean_and_std([overall_success_rate(outcomes) for outcomes in seeds.values()])
        per_task = []
        for task in tasks:
            rates = [t.success_rate for outcomes in seeds.values() for t in outcomes if t.group == task]
            per_task.append(f"{mean_and_std(rates)[0]:.0f}" if rates else "-")
        lines.append(
            f"| {METHOD_NAMES.get(method, method)} | {len(seeds)} | {mean:.1f} +- {std:.1f} | "
            + " | ".join(per_task)
            + " |"
        )
    episodes = sorted(
        {len(t.successes) for seeds in runs.values() for outcomes in seeds.values() for t in outcomes}
    )
    lines.append(
        f"\nlerobot-eval success rates, mean +- std over seeds (per task: mean over seeds), "
        f"{'/'.join(map(str, episodes))} episodes per task and seed; from {results}."
    )
    curves = {
        (method, seed): learning_curve_results(results / method / seed)
        for method, seeds in runs.items()
        for seed in seeds
    }
    curves = {run: curve for run, curve in curves.items() if curve}
    if curves:
        steps = sorted({step for curve in curves.values() for step in curve})
        lines += [
            "\nLearning curve: success over all tasks (%) of each checkpoint the run saved, evaluated as "
            "above.\n",
            "| method | seed | " + " | ".join(f"step {step}" for step in steps) + " |",
            "|---|---|" + "---|" * len(steps),
        ]
        for (method, seed), curve in curves.items():
            cells = [f"{overall_success_rate(curve[step]):.1f}" if step in curve else "-" for step in steps]
            lines.append(
                f"| {METHOD_NAMES.get(method, method)} | {seed.removeprefix('seed')} | "
                + " | ".join(cells)
                + " |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", type=Path)
    parser.add_argument("--methods", nargs="+")
    parser.add_argument("--page", type=Path, help="a docs page whose table of these results is replaced")
    args = parser.parse_args()
    table = results_table(args.results, args.methods)
    print(table)
    if args.page is not None:
        update_page_table(args.page, args.results, table)


if __name__ == "__main__":
    main()
