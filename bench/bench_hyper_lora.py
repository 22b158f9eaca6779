"""Hyper-LoRA and MT-LoRA overhead against the frozen base policy they adapt (LeRobot's default-size ACT), one
run.

- forward: the training forward (`policy.forward(batch)`, autograd on) at batch 32 with 8 distinct
  instructions; Hyper-LoRA generates its adapters once per distinct instruction inside it (goal: <= 1.25x the
  frozen base);
- select_action: latency at batch 1 with the action queue emptied before each call, so every call predicts a
  chunk (Hyper-LoRA's adapters come from its per-instruction cache, as during an episode);
- adapter generation: Hyper-LoRA's one-off cost for a new instruction;
- trainable parameter counts.

Timing: candidates run interleaved (round-robin, `common.time_round_robin`) after a warm-up; on a shared
machine other processes only ever add time, so ratios use the fastest of the repeats (medians are saved too).

Two bases: "act" (one 128 px camera + state: the ResNet-18 backbone dominates) and "act_state" (environment
state only: the transformer, i.e. the adapted part, dominates; the worst case for the overhead).

    python bench/bench_hyper_lora.py
"""

import argparse
import tempfile
from pathlib import Path

import torch
from builders import stateless_select
from common import (
    command_line,
    metaworld_features,
    observation_batch,
    print_machine,
    time_round_robin,
    write_results,
)
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy

from lerobot_hyper.frozen_base import count_parameters
from lerobot_policy_hyper.hyper_lora.configuration_hyper_lora import HyperLoraConfig
from lerobot_policy_hyper.hyper_lora.modeling_hyper_lora import HyperLoraPolicy
from lerobot_policy_hyper.mt_lora.configuration_mt_lora import MtLoraConfig
from lerobot_policy_hyper.mt_lora.modeling_mt_lora import MtLoraPolicy

TASKS = [
    "Reach a goal position",
    "Push the puck to a goal",
    "Pick and place a puck to a goal",
    "Open a door",
    "Open a drawer",
    "Close a drawer",
    "Press a button from the top",
    "Insert a peg sideways",
]
FORWARD_GOAL = 1.25
ENV_STATE_DIM = 39


def base_features(variant: str, image_size: int) -> tuple[dict, dict]:
    inputs, outputs = metaworld_features(image_size)
    if variant == "act_state":
        inputs = {
            "observation.state": inputs["observation.state"],
            "observation.environment_state": PolicyFeature(FeatureType.ENV, (ENV_STATE_DIM,)),
        }
    return inputs, outputs


def make_batch(variant: str, batch_size: int, image_size: int, tasks: list[str], chunk_size: int) -> dict:
    batch = observation_batch(batch_size, image_size, tasks, chunk_size)
    if variant == "act_state":
        del batch["observation.image"]
        batch["observation.environment_state"] = torch.randn(batch_size, ENV_STATE_DIM)
    return batch


def build(variant: str, args, directory: Path) -> dict[str, torch.nn.Module]:
    inputs, outputs = base_features(variant, args.image_size)
    config = ACTConfig(
        pretrained_backbone_weights=None,
        chunk_size=args.chunk_size,
        n_action_steps=1,
        device="cpu",
        input_features=inputs,
        output_features=outputs,
    )
    ACTPolicy(config).save_pretrained(directory)
    return {
        "base": ACTPolicy.from_pretrained(directory).requires_grad_(False),
        "hyper_lora": HyperLoraPolicy(
            HyperLoraConfig(base_policy_path=str(directory), text_encoder=args.text_encoder, device="cpu")
        ),
        "mt_lora": MtLoraPolicy(MtLoraConfig(base_policy_path=str(directory), device="cpu")),
    }


def forward_call(policy: torch.nn.Module, batch: dict):
    def call():
        policy.train()
        return policy.forward(batch)

    return call


def ratios(times: dict) -> dict[str, float]:
    return {name: t["min"] / times["base"]["min"] for name, t in times.items()}


def bench_variant(variant: str, args, directory: Path) -> dict:
    torch.manual_seed(0)
    policies = build(variant, args, directory)
    tasks = TASKS[: args.instructions]
    batch = make_batch(variant, args.batch_size, args.image_size, tasks, args.chunk_size)
    one = make_batch(variant, 1, args.image_size, tasks[:1], args.chunk_size)
    forward = time_round_robin(
        {n: forward_call(p, batch) for n, p in policies.items()}, args.repeats, warmup=1
    )
    latency = time_round_robin(
        {n: stateless_select(p, one) for n, p in policies.items()}, args.repeats * 4, warmup=3
    )
    hyper_lora = policies["hyper_lora"]
    with torch.no_grad():
        generation = time_round_robin(
            {"new": lambda: hyper_lora.generate_adapters([tasks[0]])}, args.repeats * 4, warmup=1
        )
    return {
        "forward_s": forward,
        "forward_ratio": ratios(forward),
        "select_action_s": latency,
        "select_action_ratio": ratios(latency),
        "adapter_generation_ms": 1e3 * generation["new"]["min"],
        "adapted_layers": len(hyper_lora.targets),
        "parameters": {
            "base_total": count_parameters(policies["base"], trainable_only=False),
            "hyper_lora_trainable": count_parameters(hyper_lora),
            "mt_lora_trainable": count_parameters(policies["mt_lora"]),
        },
        "forward_goal_met": ratios(forward)["hyper_lora"] <= FORWARD_GOAL,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--variants", nargs="+", default=["act", "act_state"], choices=["act", "act_state"])
    parser.add_argument("--batch_size", type=int, default=32)
    parser.add_argument("--instructions", type=int, default=8)
    parser.add_argument("--image_size", type=int, default=128)
    parser.add_argument("--chunk_size", type=int, default=10)
    parser.add_argument("--text_encoder", default="minilm")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    print_machine()
    results = {"settings": vars(args), "variants": {}}
    for variant in args.variants:
        with tempfile.TemporaryDirectory() as directory:
            row = bench_variant(variant, args, Path(directory))
        results["variants"][variant] = row
        counts = row["parameters"]
        print(
            f"\n== base {variant}: {counts['base_total']:,} parameters, {row['adapted_layers']} adapted "
            "layers; "
            f"trainable: hyper_lora {counts['hyper_lora_trainable']:,}, mt_lora "
            f"{counts['mt_lora_trainable']:,}"
        )
        print(
            f"{'':12}{'forward (s)':>12}{'median':>9}{'ratio':>8}"
            f"{'select_action (ms)':>21}{'median':>9}{'ratio':>8}"
        )
        for name in ("base", "hyper_lora", "mt_lora"):
            forward, latency = row["forward_s"][name], row["select_action_s"][name]
            print(
                f"{name:12}{forward['min']:12.3f}{forward['median']:9.3f}{row['forward_ratio'][name]:7.2f}x"
                f"{1e3 * latency['min']:21.1f}{1e3 * latency['median']:9.1f}"
                f"{row['select_action_ratio'][name]:7.2f}x"
            )
        print(
            f"hyper_lora adapter generation for a new instruction: {row['adapter_generation_ms']:.1f} ms; "
            f"forward goal (<= {FORWARD_GOAL}x base at batch {args.batch_size}, {args.instructions} "
            "instructions): "
            f"{'met' if row['forward_goal_met'] else 'NOT met'}"
        )
    write_results("hyper_lora", command_line("bench_hyper_lora.py"), results)


if __name__ == "__main__":
    main()
