"""The references Gen-HypRL's Cheetah-Vel policies are compared with, run at the test velocities in MuJoCo:

* nearest-zoo: every zoo policy of the training velocity nearest to the test velocity (the best a lookup in
  the zoo does without a generator);
* teacher: the zoo's shared SAC warm start (`lerobot-hyper-zoo --sac_warm_start_steps`) with its velocity
  input set to the test velocity. Every zoo policy is this teacher specialised to one training velocity and
  trained on a little, so interpolating between zoo policies is close to linear by construction, and the
  teacher is the upper reference: a generator of those policies matching it interpolates as well as the
  teacher itself generalises;
* autoencoder: the nearest-zoo policies encoded and decoded by a trained Gen-HypRL checkpoint's parameter
  autoencoder (`--policy_path`). Every generated policy is decoded by it, so this is what the latent space
  keeps of the zoo: a generator cannot do better than the autoencoder lets it.

Writes JSON for recipes/gen_hyprl_tables.py: {"tasks": {"task_<i>": {"velocity", "returns": [...], ...}}}.

    python recipes/gen_hyprl_cheetah_vel_baselines.py nearest_zoo --zoo=outputs/gen_hyprl_cheetah_vel/zoo \
        --train=train_10 --test 2 7 15 23 26 \
        --output=outputs/gen_hyprl_cheetah_vel/baselines/train_10/nearest_zoo.json
    python recipes/gen_hyprl_cheetah_vel_baselines.py teacher --zoo=outputs/gen_hyprl_cheetah_vel/zoo \
        --test 2 7 15 23 26 --episodes=20 --output=outputs/gen_hyprl_cheetah_vel/baselines/teacher.json
    RUN=outputs/gen_hyprl_cheetah_vel/runs/train/paper/seed0 CKPT=checkpoints/last/pretrained_model
    python recipes/gen_hyprl_cheetah_vel_baselines.py autoencoder --zoo=outputs/gen_hyprl_cheetah_vel/zoo \
        --train=train --test 2 7 15 23 26 --policy_path=$RUN/train/hypformer/$CKPT \
        --output=outputs/gen_hyprl_cheetah_vel/baselines/train/paper/seed0/autoencoder.json
"""

import argparse
import json
from pathlib import Path

import torch

from lerobot_hyper_envs.cheetah_vel import CheetahVelEnvConfig, instruction_for_velocity
from lerobot_hyper_envs.cheetah_vel.tasks import TEST_TASKS, VELOCITIES, resolve_task_indices
from lerobot_hyper_envs.zoo.rollouts import ZooEvaluator
from lerobot_policy_hyper.gen_hyprl.zoo.featurizer import ZooFeaturizer
from lerobot_policy_hyper.gen_hyprl.zoo.format import PolicyZoo, flatten_weights

WARM_START = "warm_start"


def evaluator(zoo: PolicyZoo, episodes: int, seed: int) -> ZooEvaluator:
    featurizer = ZooFeaturizer(zoo.architecture, zoo.input_mean, zoo.input_std)
    return ZooEvaluator(CheetahVelEnvConfig(render_mode=None), featurizer, episodes, seed)


def nearest_zoo_returns(
    zoo: PolicyZoo, train: str, test: list[int], episodes: int, seed: int, policy_path: str | None = None
) -> dict:
    """Per test task: the nearest training task and the return of each of its zoo policies at the test
    velocity; with `policy_path`, of each of them after that checkpoint's autoencoder encoded and decoded
    it."""
    autoencode = round_trip(policy_path, zoo) if policy_path else None
    train_tasks = resolve_task_indices(train)
    measure = evaluator(zoo, episodes, seed)
    results = {}
    try:
        for index in test:
            nearest = min(train_tasks, key=lambda i: abs(VELOCITIES[i] - VELOCITIES[index]))
            entries = zoo.entries_for(instruction_for_velocity(VELOCITIES[nearest]))
            weights = [
                torch.cat(layer) for layer in zip(*(zoo.load_weights(e) for e in entries), strict=True)
            ]
            if autoencode:
                weights = autoencode(weights)
            measured = measure.measure(instruction_for_velocity(VELOCITIES[index]), weights)
            results[f"task_{index}"] = {
                "velocity": VELOCITIES[index],
                "nearest_task": nearest,
                "nearest_velocity": VELOCITIES[nearest],
                "returns": [m.mean_return for m in measured],
            }
    finally:
        measure.close()
    return results


