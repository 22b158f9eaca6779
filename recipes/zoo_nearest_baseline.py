"""The zoo's own policies on unseen Cheetah-Vel velocities: each test velocity runs every zoo policy of the nearest
training velocity (the best a lookup in the zoo can do without a generator), in the real simulator.

    python recipes/zoo_nearest_baseline.py --zoo=outputs/gen_hyprl_cheetah_vel/zoo --train=train --test=2 7 15 23 26
"""

import argparse

import torch

from lerobot_hyper_envs.cheetah_vel import CheetahVelEnvConfig, instruction_for_velocity
from lerobot_hyper_envs.cheetah_vel.tasks import VELOCITIES, resolve_task_indices
from lerobot_policy_hyper.gen_hyprl.zoo.featurizer import ZooFeaturizer
from lerobot_policy_hyper.gen_hyprl.zoo.format import PolicyZoo
from lerobot_policy_hyper.gen_hyprl.zoo.rollouts import ZooEvaluator


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--zoo", required=True)
    parser.add_argument("--train", required=True, help="the training split (or task indices) the generator saw")
    parser.add_argument("--test", nargs="+", required=True, help="test task indices")
    parser.add_argument("--episodes", type=int, default=1, help="episodes per zoo policy")
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()

    zoo = PolicyZoo(args.zoo)
    featurizer = ZooFeaturizer(zoo.architecture, zoo.input_mean, zoo.input_std)
    evaluator = ZooEvaluator(CheetahVelEnvConfig(render_mode=None), featurizer, args.episodes, args.seed)
    train = resolve_task_indices(args.train)
    print("| task (return) | nearest training velocity | zoo policies | nearest-zoo mean | nearest-zoo best |")
    print("|---|---|---|---|---|")
    means, bests = [], []
    try:
        for index in (int(t) for t in args.test):
            nearest = min(train, key=lambda i: abs(VELOCITIES[i] - VELOCITIES[index]))
            entries = zoo.entries_for(instruction_for_velocity(VELOCITIES[nearest]))
            weights = [torch.cat(layer) for layer in zip(*(zoo.load_weights(e) for e in entries), strict=True)]
            returns = [m.mean_return for m in evaluator.measure(instruction_for_velocity(VELOCITIES[index]), weights)]
            means.append(sum(returns) / len(returns))
            bests.append(max(returns))
            print(f"| task_{index} | {VELOCITIES[nearest]:.3f} (task {nearest}) | {len(entries)} | {means[-1]:.2f} | "
                  f"{bests[-1]:.2f} |")
    finally:
        evaluator.close()
    print(f"| **average** | | | {sum(means) / len(means):.2f} | {sum(bests) / len(bests):.2f} |")


if __name__ == "__main__":
    main()
