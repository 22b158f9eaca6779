"""The Hyper-LoRA tables, printed from the committed raw lerobot-eval results of the Hyper-LoRA recipes.

    python recipes/hyper_lora_results.py docs/results/hyper_lora_da [--plot_dir docs/results/hyper_lora_da]
        [--page docs/results/hyper_lora_da.md]

Reads what recipes/hyper_lora_domain_adaptation.sh and recipes/hyper_lora_simpler.sh write:
`<results>/<base>/<method>/seed<k>/<split>/eval_info.json` (splits: train_tasks, heldout_tasks,
train_tasks_paraphrased), `<results>/<base>/<method>/seed<k>/trainable_parameters.json`, the learning curve
`<results>/<base>/<method>/seed<k>/learning_curve/step<N>/eval_info.json` and
`<results>/<base>/parameter_match.json`. Per base it prints: per method the trainable parameters and the
success rate on each split (mean +- std over seeds); each task's success rate per method (mean over seeds);
the learning curve on the training tasks, from the pretrained base at step 0 to the trained adapter; with
--plot_dir, the curve as <plot_dir>/<base>_learning_curve.png. With --page, the tables also replace those
between the page's `<!-- table: <results> -->` and `<!-- end table -->`.
"""

import argparse
import json
from pathlib import Path

from lerobot_hyper.eval_results import (
    learning_curve_results,
    mean_and_std,
    overall_success_rate,
    read_eval_info,
    seed_results,
    update_page_table,
)

SPLITS = {
    "train_tasks": "target training tasks (%)",
    "heldout_tasks": "held-out tasks, zero-shot (%)",
    "train_tasks_paraphrased": "training tasks, unseen paraphrases (%)",
}
CURVE_SPLIT = "train_tasks"
METHOD_ORDER = (
    "pretrained",
    "mt_lora_matched",
    "mt_lora_r48",
    "hyper_lora_mlp",
    "hyper_lora_tf",
    "hyper_lora_tf_dropout",
)
METHOD_NAMES = {
    "pretrained": "pretrained (frozen base)",
    "mt_lora_matched": "MT-LoRA, rank {rank} (parameter-matched)",
    "mt_lora_r48": "MT-LoRA, rank {rank} (paper)",
    "hyper_lora_mlp": "Hyper-LoRA, MLP encoder",
    "hyper_lora_tf": "Hyper-LoRA, Transformer encoder",
    "hyper_lora_tf_dropout": "Hyper-LoRA, Transformer + dropout",
}
PARAMETERS_FILE = "trainable_parameters.json"


def ordered(names: list[str], order: tuple[str, ...]) -> list[str]:
    return [n for n in order if n in names] + sorted(n for n in names if n not in order)


def parameter_records(method_dir: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(method_dir.glob(f"seed*/{PARAMETERS_FILE}"))]


def method_name(method: str, records: list[dict]) -> str:
    ranks = sorted({r["lora_rank"] for r in records if r.get("lora_rank") is not None})
    return METHOD_NAMES.get(method, method).format(rank="/".join(map(str, ranks)) or "?")


def rate_cell(rates: list[float]) -> str:
    if not rates:
        return "-"
    mean, std = mean_and_std(rates)
    return f"{mean:.1f} +- {std:.1f}"


def learning_curve(method_dir: Path, pretrained_dir: Path, seed: str) -> dict[int, float]:
    """{step: training-task success} of one seed's run: the pretrained base at step 0 (an adapter starts as
    the identity), the evaluated checkpoints, the trained adapter at its last step."""
    curve = {}
    start = pretrained_dir / seed / CURVE_SPLIT / "eval_info.json"
    if start.is_file():
        curve[0] = overall_success_rate(read_eval_info(start))
    for step, outcomes in learning_curve_results(method_dir / seed).items():
        curve[step] = overall_success_rate(outcomes)
    final, parameters = (
        method_dir / seed / CURVE_SPLIT / "eval_info.json",
        method_dir / seed / PARAMETERS_FILE,
    )
    if final.is_file() and parameters.is_file():
        curve[json.loads(parameters.read_text())["steps"]] = overall_success_rate(read_eval_info(final))
    return dict(sorted(curve.items()))


def curve_seed(base_dir: Path, methods: list[str]) -> str | None:
    """The seed whose runs saved a learning curve."""
    seeds = {p.parents[1].name for m in methods for p in (base_dir / m).glob("seed*/learning_curve/step*")}
    return min(seeds, key=lambda s: int(s.removeprefix("seed"))) if seeds else None


def evaluated_methods(base_dir: Path) -> list[str]:
    """The methods of a base with at least one evaluation (a method still training has none yet)."""
    found = [p.name for p in base_dir.iterdir() if p.is_dir() and any(p.glob("seed*/*/eval_info.json"))]
    return ordered(found, METHOD_ORDER)


