"""What the Hyper-LoRA recipes need to know about their adapters before and after training.

    python recipes/hyper_lora_adapters.py action-head (--base <checkpoint or Hub id> | --type <policy type>)
        The base sub-modules trained along with the adapters, as `--policy.trainable_base_modules` takes them:
        the module that turns the base's features into actions (the paper also trains Octo's diffusion head,
        §4.1).
    python recipes/hyper_lora_adapters.py base-type --base <checkpoint or Hub id>
        The base's policy type (its config.json), checked to be a registered policy that is not an adapter.
    python recipes/hyper_lora_adapters.py matched-rank --base <checkpoint> --matched_to <method> \\
            --hyper_lora "<args>" --mt_lora "<args>" --out <json>
        The MT-LoRA rank whose trainable parameters come closest to the Hyper-LoRA variant's (the paper
        matches them, Appendix 5.3): both adapters built on the base as `lerobot-train <args>` builds them; an
        error if the closest rank is more than 10 % off.
    python recipes/hyper_lora_adapters.py count <checkpoint> --method <name> --steps <N> --out <json>
        A trained adapter checkpoint's trainable parameters (`--frozen`: the base itself, adapted by nothing).

Parameters are counted on the architecture a checkpoint's config builds (the base's weights are not needed).
"""

import argparse
import contextlib
import json
import shlex
import sys
from pathlib import Path

import draccus
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class
from lerobot.policies.pretrained import PreTrainedPolicy

import lerobot_policy_hyper  # noqa: F401  registers the adapter policy types
from lerobot_hyper.frozen_base import count_parameters, read_base_config

MATCH_TOLERANCE = 0.10
POLICY_PREFIX = "--policy."

# Per base type, the modules between its last adapted layer and the actions (flow-matching VLAs: the action
# and time projections around the action expert, whose MLPs get LoRA; detach: the heads that emit its action
# MLP's weights).
ACTION_HEADS = {
    "act": ["model.action_head"],
    "detach": ["hypernetwork.initial.row_heads"],
    "smolvla": [
        "model.action_in_proj",
        "model.action_out_proj",
        "model.action_time_mlp_in",
        "model.action_time_mlp_out",
    ],
    "pi0": [
        "model.action_in_proj",
        "model.action_out_proj",
        "model.action_time_mlp_in",
        "model.action_time_mlp_out",
    ],
    "pi05": ["model.action_in_proj", "model.action_out_proj", "model.time_mlp_in", "model.time_mlp_out"],
}


def action_head(base_type: str) -> list[str]:
    if base_type not in ACTION_HEADS:
        raise ValueError(
            f"A '{base_type}' base has no known action head (known: {sorted(ACTION_HEADS)}); set "
            "TRAIN_ACTION_HEAD=0 to train the adapters alone."
        )
    return ACTION_HEADS[base_type]


def quiet_build(policy_class: type[PreTrainedPolicy], config: PreTrainedConfig) -> PreTrainedPolicy:
    with contextlib.redirect_stdout(sys.stderr):  # stdout carries this script's answer
        return policy_class(config)


def adapter_on(base: str, args: list[str]) -> PreTrainedPolicy:
    """The adapter policy `lerobot-train <args> --policy.base_policy_path=<base>` builds, its base's
    architecture with fresh weights."""
    fields = dict(
        arg.removeprefix(POLICY_PREFIX).split("=", 1) for arg in args if arg.startswith(POLICY_PREFIX)
    )
    fields.update(base_policy_path=base, device="cpu")
    config_class = PreTrainedConfig.get_choice_class(fields.pop("type"))
    config = draccus.parse(config_class, args=[f"--{name}={value}" for name, value in fields.items()])
    config.base_embedded = True  # build the base's modules without reading its weights
    return quiet_build(get_policy_class(config.type), config)


