"""Training step time with per-sample paraphrases (`--policy.train_paraphrases=metaworld`) against the
original instructions: MT10 at batch 256, the state-only inputs of the MT10 experiments (4-d state +
Meta-World's 39-d observation, one action per frame), one process, by default one torch thread (one core of
the 2-core machine).

The claim under test: the hypernetwork generates once per distinct instruction string, so drawing a paraphrase
per sample (the paper's protocol, App. A.7.1: about 155 distinct strings per MT10 batch of 256 instead of 10)
multiplies its work, and `--policy.train_paraphrases_per_batch=k` bounds it (at most 10 k strings). Each
row times one optimiser step (forward + backward + AdamW, as lerobot-train's update) of detach and of the
monolithic baseline (`hypernetwork=monolithic`, which generates nothing per instruction), each policy's
variants interleaved round-robin after a warm-up step, apart from the other policy's (so that no step
follows one that freed much more memory than it needs); every step draws new paraphrases. Ratios are against
the same policy with the original instructions in this run. The text features of every instruction and
paraphrase are computed before timing, as after a training run's first steps (the policy caches them).

Sizes: the small detach of tests/conftest.py (2 x 32 target MLP, 32-d tokens, a 1-layer WIN, T=1) by default;
change them with the flags below.

    python bench/bench_paraphrase_training.py                     # batch 256, k in 1 2 4, 5 repeats, 1 thread
    python bench/bench_paraphrase_training.py --repeats 1 --per_batch 1   # smoke test
"""

import argparse

import torch
from common import command_line, print_machine, time_round_robin, write_results
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.metaworld import TASK_DESCRIPTIONS

from lerobot_hyper.paraphrases import load_paraphrase_set
from lerobot_hyper_envs.metaworld.splits import MT10
from lerobot_policy_hyper.detach.configuration_detach import DetachConfig
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy

PARAPHRASES = "metaworld"
STATE_DIM, ENV_STATE_DIM, ACTION_DIM = 4, 39, 4


def build(hypernetwork: str, args, **paraphrase_options) -> DetachPolicy:
    config = DetachConfig(
        input_features={
            "observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
            "observation.environment_state": PolicyFeature(FeatureType.ENV, (ENV_STATE_DIM,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
        device="cpu",
        text_encoder="minilm",
        chunk_size=1,
        n_action_steps=1,
        hypernetwork=hypernetwork,
        target_hidden_dim=args.target_hidden_dim,
        target_num_hidden_layers=args.target_num_hidden_layers,
        token_dim=args.token_dim,
        win_num_layers=args.win_num_layers,
        num_refinement_steps=args.num_refinement_steps,
        **paraphrase_options,
    )
    return DetachPolicy(config)


def batch(batch_size: int) -> dict:
    instructions = [TASK_DESCRIPTIONS[task] for task in MT10]
    return {
        "observation.state": torch.randn(batch_size, STATE_DIM),
        "observation.environment_state": torch.randn(batch_size, ENV_STATE_DIM),
        "action": torch.randn(batch_size, ACTION_DIM),
        "task": [instructions[i % len(instructions)] for i in range(batch_size)],
    }


def train_step(policy: DetachPolicy, inputs: dict, distinct: list[int]):
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-4)

    def call():
        policy.train()
        loss, info = policy.forward(inputs)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        distinct.append(info["n_instructions"])

    return call


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--batch_size", type=int, default=256)
    parser.add_argument(
        "--per_batch",
        type=int,
        nargs="*",
        default=[1, 2, 4],
        help="train_paraphrases_per_batch values to time besides the paper's per-sample draw",
    )
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--target_hidden_dim", type=int, default=32)
    parser.add_argument("--target_num_hidden_layers", type=int, default=2)
    parser.add_argument("--token_dim", type=int, default=32)
    parser.add_argument("--win_num_layers", type=int, default=1)
    parser.add_argument("--num_refinement_steps", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    machine = print_machine()
    torch.manual_seed(0)
    inputs = batch(args.batch_size)
    variants = {"original": {}, "per_sample": {"train_paraphrases": PARAPHRASES}}
    for k in args.per_batch:
        variants[f"per_batch_{k}"] = {"train_paraphrases": PARAPHRASES, "train_paraphrases_per_batch": k}
    paraphrases = load_paraphrase_set(PARAPHRASES, "bench")
    pools = [paraphrases.training_pool(TASK_DESCRIPTIONS[task], "bench") for task in MT10]
    every_string = sorted({text for pool in pools for text in pool})
    times, distinct = {}, {}
    for hypernetwork in ("detach", "monolithic"):
        steps = {}
        for variant, options in variants.items():
            policy = build(hypernetwork, args, **options)
            policy.text_features(every_string, "cpu")  # fill the text-feature cache, as after the first steps
            name = f"{hypernetwork}/{variant}"
            distinct[name] = []
            steps[name] = train_step(policy, inputs, distinct[name])
        times.update(time_round_robin(steps, repeats=args.repeats, warmup=1))
    rows = {}
    print(f"{'policy / instructions':<28} {'step s':>8} {'x original':>10} {'distinct strings':>17}")
    for name, t in times.items():
        hypernetwork = name.split("/")[0]
        rows[name] = {
            "step_s": t,
            "over_original": t["min"] / times[f"{hypernetwork}/original"]["min"],
            "mean_distinct_instructions": sum(distinct[name]) / len(distinct[name]),
        }
        print(
            f"{name:<28} {t['min']:>8.3f} {rows[name]['over_original']:>10.2f} "
            f"{rows[name]['mean_distinct_instructions']:>17.1f}"
        )
    write_results(
        "paraphrase_training",
        command_line("bench_paraphrase_training.py"),
        {
            "settings": vars(args),
            "rows": rows,
            "load_average_at_start": machine["load_average_at_start"],
        },
    )


if __name__ == "__main__":
    main()
