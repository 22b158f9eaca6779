"""Control-loop latency: `select_action` of every plugin policy against LeRobot's ACT and Diffusion Policy,
all built for the same Meta-World features (one run).

Every call is a full inference at batch 1 with n_action_steps=1 (`reset()` empties the queues first, as at an
episode's first step), so chunking does not hide any cost. What is generated per instruction is cached, as in
an episode: detach's weights, hyper_lora's adapters (on a default-size ACT with these features), gen_hyprl's
decoded policies (paper sizes, as after its hyplatent stage). Diffusion Policy runs its 100 DDPM denoising
steps per call.

`detach_reference` is the same detach model after `ObservationEncoder.use_channels_last_on_cpu(False)`: the
plain NCHW path it ran before the inference changes of docs/profiling.md, so the run also prints their
before/after ratio. Goal: detach at least 3x faster than ACT.

The limit of a policy that sees a camera is its vision trunk: `*_trunk` times detach's ResNet alone on the
same frame (as its inference runs it), so `detach / detach_trunk - 1` is all that detach adds per control step
(goal <= 15 %).
`detach_bn` is detach with the paper's backbone kind (ResNet-18 with BatchNorm,
`--policy.use_group_norm=false`; the ImageNet weights cannot be downloaded here, and the speed does not depend
on the values), whose BatchNorm is folded into the convolutions at inference; `detach_bn_unfolded` runs the
same model without folding.

    python bench/bench_control_loop.py                        # 128 px, 10 repeats
    python bench/bench_control_loop.py --repeats 1 --skip diffusion    # smoke test
"""

import argparse

import builders
import torch
from common import (
    command_line,
    instructions,
    observation_batch,
    print_machine,
    time_round_robin,
    write_results,
)

DETACH_GOAL = 3.0
OVERHEAD_GOAL = 0.15


def build(image_size: int, chunk_size: int, skip: list[str]) -> dict[str, torch.nn.Module]:
    factories = {
        "detach": lambda: builders.detach(image_size, chunk_size),
        "detach_reference": lambda: builders.detach(image_size, chunk_size),
        "detach_bn": lambda: builders.detach(image_size, chunk_size, use_group_norm=False),
        "detach_bn_unfolded": lambda: builders.detach(image_size, chunk_size, use_group_norm=False),
        "hyper_lora": lambda: builders.hyper_lora(image_size, chunk_size),
        "gen_hyprl": lambda: builders.gen_hyprl(image_size, instructions(1)),
        "act": lambda: builders.act(image_size, chunk_size),
        "diffusion": lambda: builders.diffusion(image_size),
    }
    policies = {}
    for name, factory in factories.items():
        if name not in skip:
            torch.manual_seed(0)  # detach and detach_reference: the same weights
            policies[name] = factory().eval()
    if "detach_reference" in policies:
        policies["detach_reference"].observation_encoder.use_channels_last_on_cpu(False)
    if "detach_bn_unfolded" in policies:
        policies["detach_bn_unfolded"].observation_encoder.fold_batch_norm_at_inference = False
    return policies


def trunk_call(policy: torch.nn.Module, batch: dict):
    """detach's vision trunk alone on the batch's frame, in the layout and form its inference uses."""
    encoder = policy.observation_encoder
    frames = batch["observation.image"].contiguous(memory_format=encoder._memory_format)

    def call():
        with torch.inference_mode():
            return encoder._inference_backbone(0)(frames)

    return call


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--image_size", type=int, default=128)
    parser.add_argument("--chunk_size", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument(
        "--skip",
        nargs="*",
        default=[],
        choices=[
            "detach_reference",
            "detach_bn",
            "detach_bn_unfolded",
            "hyper_lora",
            "gen_hyprl",
            "diffusion",
        ],
    )
    args = parser.parse_args()
    print_machine()
    policies = build(args.image_size, args.chunk_size, args.skip)
    one = observation_batch(1, args.image_size, instructions(1))
    if "detach_reference" in policies:
        with torch.inference_mode():  # the optimised path computes what the plain one does
            fast, plain = (policies[name].select_action(one) for name in ("detach", "detach_reference"))
            torch.testing.assert_close(fast, plain, rtol=1e-4, atol=1e-4)
    candidates = {name: builders.stateless_select(p, one) for name, p in policies.items()}
    for name in ("detach", "detach_bn"):
        if name in policies:
            candidates[f"{name}_trunk"] = trunk_call(policies[name], one)
    if "detach_bn_unfolded" in policies:
        with torch.inference_mode():  # folding changes the computation, not the result
            torch.testing.assert_close(
                policies["detach_bn"].select_action(one),
                policies["detach_bn_unfolded"].select_action(one),
                rtol=1e-3,
                atol=1e-3,
            )
    times = time_round_robin(candidates, args.repeats)
    speedup = {name: times["act"]["min"] / t["min"] for name, t in times.items()}
    overhead = {
        name: times[name]["min"] / times[f"{name}_trunk"]["min"] - 1
        for name in ("detach", "detach_bn")
        if f"{name}_trunk" in times
    }
    results = {
        "settings": vars(args),
        "select_action_ms": {name: {k: 1e3 * v for k, v in t.items()} for name, t in times.items()},
        "speedup_vs_act": speedup,
        "detach_goal": {"target": DETACH_GOAL, "met": speedup["detach"] >= DETACH_GOAL},
        "overhead_over_trunk": overhead,
        "overhead_goal": {"target": OVERHEAD_GOAL, "met": overhead.get("detach", 1.0) <= OVERHEAD_GOAL},
    }
    if "detach_bn_unfolded" in times:
        results["folding_speedup"] = times["detach_bn_unfolded"]["min"] / times["detach_bn"]["min"]
    if "detach_reference" in times:
        results["detach_speedup_vs_reference"] = times["detach_reference"]["min"] / times["detach"]["min"]
    print(
        f"select_action latency, batch 1, n_action_steps=1, {args.image_size} px (fastest / median of "
        f"{args.repeats}):"
    )
    for name, t in results["select_action_ms"].items():
        print(f"  {name:<18} {t['min']:9.2f} {t['median']:9.2f} ms   ACT / this: {speedup[name]:6.2f}x")
    print(
        f"detach vs ACT: {speedup['detach']:.2f}x (goal >= {DETACH_GOAL}x: "
        f"{'met' if results['detach_goal']['met'] else 'NOT met'})"
    )
    if "detach_speedup_vs_reference" in results:
        print(f"detach channels-last vs plain NCHW path: {results['detach_speedup_vs_reference']:.2f}x")
    for name, value in overhead.items():
        print(f"{name} beyond its vision trunk: {100 * value:+.1f} % (goal <= {100 * OVERHEAD_GOAL:.0f} %)")
    if "folding_speedup" in results:
        print(f"detach_bn with BatchNorm folded vs unfolded: {results['folding_speedup']:.2f}x")
    write_results("control_loop", command_line("bench_control_loop.py"), results)


if __name__ == "__main__":
    main()
