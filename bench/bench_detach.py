"""DeTaCH speed against LeRobot's ACT and Diffusion Policy built for the same Meta-World features (one run).

- control loop: `select_action` latency with n_action_steps=1 for every policy (each call runs the full
  inference; detach's weights are cached after the first call, so it runs only encoder + target MLP);
- weight generation: the time to generate one instruction's weights (once per task, "generate once, act many");
- training: one optimiser step (forward + backward + AdamW) against ACT at the same batch size.

    python bench/bench_detach.py            # paper-size detach (5x320 target MLP, T=3), 128px images
"""

import argparse
import sys

import torch

from common import metaworld_features, observation_batch, time_round_robin, write_results
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
from lerobot_policy_hyper.detach.configuration_detach import DetachConfig
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy

TASKS = ["reach the goal", "press the button from the top", "close the drawer", "slide the plate into the goal"]


def build_policies(image_size: int, chunk_size: int) -> dict[str, torch.nn.Module]:
    inputs, outputs = metaworld_features(image_size)
    common = {"input_features": inputs, "output_features": outputs, "device": "cpu"}
    policies = {
        "detach": DetachPolicy(
            DetachConfig(text_encoder="minilm", image_size=image_size, chunk_size=chunk_size, n_action_steps=1, **common)
        ),
        "act": ACTPolicy(
            ACTConfig(pretrained_backbone_weights=None, chunk_size=chunk_size, n_action_steps=1, **common)
        ),
        "diffusion": DiffusionPolicy(
            DiffusionConfig(
                pretrained_backbone_weights=None, crop_shape=None, n_action_steps=1, horizon=16, **common
            )
        ),
    }
    for policy in policies.values():
        policy.eval()
    return policies


def stateless_select(policy: torch.nn.Module, batch: dict):
    # reset() empties the action/observation queues, so every call runs inference as at an episode's first step.
    def call():
        policy.reset()
        with torch.inference_mode():
            return policy.select_action(batch)

    return call


def train_step(policy: torch.nn.Module, batch: dict):
    optimizer = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-4)

    def call():
        policy.train()
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    return call


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image_size", type=int, default=128)
    parser.add_argument("--chunk_size", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--train_batch_sizes", type=int, nargs="+", default=[8, 32])
    parser.add_argument("--train_repeats", type=int, default=3)
    args = parser.parse_args()
    torch.manual_seed(0)
    policies = build_policies(args.image_size, args.chunk_size)
    detach = policies["detach"]

    one = observation_batch(1, args.image_size, TASKS[:1])
    latency = time_round_robin(
        {name: stateless_select(policy, one) for name, policy in policies.items()}, repeats=args.repeats
    )
    generation = time_round_robin(
        {"generate_one_instruction": lambda: detach.generate_weights([TASKS[0]])}, repeats=args.repeats
    )
    with torch.no_grad():
        target_mlp = time_round_robin(
            {"target_mlp": lambda: detach._action_chunk(one, detach.cached_weights(TASKS[:1]), torch.zeros(1, dtype=torch.long))},
            repeats=args.repeats,
        )

    training = {}
    for batch_size in args.train_batch_sizes:
        batch = observation_batch(batch_size, args.image_size, TASKS, chunk_size=args.chunk_size)
        times = time_round_robin(
            {"detach": train_step(detach, batch), "act": train_step(policies["act"], batch)},
            repeats=args.train_repeats, warmup=1,
        )
        training[str(batch_size)] = {
            "detach_s": times["detach"], "act_s": times["act"], "detach_over_act": times["detach"] / times["act"],
        }

    results = {
        "select_action_ms": {name: 1e3 * t for name, t in latency.items()},
        "select_action_speedup_vs_detach": {name: t / latency["detach"] for name, t in latency.items()},
        "weight_generation_ms": 1e3 * generation["generate_one_instruction"],
        "encoder_plus_target_mlp_ms": 1e3 * target_mlp["target_mlp"],
        "generated_parameters": detach.target_shape.num_parameters,
        "hypernetwork_parameters": sum(p.numel() for p in detach.hypernetwork.parameters()),
        "train_step": training,
        "settings": vars(args),
    }
    print(f"select_action latency (ms, n_action_steps=1, batch 1, {args.image_size}px):")
    for name, ms in results["select_action_ms"].items():
        print(f"  {name:<10} {ms:9.2f}   {results['select_action_speedup_vs_detach'][name]:6.2f}x detach")
    print(f"weight generation per instruction: {results['weight_generation_ms']:.1f} ms "
          f"({results['generated_parameters']} generated parameters)")
    for batch_size, row in training.items():
        print(f"train step batch {batch_size}: detach {row['detach_s']:.3f}s, act {row['act_s']:.3f}s, "
              f"ratio {row['detach_over_act']:.2f}")
    write_results("detach", "python bench/bench_detach.py " + " ".join(sys.argv[1:]), results)


if __name__ == "__main__":
    main()
