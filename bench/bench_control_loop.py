"""Control-loop latency: `select_action` of every plugin policy against LeRobot's ACT and Diffusion Policy, all
built for the same Meta-World features (one run).

Every call is a full inference at batch 1 with n_action_steps=1 (`reset()` empties the queues first, as at an
episode's first step), so chunking does not hide any cost. What is generated per instruction is cached, as in an
episode: detach's weights, hyper_lora's adapters (on a default-size ACT with these features), gen_hyprl's decoded
policies (paper sizes, as after its hyplatent stage). Diffusion Policy runs its 100 DDPM denoising steps per call.

`detach_reference` is the same detach model after `ObservationEncoder.use_channels_last_on_cpu(False)`: the plain
NCHW path it ran before the inference changes of docs/profiling.md, so the run also prints their before/after ratio.
Goal (issue 5): detach at least 3x faster than ACT.

    python bench/bench_control_loop.py                        # 128 px, 10 repeats
    python bench/bench_control_loop.py --repeats 1 --skip diffusion    # smoke test
"""

import argparse

import torch

import builders
from common import command_line, instructions, observation_batch, print_machine, time_round_robin, write_results

DETACH_GOAL = 3.0


def build(image_size: int, chunk_size: int, skip: list[str]) -> dict[str, torch.nn.Module]:
    factories = {
        "detach": lambda: builders.detach(image_size, chunk_size),
        "detach_reference": lambda: builders.detach(image_size, chunk_size),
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
    return policies


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image_size", type=int, default=128)
    parser.add_argument("--chunk_size", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--skip", nargs="*", default=[], choices=["detach_reference", "hyper_lora", "gen_hyprl",
                                                                  "diffusion"])
    args = parser.parse_args()
    print_machine()
    policies = build(args.image_size, args.chunk_size, args.skip)
    one = observation_batch(1, args.image_size, instructions(1))
    if "detach_reference" in policies:
        with torch.inference_mode():  # the optimised path computes what the plain one does
            fast, plain = (policies[name].select_action(one) for name in ("detach", "detach_reference"))
            torch.testing.assert_close(fast, plain, rtol=1e-4, atol=1e-4)
    times = time_round_robin({name: builders.stateless_select(p, one) for name, p in policies.items()}, args.repeats)
    speedup = {name: times["act"]["min"] / t["min"] for name, t in times.items()}
    results = {
        "settings": vars(args),
        "select_action_ms": {name: {k: 1e3 * v for k, v in t.items()} for name, t in times.items()},
        "speedup_vs_act": speedup,
        "detach_goal": {"target": DETACH_GOAL, "met": speedup["detach"] >= DETACH_GOAL},
    }
    if "detach_reference" in times:
        results["detach_speedup_vs_reference"] = times["detach_reference"]["min"] / times["detach"]["min"]
    print(f"select_action latency, batch 1, n_action_steps=1, {args.image_size} px (fastest / median of "
          f"{args.repeats}):")
    for name, t in results["select_action_ms"].items():
        print(f"  {name:<18} {t['min']:9.2f} {t['median']:9.2f} ms   ACT / this: {speedup[name]:6.2f}x")
    print(f"detach vs ACT: {speedup['detach']:.2f}x (goal >= {DETACH_GOAL}x: "
          f"{'met' if results['detach_goal']['met'] else 'NOT met'})")
    if "detach_speedup_vs_reference" in results:
        print(f"detach channels-last vs plain NCHW path: {results['detach_speedup_vs_reference']:.2f}x")
    write_results("control_loop", command_line("bench_control_loop.py"), results)


if __name__ == "__main__":
    main()
