"""DeTaCH weight-generation time per instruction, and how it grows with the target MLP's width and depth (one
run).

Generation runs once per instruction at inference (then cached) and once per distinct instruction in a
training batch. For each target MLP (hidden width x hidden layers) the script builds DeTaCH's hypernetwork at
its other defaults (4-layer WIN, T=3 refinement steps, 128-d tokens) for the Meta-World features (ResNet-18
512-d + 4-d state in, a chunk of 10 4-d actions out) and times, interleaved round-robin:

- one new instruction (inference, no autograd), the cost of a cache miss in `select_action`;
- `--batch_instructions` instructions generated together, divided by their number (a training batch's cost per
  instruction, forward only).

Times are reported relative to the default MLP (320 x 5). Text features come from the frozen encoder's cache,
so the text encoder is not timed (it runs once per instruction and is shared by every size).

    python bench/bench_weight_generation.py                              # widths 128 320 640 x depths 3 5 8
    python bench/bench_weight_generation.py --widths 128 --depths 3 --repeats 1   # smoke test
"""

import argparse

import torch
from builders import TEXT_ENCODER
from common import command_line, instructions, print_machine, time_round_robin, write_results

from lerobot_hyper.instruction_cache import TextFeatureCache
from lerobot_hyper.target_mlp import MLPShape
from lerobot_hyper.text_encoders import FrozenTextEncoder
from lerobot_policy_hyper.detach.configuration_detach import DetachConfig
from lerobot_policy_hyper.detach.hypernetwork_detach import DetachHypernetwork

FEATURE_DIM = 512 + 4  # one ResNet-18 camera + the 4-d state
CHUNK, ACTION_DIM = 10, 4
DEFAULT = (DetachConfig.target_hidden_dim, DetachConfig.target_num_hidden_layers)


def hypernetwork(shape: MLPShape, text_dim: int) -> DetachHypernetwork:
    return DetachHypernetwork(DetachConfig(device="cpu"), shape, text_dim).eval()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--widths", type=int, nargs="+", default=[128, 320, 640])
    parser.add_argument("--depths", type=int, nargs="+", default=[3, 5, 8])
    parser.add_argument("--batch_instructions", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print_machine()
    torch.manual_seed(0)
    encoder = FrozenTextEncoder(TEXT_ENCODER, DetachConfig.text_max_length)
    text = TextFeatureCache(lambda: encoder)
    many = instructions(args.batch_instructions)
    one, batch = text(many[:1], "cpu"), text(many, "cpu")
    sizes = sorted({*((w, d) for w in args.widths for d in args.depths), DEFAULT})
    candidates, parameters = {}, {}
    for width, depth in sizes:
        shape = MLPShape.build(FEATURE_DIM, width, depth, CHUNK * ACTION_DIM)
        network = hypernetwork(shape, encoder.dim)
        parameters[f"{width}x{depth}"] = shape.num_parameters
        candidates[f"{width}x{depth}/one"] = lambda network=network: network(one)
        candidates[f"{width}x{depth}/batch"] = lambda network=network: network(batch)
    with torch.inference_mode():
        times = time_round_robin(candidates, repeats=args.repeats, warmup=1)
    default = times[f"{DEFAULT[0]}x{DEFAULT[1]}/one"]["min"]
    rows = {}
    print(
        f"{'width x depth':>14} {'generated':>10} {'one (ms)':>9} {'x default':>9} "
        f"{'per instr. in batch (ms)':>25}"
    )
    for width, depth in sizes:
        key = f"{width}x{depth}"
        one_s, batch_s = times[f"{key}/one"], times[f"{key}/batch"]
        rows[key] = {
            "width": width,
            "depth": depth,
            "generated_parameters": parameters[key],
            "one_instruction_ms": {k: 1e3 * v for k, v in one_s.items()},
            "per_instruction_in_batch_ms": {k: 1e3 * v / args.batch_instructions for k, v in batch_s.items()},
            "one_over_default": one_s["min"] / default,
        }
        print(
            f"{key:>14} {parameters[key]:>10,} {1e3 * one_s['min']:>9.1f} "
            f"{rows[key]['one_over_default']:>8.2f}x "
            f"{rows[key]['per_instruction_in_batch_ms']['min']:>25.1f}"
        )
    write_results(
        "weight_generation",
        command_line("bench_weight_generation.py"),
        {"settings": vars(args), "default": f"{DEFAULT[0]}x{DEFAULT[1]}", "rows": rows},
    )


if __name__ == "__main__":
    main()