def base_tables(base_dir: Path, plot_dir: Path | None) -> str:
    methods = evaluated_methods(base_dir)
    if not methods:
        raise FileNotFoundError(f"No <method>/seed<k>/<split>/eval_info.json under {base_dir}.")
    records = {m: parameter_records(base_dir / m) for m in methods}
    names = {m: method_name(m, records[m]) for m in methods}
    runs = {m: {split: seed_results(base_dir / m, split) for split in SPLITS} for m in methods}
    splits = [s for s in SPLITS if any(runs[m][s] for m in methods)]
    lines = [f"## {base_dir.name} base", ""]
    match_file = base_dir / "parameter_match.json"
    if match_file.is_file():
        match = json.loads(match_file.read_text())
        lines += [
            f"MT-LoRA rank {match['mt_lora_rank']}: {match['mt_lora_trainable_parameters']:,} trainable "
            f"parameters, matched to {METHOD_NAMES.get(match['matched_to'], match['matched_to'])}: "
            f"{match['hyper_lora_trainable_parameters']:,} ({match['relative_difference']:+.1%}).",
            "",
        ]

    lines += [
        "| method | trainable parameters | seeds | " + " | ".join(SPLITS[s] for s in splits) + " |",
        "|---|---|---|" + "---|" * len(splits),
    ]
    for m in methods:
        counts = sorted({r["trainable_parameters"] for r in records[m]})
        seeds = sorted({seed for split in splits for seed in runs[m][split]})
        cells = [rate_cell([overall_success_rate(o) for o in runs[m][s].values()]) for s in splits]
        lines.append(
            f"| {names[m]} | {'/'.join(f'{c:,}' for c in counts) or '-'} | {len(seeds)} | "
            + " | ".join(cells)
            + " |"
        )
    episodes = sorted(
        {len(t.successes) for m in methods for s in splits for o in runs[m][s].values() for t in o}
    )
    lines.append(
        f"\nlerobot-eval success rates, mean +- std over seeds, {'/'.join(map(str, episodes))} episodes per "
        f"task and seed; from {base_dir}."
    )

    lines += [
        "",
        "Per task (mean over seeds, %):",
        "",
        "| split | task | " + " | ".join(names[m] for m in methods) + " |",
        "|---|---|" + "---|" * len(methods),
    ]
    for split in splits:
        tasks = list(dict.fromkeys(t.group for m in methods for o in runs[m][split].values() for t in o))
        for task in tasks:
            cells = []
            for m in methods:
                rates = [t.success_rate for o in runs[m][split].values() for t in o if t.group == task]
                cells.append(f"{mean_and_std(rates)[0]:.0f}" if rates else "-")
            lines.append(f"| {split} | {task} | " + " | ".join(cells) + " |")

    seed = curve_seed(base_dir, methods)
    if seed is not None:
        adapters = [m for m in methods if m != "pretrained"]
        curves = {m: learning_curve(base_dir / m, base_dir / "pretrained", seed) for m in adapters}
        steps = sorted({step for curve in curves.values() for step in curve})
        lines += [
            "",
            f"Learning curve, {seed}: success on the target training tasks (%) by adaptation step "
            "(step 0: the pretrained base):",
            "",
            "| step | " + " | ".join(names[m] for m in adapters) + " |",
            "|---|" + "---|" * len(adapters),
        ]
        for step in steps:
            cells = [f"{curves[m][step]:.1f}" if step in curves[m] else "-" for m in adapters]
            lines.append(f"| {step} | " + " | ".join(cells) + " |")
        if plot_dir is not None:
            path = plot_learning_curves(
                curves,
                names,
                f"{base_dir.name} base, {seed}",
                plot_dir / f"{base_dir.name}_learning_curve.png",
            )
            lines.append(f"\nplot: {path}")
    return "\n".join(lines)


def plot_learning_curves(
    curves: dict[str, dict[int, float]], names: dict[str, str], title: str, path: Path
) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6, 3.5))
    for method, curve in curves.items():
        axes.plot(list(curve), list(curve.values()), marker="o", label=names[method])
    axes.set(xlabel="adaptation step", ylabel="success on training tasks (%)", title=title, ylim=(-2, 102))
    axes.legend(fontsize=7)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def results_tables(results: Path, plot_dir: Path | None = None) -> str:
    # A base whose runs have no evaluation yet (its recipe still training it) has no table.
    bases = sorted(
        p for p in (results.iterdir() if results.is_dir() else []) if p.is_dir() and evaluated_methods(p)
    )
    if not bases:
        raise FileNotFoundError(f"No <base>/<method>/seed<k>/<split>/eval_info.json under {results}.")
    return "\n\n".join(base_tables(base, plot_dir) for base in bases)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", type=Path)
    parser.add_argument("--plot_dir", type=Path, help="write each base's learning curve there as a png")
    parser.add_argument("--page", type=Path, help="a docs page whose tables of these results are replaced")
    args = parser.parse_args()
    printed = results_tables(args.results, args.plot_dir)
    print(printed)
    if args.page is not None:
        # The page's tables carry no plot lines: they name where this run wrote its plots.
        page_tables = printed if args.plot_dir is None else results_tables(args.results)
        update_page_table(args.page, args.results, page_tables)


if __name__ == "__main__":
    main()
