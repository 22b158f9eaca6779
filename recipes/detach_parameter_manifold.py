"""Experiment D (DeTaCH Fig. 3 / 4): the manifold of generated target weights, per task and per paraphrase.

For every checkpoint, the weights of the observation -> action MLP that the policy acts with are taken for
each task instruction of `--tasks` and for each of its paraphrases in `--paraphrases` (train and unseen),
flattened, and:

- plotted as a t-SNE (scikit-learn; PCA to at most 50 dimensions first) coloured by task, with one marker per
  kind (the instruction, a training paraphrase, an unseen one), one panel per checkpoint, into `--output`;
- scored by the leave-one-out 1-nearest-neighbour task accuracy (Euclidean), over all points and with the
  unseen paraphrases as queries (are they nearest to their own task's weights?);
- summarised by the mean pairwise distance within a task and across tasks. Weights that ignore the instruction
  are all alike (both distances tiny against the weights' norm, `across/|w|`); weights that follow the wording
  but not the task have across close to within (`across/within` near 1).

A first panel and row show the same for the frozen text embeddings (mean-pooled tokens) that the hypernetwork
reads: how well the text encoder separates the tasks' phrasings before anything is generated.

The monolithic baseline (`hypernetwork=monolithic`) shares one MLP across instructions and reads the
instruction embedding as extra inputs. For one instruction those inputs are constant, so the MLP it applies to
the observation is the shared one with the instruction's input columns folded into the first layer's bias
(`DetachPolicy.observation_mlp_weights`): those per-instruction weights are what is compared, the same object
as detach's generated ones, of which only the first layer's bias can differ between instructions.

    python recipes/detach_parameter_manifold.py \\
        --checkpoints outputs/train/detach_mt10/checkpoints/last/pretrained_model \\
                      outputs/train/monolithic_mt10/checkpoints/last/pretrained_model \\
        --labels detach monolithic --tasks MT10 --output docs/results/detach_manifold/manifold.png

The numbers are also written beside the plot (the same name with `.json`: one entry per panel, with every
point's t-SNE coordinates). Needs the `analysis` extra (scikit-learn, matplotlib).
"""

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import lerobot_policy_hyper  # noqa: F401  registers detach
from lerobot_hyper.paraphrases import load_paraphrase_set
from lerobot_hyper_envs.metaworld.splits import SPLITS
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy

KINDS = ("instruction", "train", "unseen")
MARKERS = {"instruction": "*", "train": "o", "unseen": "X"}


@dataclass
class Points:
    """One row per instruction string: its task and kind."""

    texts: list[str]
    tasks: list[str]
    kinds: list[str]


def instruction_points(paraphrase_set: str, task_spec: str) -> Points:
    """Every task's instruction and paraphrases; `task_spec` is a comma list of task names and Meta-World
    splits."""
    paraphrases = load_paraphrase_set(paraphrase_set, "--paraphrases")
    items = [item.strip() for item in task_spec.split(",") if item.strip()]
    names = [name for item in items for name in SPLITS.get(item, [item])]
    points = Points([], [], [])
    for name in dict.fromkeys(names):
        entry = paraphrases.task(name, "--tasks")
        for kind, texts in zip(KINDS, ([entry.instruction], entry.train, entry.unseen), strict=True):
            points.texts += texts
            points.tasks += [name] * len(texts)
            points.kinds += [kind] * len(texts)
    return points


def flat_weights(policy: DetachPolicy, texts: list[str], chunk: int = 64) -> np.ndarray:
    """(N, number of target-MLP weights): each instruction's MLP weights, flattened."""
    rows = []
    for start in range(0, len(texts), chunk):
        layers = policy.observation_mlp_weights(texts[start : start + chunk])
        rows.append(torch.cat([layer.flatten(1) for layer in layers], dim=1).cpu())
    return torch.cat(rows).numpy()


def text_embeddings(policy: DetachPolicy, texts: list[str]) -> np.ndarray:
    return policy.text_features(texts, "cpu").pooled().numpy()


def manifold_metrics(vectors: np.ndarray, tasks: list[str], kinds: list[str]) -> dict:
    """Leave-one-out 1-NN task accuracy (all points; unseen paraphrases as queries) and the mean pairwise
    distance within a task and across tasks."""
    from sklearn.metrics import pairwise_distances
    from sklearn.model_selection import LeaveOneOut, cross_val_predict
    from sklearn.neighbors import KNeighborsClassifier

    distances = pairwise_distances(vectors)
    labels = np.array(tasks)
    nearest = KNeighborsClassifier(n_neighbors=1, metric="precomputed")
    predicted = cross_val_predict(nearest, distances, labels, cv=LeaveOneOut())
    correct = predicted == labels
    unseen = np.array(kinds) == "unseen"
    same = labels[:, None] == labels[None, :]
    pairs = ~np.eye(len(labels), dtype=bool)
    within, across = distances[same & pairs].mean(), distances[~same].mean()
    norm = float(np.linalg.norm(vectors, axis=1).mean())
    return {
        "n_points": len(labels),
        "dim": vectors.shape[1],
        "nn_accuracy": float(correct.mean()),
        "nn_accuracy_unseen": float(correct[unseen].mean()) if unseen.any() else None,
        "within_task_distance": float(within),
        "across_task_distance": float(across),
        "across_over_within": float(across / within) if within > 0 else float("inf"),
        "mean_norm": norm,
        "across_over_norm": float(across / norm) if norm > 0 else 0.0,
    }