def matched_rank(base: str, matched_to: str, hyper_lora_args: list[str], mt_lora_args: list[str]) -> dict:
    target = count_parameters(adapter_on(base, hyper_lora_args))
    # MT-LoRA's trainable parameters grow linearly with the rank: r * (in + out) per target layer, plus the
    # trained base modules.
    at_one, at_two = (
        count_parameters(adapter_on(base, [*mt_lora_args, f"--policy.lora_rank={r}"])) for r in (1, 2)
    )
    per_rank = at_two - at_one
    rank = max(1, round((target - (at_one - per_rank)) / per_rank))
    matched = count_parameters(adapter_on(base, [*mt_lora_args, f"--policy.lora_rank={rank}"]))
    difference = (matched - target) / target
    if abs(difference) > MATCH_TOLERANCE:
        raise ValueError(
            f"MT-LoRA's closest rank {rank} has {matched:,} trainable parameters, {difference:+.1%} off "
            f"Hyper-LoRA's {target:,} (tolerance {MATCH_TOLERANCE:.0%})."
        )
    return {
        "matched_to": matched_to,
        "hyper_lora_trainable_parameters": target,
        "mt_lora_rank": rank,
        "mt_lora_trainable_parameters": matched,
        "relative_difference": difference,
    }


def parameter_record(checkpoint: Path, method: str, steps: int, frozen: bool) -> dict:
    config = PreTrainedConfig.from_pretrained(checkpoint, cli_overrides=["--device=cpu"])
    policy = quiet_build(get_policy_class(config.type), config)
    return {
        "method": method,
        "policy_type": config.type,
        "steps": 0 if frozen else steps,
        "trainable_parameters": 0 if frozen else count_parameters(policy),
        "total_parameters": count_parameters(policy, trainable_only=False),
        "lora_rank": getattr(config, "lora_rank", None),
        "trainable_base_modules": getattr(config, "trainable_base_modules", []),
    }


def write_json(path: Path, record: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True)
    head = commands.add_parser("action-head").add_mutually_exclusive_group(required=True)
    head.add_argument("--base", help="a base policy checkpoint directory or Hub repo id")
    head.add_argument("--type", help="a base policy type")
    commands.add_parser("base-type").add_argument("--base", required=True)
    match = commands.add_parser("matched-rank")
    match.add_argument("--base", required=True)
    match.add_argument("--matched_to", required=True, help="the recipe's name of the Hyper-LoRA variant")
    match.add_argument(
        "--hyper_lora", required=True, help="the Hyper-LoRA variant's lerobot-train --policy.* args"
    )
    match.add_argument(
        "--mt_lora", required=True, help="MT-LoRA's lerobot-train --policy.* args, without the rank"
    )
    match.add_argument("--out", type=Path, required=True)
    count = commands.add_parser("count")
    count.add_argument("checkpoint", type=Path)
    count.add_argument("--method", required=True)
    count.add_argument("--steps", type=int, required=True)
    count.add_argument(
        "--frozen", action="store_true", help="the checkpoint is the base, evaluated unadapted"
    )
    count.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()

    if args.command == "base-type":
        print(read_base_config(args.base, "BASE")["type"])
    elif args.command == "action-head":
        base_type = args.type or read_base_config(args.base, "BASE")["type"]
        print("[" + ",".join(action_head(base_type)) + "]")
    elif args.command == "matched-rank":
        record = matched_rank(
            args.base, args.matched_to, shlex.split(args.hyper_lora), shlex.split(args.mt_lora)
        )
        write_json(args.out, record)
        print(
            f"MT-LoRA rank {record['mt_lora_rank']}: {record['mt_lora_trainable_parameters']:,} trainable "
            f"parameters; {record['matched_to']}: {record['hyper_lora_trainable_parameters']:,} "
            f"({record['relative_difference']:+.1%})",
            file=sys.stderr,
        )
        print(record["mt_lora_rank"])
    else:
        write_json(args.out, parameter_record(args.checkpoint, args.method, args.steps, args.frozen))


if __name__ == "__main__":
    main()
