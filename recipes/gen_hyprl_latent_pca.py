"""The paper's Fig. 4 and a number for it: where generated policy latents fall among the zoo's latents, per
task.

For each task the checkpoint was trained on, `--num_samples` latents are generated as lerobot-eval generates
them (sample k from the task's prompt demo k mod E, or its stored condition), by HypLatent (the generator
alone) and by HypFormer. Every zoo policy of every task is encoded by the checkpoint's autoencoder (the ground
truth). The number per task is the own-task rate: the fraction of its generated latents whose nearest zoo
latent (Euclidean, in the normalised latent space the generator works in) belongs to that task; chance is the
task's share of the zoo.

Writes <output>.json (every number), <output>_own_task.png (the rates, bars per task) and <output>_pca.png
(for each --plot_tasks task, a 2-D PCA fitted on its zoo and generated latents: HypLatent left, HypFormer
right; generated red, ground truth blue, as the paper's Fig. 4).

    python recipes/gen_hyprl_latent_pca.py \
        --policy_path=outputs/.../hypformer/checkpoints/last/pretrained_model \
        --zoo_path=outputs/gen_hyprl_metaworld/zoo --prompt_dataset_repo_id=local/mw_seen_demos \
        --prompt_dataset_root=outputs/gen_hyprl_metaworld/demos --plot_tasks button-press-v3 dial-turn-v3 \
        --output=outputs/latent_pca
"""

import argparse
import json
from pathlib import Path

import torch
from torch import Tensor

METHODS = {"HypLatent": False, "HypFormer": True}  # name: use_hypformer


def own_task_nearest(generated: dict[str, Tensor], zoo: dict[str, Tensor]) -> dict[str, dict[str, float]]:
    """Per task of `generated` ({task: (G, D) latents}) against the zoo ({task: (Z_t, D) latents}): the
    own-task rate, the mean distance to the nearest zoo latent of the task and of any other task, and the
    chance rate.
    """
    tasks = list(zoo)
    truth = torch.cat([zoo[t] for t in tasks])
    owner = torch.cat([torch.full((len(zoo[t]),), i) for i, t in enumerate(tasks)])
    results = {}
    for task, latents in generated.items():
        mine = owner == tasks.index(task)
        distances = torch.cdist(latents, truth)
        own = distances[:, mine].min(dim=1).values
        other = distances[:, ~mine].min(dim=1).values if (~mine).any() else torch.full_like(own, float("inf"))
        results[task] = {
            "own_task_rate": float((own < other).float().mean()),
            "own_distance": float(own.mean()),
            "other_distance": float(other.mean()),
            "chance_rate": float(mine.float().mean()),
        }
    return results


