"""The paper's Fig. 4: 2-D PCA of generated policy latents against the zoo's ground-truth latents, per task.

For each task, the ground truth is the autoencoder latent of every zoo policy of that task; HypLatent's latents are
generator samples, HypFormer's are refined samples. Each task gets two panels (HypLatent left, HypFormer right;
generated red, ground truth blue) in one PCA fitted on that task's points. Also prints, per task, the mean
distance from a generated latent to its nearest ground-truth latent (in the normalised latent space).

    python recipes/gen_hyprl_latent_pca.py --policy_path=outputs/train/mw_hypformer/checkpoints/last/pretrained_model \
        --zoo_path=outputs/zoo/mw --tasks button-press-v3 dial-turn-v3 door-open-v3 --output=outputs/latent_pca.png
"""

import argparse
from pathlib import Path

import torch

import lerobot_policy_hyper  # noqa: F401  registers gen_hyprl
from lerobot_policy_hyper.gen_hyprl.modeling_gen_hyprl import GenHypRLPolicy
from lerobot_policy_hyper.gen_hyprl.zoo import PolicyZoo, flatten_weights


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy_path", required=True, help="a gen_hyprl checkpoint trained through stage hypformer")
    parser.add_argument("--zoo_path", required=True)
    parser.add_argument("--tasks", nargs="+", required=True, help="zoo task names (e.g. Meta-World env names)")
    parser.add_argument("--num_samples", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("latent_pca.png"))
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.decomposition import PCA

    policy = GenHypRLPolicy.from_pretrained(args.policy_path).eval()
    zoo = PolicyZoo(args.zoo_path)
    figure, axes = plt.subplots(len(args.tasks), 2, figsize=(8, 4 * len(args.tasks)), squeeze=False)
    print(f"{'task':<24} {'HypLatent':>10} {'HypFormer':>10}   mean distance to the nearest zoo latent")
    for row, task in enumerate(args.tasks):
        entries = [e for e in zoo.manifest.entries if e.task == task]
        if not entries:
            raise KeyError(f"The zoo has no task {task!r}; its tasks: {sorted({e.task for e in zoo.manifest.entries})}")
        truth = policy.encode_policies(torch.cat([flatten_weights(zoo.load_weights(e)) for e in entries]))
        generated = {name: policy.sample_latents(entries[0].instruction, args.num_samples, hypformer, args.seed)
                     for name, hypformer in (("HypLatent", False), ("HypFormer", True))}
        pca = PCA(n_components=2).fit(torch.cat([truth, *generated.values()]).cpu().numpy())
        distances = []
        for column, (name, latents) in enumerate(generated.items()):
            distances.append(torch.cdist(latents, truth).min(dim=1).values.mean().item())
            axis = axes[row, column]
            for points, colour, label in ((truth, "tab:blue", "ground truth"), (latents, "tab:red", "generated")):
                xy = pca.transform(points.cpu().numpy())
                axis.scatter(xy[:, 0], xy[:, 1], s=10, c=colour, label=label, alpha=0.7)
            axis.set_title(f"{task}: {name}")
            axis.legend(loc="best", fontsize=8)
        print(f"{task:<24} {distances[0]:>10.3f} {distances[1]:>10.3f}")
    figure.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.output, dpi=120)
    print(f"saved {args.output}")


if __name__ == "__main__":
    main()