def tsne(vectors: np.ndarray, perplexity: float, seed: int) -> np.ndarray:
    from sklearn.decomposition import PCA
    from sklearn.manifold import TSNE

    n = len(vectors)
    reduced = PCA(n_components=min(50, n - 1, vectors.shape[1]), random_state=seed).fit_transform(vectors)
    embedding = TSNE(n_components=2, perplexity=min(perplexity, n - 1), init="pca", random_state=seed)
    return embedding.fit_transform(reduced)


def plot(panels: list[dict], points: Points, output: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    task_names = list(dict.fromkeys(points.tasks))
    colours = plt.get_cmap("tab10" if len(task_names) <= 10 else "tab20")
    colour_of = {task: colours(i % colours.N) for i, task in enumerate(task_names)}
    figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5), squeeze=False)
    for axis, panel in zip(axes[0], panels, strict=True):
        xy = np.array(panel["xy"])
        for kind in KINDS:
            rows = [i for i, k in enumerate(points.kinds) if k == kind]
            big = kind == "instruction"
            axis.scatter(
                xy[rows, 0],
                xy[rows, 1],
                c=[colour_of[points.tasks[i]] for i in rows],
                marker=MARKERS[kind],
                s=90 if big else 25,
                edgecolors="black" if big else "none",
                linewidths=0.5,
            )
        accuracy = panel["metrics"]["nn_accuracy"]
        axis.set_title(f"{panel['label']}\n1-NN task accuracy {100 * accuracy:.0f}%", fontsize=10)
        axis.set_xticks([])
        axis.set_yticks([])
    handles = [Line2D([], [], marker="o", linestyle="", color=colour_of[t], label=t) for t in task_names]
    handles += [Line2D([], [], marker=MARKERS[k], linestyle="", color="grey", label=k) for k in KINDS]
    figure.legend(handles=handles, loc="center right", fontsize=8, frameon=False)
    figure.tight_layout(rect=(0, 0, 0.85, 1))
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=120)
    plt.close(figure)


def run_name(checkpoint: Path) -> str:
    """The run folder of `<run>/checkpoints/<step>/pretrained_model`, else the checkpoint's own name."""
    parts = checkpoint.resolve().parts
    return parts[-4] if len(parts) >= 4 and parts[-3] == "checkpoints" else parts[-1]


def describe(policy: DetachPolicy) -> str:
    config = policy.config
    if config.hypernetwork == "detach":
        return f"detach T={config.num_refinement_steps}{'' if config.use_win else ' no WIN'}"
    return config.hypernetwork


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--checkpoints", nargs="+", required=True, help="detach pretrained_model folders")
    parser.add_argument("--labels", nargs="+", help="one per checkpoint (default: the hypernetwork, the run)")
    parser.add_argument("--paraphrases", default="metaworld", help="a shipped paraphrase set or a JSON file")
    parser.add_argument("--tasks", default="MT10", help="comma list of task names and/or Meta-World splits")
    parser.add_argument("--output", type=Path, required=True, help="the plot (.png); its .json beside it")
    parser.add_argument("--perplexity", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.labels is not None and len(args.labels) != len(args.checkpoints):
        raise ValueError(f"--labels: got {len(args.labels)} labels for {len(args.checkpoints)} checkpoints.")

    points = instruction_points(args.paraphrases, args.tasks)
    panels, encoders = [], set()
    for index, path in enumerate(args.checkpoints):
        policy = DetachPolicy.from_pretrained(path).eval()
        if policy.config.text_encoder not in encoders:
            encoders.add(policy.config.text_encoder)
            vectors = text_embeddings(policy, points.texts)
            panels.append(
                {
                    "label": f"text embedding ({policy.config.text_encoder})",
                    "checkpoint": None,
                    "vectors": vectors,
                }
            )
        label = args.labels[index] if args.labels else f"{describe(policy)} ({run_name(Path(path))})"
        vectors = flat_weights(policy, points.texts)
        panels.append({"label": label, "checkpoint": str(path), "vectors": vectors})

    print(
        f"{len(points.texts)} instructions of {len(set(points.tasks))} tasks ({args.paraphrases}: "
        "instruction, train and unseen paraphrases)"
    )
    print(
        f"{'':<44} {'1-NN acc':>8} {'unseen':>7} {'within':>10} {'across':>10} {'across/within':>13} "
        f"{'across/|w|':>10}"
    )
    for panel in panels:
        vectors = panel.pop("vectors")
        panel["metrics"] = metrics = manifold_metrics(vectors, points.tasks, points.kinds)
        panel["xy"] = tsne(vectors, args.perplexity, args.seed).tolist()
        unseen = metrics["nn_accuracy_unseen"]
        unseen = "" if unseen is None else f"{100 * unseen:.1f}%"
        print(
            f"{panel['label']:<44} {100 * metrics['nn_accuracy']:>7.1f}% {unseen:>7} "
            f"{metrics['within_task_distance']:>10.4g} {metrics['across_task_distance']:>10.4g} "
            f"{metrics['across_over_within']:>13.3f} {metrics['across_over_norm']:>10.3g}"
        )
    plot(panels, points, args.output)
    summary = args.output.with_suffix(".json")
    summary.write_text(
        json.dumps(
            {
                "paraphrases": args.paraphrases,
                "tasks": list(dict.fromkeys(points.tasks)),
                "points": [
                    {"text": text, "task": task, "kind": kind}
                    for text, task, kind in zip(points.texts, points.tasks, points.kinds, strict=True)
                ],
                "panels": panels,
            },
            indent=1,
        )
    )
    print(f"wrote {args.output} and {summary}")


if __name__ == "__main__":
    main()
