"""Where each policy's time goes: torch.profiler operator tables of `select_action` and of a training step.

Profiles (CPU, self time per operator, averaged per call):
- `select_action` at batch 1, n_action_steps=1, 128 px (as bench_control_loop.py) of detach, detach's plain
  NCHW path (`ObservationEncoder.use_channels_last_on_cpu(False)`: the path before the change in
  docs/profiling.md), hyper_lora, gen_hyprl and ACT;
- one training step (forward + backward + AdamW) at batch 32 with 8 distinct instructions, 64 px (as
  bench_training.py) of detach, hyper_lora and ACT.

It then times detach's optimised and plain `select_action` interleaved (no profiler attached) and prints the
before/after ratio. Results: bench/results/profile.json, rendered into docs/profiling.md.

    python bench/profile_policies.py
    python bench/profile_policies.py --calls 2 --top 5 --repeats 2     # smoke test
"""

import argparse

import builders
import torch
from bench_training import train_step
from common import (
    command_line,
    instructions,
    observation_batch,
    print_machine,
    time_round_robin,
    write_results,
)
from torch.profiler import ProfilerActivity, profile

CONTROL_SIZE, TRAIN_SIZE, CHUNK = 128, 64, 10
TRAIN_BATCH, TRAIN_INSTRUCTIONS = 32, 8


def operator_table(fn, calls: int, top: int) -> dict:
    fn()  # warm-up outside the profile (first-call allocations, cache fills)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(calls):
            fn()
    events = [e for e in prof.key_averages() if e.self_cpu_time_total > 0]
    total = sum(e.self_cpu_time_total for e in events)
    events.sort(key=lambda e: e.self_cpu_time_total, reverse=True)
    return {
        "total_ms": total / 1e3 / calls,
        "top": [
            {
                "name": e.key,
                "self_ms": e.self_cpu_time_total / 1e3 / calls,
                "share": e.self_cpu_time_total / total,
                "calls": e.count // calls,
            }
            for e in events[:top]
        ],
    }


def print_table(name: str, entry: dict) -> None:
    print(f"\n== {name}, {entry['what']}: {entry['total_ms']:.1f} ms of operator self time per call")
    for op in entry["top"]:
        print(f"  {op['name']:<42} {op['self_ms']:9.2f} ms {100 * op['share']:5.1f}%  x{op['calls']}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--calls", type=int, default=5, help="profiled calls per policy")
    parser.add_argument("--top", type=int, default=8, help="operators listed per policy")
    parser.add_argument(
        "--repeats", type=int, default=10, help="interleaved repeats of the before/after timing"
    )
    args = parser.parse_args()
    print_machine()
    torch.manual_seed(0)
    control = {
        "detach": builders.detach(CONTROL_SIZE, CHUNK),
        "hyper_lora": builders.hyper_lora(CONTROL_SIZE, CHUNK),
        "gen_hyprl": builders.gen_hyprl(CONTROL_SIZE, instructions(1)),
        "act": builders.act(CONTROL_SIZE, CHUNK),
    }
    torch.manual_seed(0)
    control["detach_reference"] = builders.detach(CONTROL_SIZE, CHUNK)
    control["detach_reference"].observation_encoder.use_channels_last_on_cpu(False)
    one = observation_batch(1, CONTROL_SIZE, instructions(1))
    profiles = {}
    for name, policy in control.items():
        entry = operator_table(builders.stateless_select(policy.eval(), one), args.calls, args.top)
        profiles[f"{name}/select_action"] = {"what": f"select_action, batch 1, {CONTROL_SIZE} px", **entry}
        print_table(name, profiles[f"{name}/select_action"])

    batch = observation_batch(TRAIN_BATCH, TRAIN_SIZE, instructions(TRAIN_INSTRUCTIONS), CHUNK)
    training = {
        "detach": builders.detach(TRAIN_SIZE, CHUNK),
        "hyper_lora": builders.hyper_lora(TRAIN_SIZE, CHUNK),
        "act": builders.act(TRAIN_SIZE, CHUNK),
    }
    for name, policy in training.items():
        entry = operator_table(train_step(policy, batch), max(1, args.calls // 2), args.top)
        what = f"training step, batch {TRAIN_BATCH}, {TRAIN_INSTRUCTIONS} instructions, {TRAIN_SIZE} px"
        profiles[f"{name}/train_step"] = {"what": what, **entry}
        print_table(name, profiles[f"{name}/train_step"])

    paths = {name: builders.stateless_select(control[name], one) for name in ("detach_reference", "detach")}
    times = time_round_robin(paths, repeats=args.repeats)
    speedup = times["detach_reference"]["min"] / times["detach"]["min"]
    print(
        f"\ndetach select_action: plain NCHW {1e3 * times['detach_reference']['min']:.1f} ms, channels-last "
        f"{1e3 * times['detach']['min']:.1f} ms (fastest of {args.repeats}): {speedup:.2f}x"
    )
    write_results(
        "profile",
        command_line("profile_policies.py"),
        {
            "settings": vars(args),
            "profiles": profiles,
            "speedup": speedup,
            "before_after_ms": {name: {k: 1e3 * v for k, v in t.items()} for name, t in times.items()},
        },
    )


if __name__ == "__main__":
    main()
