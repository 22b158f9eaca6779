"""What a detach checkpoint's hypernetwork generates and where its gradients go (the investigation of issue
14).

    python recipes/detach_diagnostics.py --checkpoint outputs/.../pretrained_model \
        --dataset.root data/mt10_state --dataset.repo_id local/detach_mt10 [--batch_size 256]

For the checkpoint's training instructions (the dataset's tasks) it prints, per generated layer:
- row diversity: the mean |cosine similarity| between the rows of a generated weight matrix and the ratio of
  its two largest singular values (a layer whose rows are nearly one vector is rank-1: every hidden unit the
  same feature);
- instruction dependence: the distance between two instructions' generated weights relative to their norm;
and, for one training batch of the dataset (its loss as lerobot-train computes it), the gradient norm reaching
each hypernetwork component (WIN, each refinement step's modules, the row encoders) and the observation
encoder.
"""

import argparse
import itertools

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors

import lerobot_policy_hyper  # noqa: F401  registers detach
from lerobot_hyper.target_mlp import split_rows
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy


def row_diversity(weight: torch.Tensor) -> tuple[float, float]:
    """(mean |cos| between distinct rows, largest / second-largest singular value) of one (out, in) matrix."""
    cosine = torch.nn.functional.cosine_similarity(weight[:, None], weight[None], dim=-1)
    off_diagonal = cosine[~torch.eye(len(weight), dtype=torch.bool)].abs().mean()
    singular = torch.linalg.svdvals(weight)
    return float(off_diagonal), float(singular[0] / singular[1]) if len(singular) > 1 else float("nan")


def gradient_norms(policy: DetachPolicy, batch: dict) -> dict[str, float]:
    policy.train()
    policy.zero_grad(set_to_none=True)
    loss, _ = policy.forward(batch)
    loss.backward()
    groups = {"observation_encoder": policy.observation_encoder}
    hypernetwork = policy.hypernetwork
    groups.update(
        {f"hypernetwork.{name}": module for name, module in hypernetwork.named_children() if name != "steps"}
    )
    for index, step in enumerate(getattr(hypernetwork, "steps", [])):
        groups.update({f"steps.{index}.{name}": module for name, module in step.named_children()})
    norms = {"loss": loss.item()}
    for name, module in groups.items():
        grads = [p.grad for p in module.parameters() if p.grad is not None]
        norms[name] = float(torch.sqrt(sum((g**2).sum() for g in grads))) if grads else 0.0
    return norms


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--dataset.repo_id", dest="repo_id", required=True)
    parser.add_argument("--dataset.root", dest="root", required=True)
    parser.add_argument("--batch_size", type=int, default=256)
    args = parser.parse_args()
    config = PreTrainedConfig.from_pretrained(args.checkpoint)
    config.device = "cpu"
    policy = DetachPolicy.from_pretrained(args.checkpoint, config=config)
    meta = LeRobotDatasetMetadata(args.repo_id, root=args.root)
    dataset = LeRobotDataset(
        args.repo_id, root=args.root, delta_timestamps=resolve_delta_timestamps(policy.config, meta)
    )
    instructions = list(dataset.meta.tasks.index)
    policy.eval()
    with torch.no_grad():
        weights = policy.generate_weights(instructions)
    print(
        f"{len(instructions)} instructions; per generated layer (rows x inputs): mean |cos| between rows, "
        "sigma_1 / sigma_2, relative distance between instructions"
    )
    for index, rows in enumerate(weights):
        weight, _ = split_rows(rows)
        diversity = [row_diversity(w) for w in weight]
        distances = [
            float((weight[a] - weight[b]).norm() / weight[a].norm())
            for a, b in itertools.combinations(range(len(weight)), 2)
        ] or [0.0]
        print(
            f"  layer {index} {tuple(weight.shape[1:])}: |cos| "
            f"{sum(d[0] for d in diversity) / len(diversity):.3f}"
            f"  sigma1/sigma2 {sum(d[1] for d in diversity) / len(diversity):.2f}"
            f"  instruction distance {sum(distances) / len(distances):.3f}"
        )
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=args.checkpoint)
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=args.batch_size, shuffle=True, generator=torch.Generator().manual_seed(0)
    )
    norms = gradient_norms(policy, preprocessor(next(iter(loader))))
    print(f"gradient norms on one batch of {args.batch_size} (loss {norms.pop('loss'):.4f}):")
    for name, norm in norms.items():
        print(f"  {name:<40} {norm:.3e}")


if __name__ == "__main__":
    main()
