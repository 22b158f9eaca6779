"""Training step time and peak memory of detach and hyper_lora against LeRobot's ACT, by batch size and by the
number of distinct instructions in the batch (one run).

The claim under test: a hypernetwork generates once per distinct instruction, so its cost grows with the
number of instructions in a batch, not with the batch size; and its memory stays bounded however many
instructions a batch holds (detach generates them in checkpointed chunks of `max_instructions_per_chunk`;
goal: paper-size detach at batch 256 with 90 distinct instructions in <= 8 GB, the whole process's peak
resident set). Each configuration (batch size B, U distinct instructions, U <= B) times one optimiser step
(forward + backward + AdamW, as
lerobot-train's update) of every policy, interleaved round-robin after a warm-up step, then measures each
policy's peak memory during one more step.

Peak memory (CPU): the resident-set high-water mark a step adds above what was resident before it
(`common.peak_memory_mib`: free heap pages returned with malloc_trim, the kernel's VmHWM reset through
/proc/self/clear_refs, then VmHWM after the step minus VmRSS before). Model weights and, after the warm-up,
the optimiser state are resident before the step and so not counted; activations, gradients and kernel buffers
are.

Time per instruction against FLOPs: detach's step time at the most instructions, per instruction, beside the
FLOPs one instruction's generation costs in forward and backward (counted by torch's FlopCounterMode, the
recomputation of checkpointed chunks included) and the float32 matmul throughput measured in the same run: how
close the hypernetwork runs to what this CPU does on dense work.

Sizes: detach at the paper's defaults (5 x 320 target MLP, 4-layer WIN, T=3), ACT at LeRobot's defaults,
hyper_lora on that ACT. Images are 64 px (not 128) so that batch 128 fits a CPU run; every policy sees the
same 64 px frames. gen_hyprl is not here: its training steps learn from zoo parameters and behaviour
embeddings, and no stage generates anything per instruction of the batch.

    python bench/bench_training.py                                  # B in 8 32 256, U in 1 8 32 90, 2 repeats
    python bench/bench_training.py --batch_sizes 8 --instructions 1 8 --repeats 1   # smoke test
"""

import argparse

import builders
import torch
from common import (
    command_line,
    instructions,
    matmul_gflops,
    observation_batch,
    peak_memory_mib,
    print_machine,
    time_round_robin,
    write_results,
)
from torch.utils.flop_counter import FlopCounterMode

POLICIES = ("detach", "hyper_lora", "act")
MEMORY_GOAL_MIB = 8 * 1024


def build(image_size: int, chunk_size: int) -> dict[str, torch.nn.Module]:
    return {
        "detach": builders.detach(image_size, chunk_size),
        "hyper_lora": builders.hyper_lora(image_size, chunk_size),
        "act": builders.act(image_size, chunk_size),
    }


def train_step(policy: torch.nn.Module, batch: dict):
    optimizer = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-4)

    def call():
        policy.train()
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    return call


def bench_configuration(policies: dict, batch_size: int, count: int, args) -> dict:
    batch = observation_batch(batch_size, args.image_size, instructions(count), args.chunk_size)
    steps = {name: train_step(policy, batch) for name, policy in policies.items()}
    times = time_round_robin(steps, repeats=args.repeats, warmup=1)
    memory = {name: peak_memory_mib(step) for name, step in steps.items()}
    return {
        "step_s": times,
        "step_over_act": {name: t["min"] / times["act"]["min"] for name, t in times.items()},
        "peak_mib": memory,
        "detach_process_peak_mib": peak_memory_mib(steps["detach"], absolute=True),
    }


def generation_gflop_per_instruction(policy: torch.nn.Module, count: int) -> float:
    """GFLOP of generating one instruction's weights in a training step of `count` instructions, forward and
    backward.

    Each instruction is generated on its own, so the count is linear in the instructions; it is taken on two
    chunks of `max_instructions_per_chunk` (the checkpointed path, its recomputation included) or on all
    `count` where they fit one chunk. Under torch's FlopCounterMode the checkpointed chunks keep their
    activations (memory grows with the instructions as without chunking), so counting all 90 at once does not
    fit in memory.
    """
    chunk = policy.config.max_instructions_per_chunk
    counted = count if chunk is None or count <= chunk else min(count, 2 * chunk)
    policy.train()
    with FlopCounterMode(display=False) as counter:
        weights = policy.generate_weights(instructions(counted))
        sum(w.sum() for w in weights).backward()
    policy.zero_grad(set_to_none=True)
    return counter.get_total_flops() / 1e9 / counted