def round_trip(policy_path: str, zoo: PolicyZoo):
    """zoo weights -> the same policies through the checkpoint's parameter autoencoder (encode, decode)."""
    from lerobot_policy_hyper.gen_hyprl.modeling_gen_hyprl import GenHypRLPolicy

    policy = GenHypRLPolicy.from_pretrained(policy_path).eval()
    if policy.config.zoo_architecture != zoo.architecture:
        raise SystemExit(
            f"--policy_path: {policy_path} was trained on a zoo of policies "
            f"{policy.config.zoo_architecture}, --zoo={zoo.root} holds {zoo.architecture}; expected a "
            "checkpoint trained on --zoo."
        )

    def autoencode(weights):
        with torch.no_grad():
            return policy.decode_latents(policy.encode_policies(flatten_weights(weights)))

    return autoencode


def teacher_returns(zoo: PolicyZoo, test: list[int], episodes: int, seed: int) -> dict:
    """Per test task: the returns of the warm-start teacher at the test velocity, one per episode."""
    from lerobot_hyper_envs.zoo.warm_start import teacher_policy_at

    folder = zoo.root / WARM_START
    if not folder.is_dir():
        raise SystemExit(f"The zoo at {zoo.root} has no {WARM_START}/: build it with --sac_warm_start_steps.")
    measure = evaluator(zoo, 1, seed)
    results = {}
    try:
        for index in test:
            weights = teacher_policy_at(folder, VELOCITIES[index])
            copies = [
                layer.expand(episodes, -1, -1) for layer in weights
            ]  # one sub-env per episode, seeds differ
            measured = measure.measure(instruction_for_velocity(VELOCITIES[index]), copies)
            results[f"task_{index}"] = {
                "velocity": VELOCITIES[index],
                "returns": [m.mean_return for m in measured],
            }
    finally:
        measure.close()
    return results


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("baseline", choices=("nearest_zoo", "teacher", "autoencoder"))
    parser.add_argument("--zoo", required=True)
    parser.add_argument(
        "--train", help="nearest_zoo, autoencoder: the training split (or task indices) the generator saw"
    )
    parser.add_argument("--policy_path", help="autoencoder: a trained gen_hyprl checkpoint of that split")
    parser.add_argument("--test", nargs="+", type=int, default=list(TEST_TASKS), help="test task indices")
    parser.add_argument("--episodes", type=int, default=1, help="episodes per zoo policy / of the teacher")
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()
    zoo = PolicyZoo(args.zoo)
    if args.baseline in ("nearest_zoo", "autoencoder"):
        if not args.train:
            raise SystemExit(
                f"--train: {args.baseline} needs the training split (expected e.g. --train=train)."
            )
        if args.baseline == "autoencoder" and not args.policy_path:
            raise SystemExit(
                "--policy_path: autoencoder needs a trained gen_hyprl checkpoint (its pretrained_model)."
            )
        tasks = nearest_zoo_returns(zoo, args.train, args.test, args.episodes, args.seed, args.policy_path)
    else:
        tasks = teacher_returns(zoo, args.test, args.episodes, args.seed)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(
        json.dumps({"baseline": args.baseline, "train": args.train, "tasks": tasks}, indent=2)
    )
    for task, data in tasks.items():
        print(
            f"{args.baseline} {task}: mean return {sum(data['returns']) / len(data['returns']):.2f} "
            f"over {len(data['returns'])}"
        )


if __name__ == "__main__":
    main()