def plot_rates(rates: dict[str, dict[str, dict]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(rates)
    figure, axis = plt.subplots(figsize=(max(6, 1.2 * len(tasks)), 4))
    width = 0.8 / len(METHODS)
    for k, method in enumerate(METHODS):
        axis.bar(
            [i + k * width for i in range(len(tasks))],
            [rates[t][method]["own_task_rate"] for t in tasks],
            width,
            label=method,
        )
    axis.scatter(
        [i + width / 2 for i in range(len(tasks))],
        [rates[t]["HypLatent"]["chance_rate"] for t in tasks],
        marker="_",
        s=400,
        c="k",
        label="chance (task's share of the zoo)",
    )
    axis.set_xticks([i + width / 2 for i in range(len(tasks))], tasks, rotation=30, ha="right")
    axis.set_ylim(0, 1)
    axis.set_ylabel("generated latents nearest to their own task's zoo latents")
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def plot_pca(
    truth: dict[str, Tensor], generated: dict[str, dict[str, Tensor]], tasks: list[str], path: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.decomposition import PCA

    figure, axes = plt.subplots(len(tasks), len(METHODS), figsize=(8, 4 * len(tasks)), squeeze=False)
    for row, task in enumerate(tasks):
        points = [truth[task], *(generated[m][task] for m in METHODS)]
        pca = PCA(n_components=2).fit(torch.cat(points).cpu().numpy())
        for column, method in enumerate(METHODS):
            axis = axes[row, column]
            for latents, colour, label in (
                (truth[task], "tab:blue", "ground truth (zoo)"),
                (generated[method][task], "tab:red", "generated"),
            ):
                xy = pca.transform(latents.cpu().numpy())
                axis.scatter(xy[:, 0], xy[:, 1], s=10, c=colour, label=label, alpha=0.7)
            axis.set_title(f"{task}: {method}")
            axis.legend(loc="best", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--policy_path", required=True, help="a gen_hyprl checkpoint trained through stage hypformer"
    )
    parser.add_argument("--zoo_path", required=True)
    parser.add_argument("--prompt_dataset_repo_id", help="prompt demos of the tasks (as lerobot-eval's)")
    parser.add_argument("--prompt_dataset_root")
    parser.add_argument(
        "--tasks", nargs="+", help="zoo task names (default: every task the checkpoint trained on)"
    )
    parser.add_argument("--plot_tasks", nargs="*", default=[], help="tasks of the PCA figure (the paper: 3)")
    parser.add_argument("--num_samples", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, required=True, help="prefix of the .json and .png files")
    args = parser.parse_args()

    import lerobot_policy_hyper  # noqa: F401  registers gen_hyprl
    from lerobot_policy_hyper.gen_hyprl.modeling_gen_hyprl import GenHypRLPolicy
    from lerobot_policy_hyper.gen_hyprl.zoo import PolicyZoo, flatten_weights

    policy = GenHypRLPolicy.from_pretrained(args.policy_path).eval()
    policy.config.prompt_dataset_repo_id = args.prompt_dataset_repo_id
    policy.config.prompt_dataset_root = args.prompt_dataset_root
    zoo = PolicyZoo(args.zoo_path)
    instruction_of = {e.task: e.instruction for e in zoo.manifest.entries}
    seen = [task for task, text in instruction_of.items() if text in policy.config.seen_instructions]
    tasks = args.tasks or seen
    unknown = sorted(set(tasks) - set(seen)) + sorted(set(args.plot_tasks) - set(tasks))
    if unknown:
        raise SystemExit(
            f"--tasks / --plot_tasks {unknown}: expected tasks the checkpoint trained on, of {seen}."
        )
    with torch.no_grad():
        truth = {
            task: policy.encode_policies(
                torch.cat(
                    [flatten_weights(zoo.load_weights(e)) for e in zoo.manifest.entries if e.task == task]
                )
            )
            for task in seen
        }
        generated = {
            method: {
                task: policy.sample_latents(instruction_of[task], args.num_samples, hypformer, args.seed)
                for task in tasks
            }
            for method, hypformer in METHODS.items()
        }
    by_method = {method: own_task_nearest(generated[method], truth) for method in METHODS}
    rates = {task: {method: by_method[method][task] for method in METHODS} for task in tasks}

    args.output.parent.mkdir(parents=True, exist_ok=True)
    summary = {
        "num_samples": args.num_samples,
        "seed": args.seed,
        "zoo_tasks": seen,
        "zoo_latents": {task: len(truth[task]) for task in seen},
        "tasks": rates,
    }
    args.output.with_suffix(".json").write_text(json.dumps(summary, indent=2))
    plot_rates(rates, Path(f"{args.output}_own_task.png"))
    if args.plot_tasks:
        plot_pca(truth, generated, args.plot_tasks, Path(f"{args.output}_pca.png"))
    print(f"{'task':<28} " + " ".join(f"{m:>10}" for m in METHODS) + f" {'chance':>8}   own-task rate")
    for task, row in rates.items():
        print(
            f"{task:<28} "
            + " ".join(f"{row[m]['own_task_rate']:>10.2f}" for m in METHODS)
            + f" {row['HypLatent']['chance_rate']:>8.2f}"
        )
    print(f"saved {args.output.with_suffix('.json')}")


if __name__ == "__main__":
    main()