def growth(rows: dict, policy: str, small: tuple[int, int], large: tuple[int, int]) -> float | None:
    """Step time of `policy` at configuration `large` over `small` ((batch, instructions) keys)."""
    a, b = rows.get(f"{small[0]}x{small[1]}"), rows.get(f"{large[0]}x{large[1]}")
    return None if a is None or b is None else b["step_s"][policy]["min"] / a["step_s"][policy]["min"]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--image_size", type=int, default=64)
    parser.add_argument("--chunk_size", type=int, default=10)
    parser.add_argument("--batch_sizes", type=int, nargs="+", default=[8, 32, 256])
    parser.add_argument("--instructions", type=int, nargs="+", default=[1, 8, 32, 90])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    machine = print_machine()
    torch.manual_seed(0)
    policies = build(args.image_size, args.chunk_size)
    rows = {}
    print(
        f"{'batch':>5} {'instr':>5} " + " ".join(f"{name + ' s (xACT)':>20} {'MiB':>6}" for name in POLICIES)
    )
    for batch_size in args.batch_sizes:
        for count in args.instructions:
            if count > batch_size:
                continue  # a batch of B samples holds at most B distinct instructions
            row = bench_configuration(policies, batch_size, count, args)
            rows[f"{batch_size}x{count}"] = {"batch_size": batch_size, "instructions": count, **row}
            print(
                f"{batch_size:>5} {count:>5} "
                + " ".join(
                    f"{row['step_s'][n]['min']:>11.3f} ({row['step_over_act'][n]:5.2f}x) "
                    f"{row['peak_mib'][n]:>6.0f}"
                    for n in POLICIES
                )
            )
    sizes, counts = (
        sorted(args.batch_sizes),
        sorted(c for c in args.instructions if c <= min(args.batch_sizes)),
    )
    summary = {}
    for name in POLICIES:
        summary[name] = {
            "batch_growth": growth(rows, name, (sizes[0], counts[0]), (sizes[-1], counts[0])),
            "instruction_growth": growth(
                rows,
                name,
                (sizes[-1], min(args.instructions)),
                (sizes[-1], max(c for c in args.instructions if c <= sizes[-1])),
            ),
        }
        print(
            f"{name}: step time x{summary[name]['batch_growth'] or float('nan'):.2f} from batch {sizes[0]} "
            "to "
            f"{sizes[-1]} ({counts[0]} instruction), "
            f"x{summary[name]['instruction_growth'] or float('nan'):.2f} "
            f"from {min(args.instructions)} to the most instructions at batch {sizes[-1]}"
        )
    largest = max(rows.values(), key=lambda row: (row["instructions"], row["batch_size"]))
    count = largest["instructions"]
    gflop = generation_gflop_per_instruction(policies["detach"], count)
    seconds = largest["step_s"]["detach"]["min"] / count
    peak = matmul_gflops()
    efficiency = {
        "instructions": count,
        "batch_size": largest["batch_size"],
        "step_s_per_instruction": seconds,
        "generation_gflop_per_instruction": gflop,
        "achieved_gflops": gflop / seconds,
        "matmul_gflops": peak,
    }
    memory_goal = {
        "target_mib": MEMORY_GOAL_MIB,
        "process_peak_mib": largest["detach_process_peak_mib"],
        "met": largest["detach_process_peak_mib"] <= MEMORY_GOAL_MIB,
    }
    print(
        f"detach at batch {largest['batch_size']} with {count} instructions: {seconds:.3f} s per instruction "
        "for "
        f"{gflop:.1f} GFLOP (forward + backward) = {gflop / seconds:.1f} GFLOP/s; float32 matmul here: "
        f"{peak:.1f} "
        f"GFLOP/s. Process peak {memory_goal['process_peak_mib']:.0f} MiB (goal <= {MEMORY_GOAL_MIB}: "
        f"{'met' if memory_goal['met'] else 'not met'})."
    )
    write_results(
        "training",
        command_line("bench_training.py"),
        {
            "settings": vars(args),
            "rows": rows,
            "growth": summary,
            "efficiency": efficiency,
            "memory_goal": memory_goal,
            "max_instructions_per_chunk": policies["detach"].config.max_instructions_per_chunk,
            "load_average_at_start": machine["load_average_at_start"],
        },
    )


if __name__ == "__main__":
    main()
