"""Mean +- std over seeds of lerobot-eval's success rate per method, on the target training tasks and the held-out
tasks, from the eval_info.json files that recipes/hyper_lora_domain_adaptation.sh writes; also per task, and each
method's trainable parameters counted on its first trained checkpoint (<OUT>/train/<method>/seed*/...).

    python recipes/hyper_lora_results.py <OUT>/eval pretrained mt_lora hyper_lora_mlp hyper_lora_tf hyper_lora_tf_dropout
"""

import contextlib
import json
import statistics
import sys
from pathlib import Path

SPLITS = ("train_tasks", "heldout_tasks")


def trainable_parameters(train_dir: Path, method: str) -> str:
    if method == "pretrained":
        return "0 (frozen)"
    checkpoints = sorted(train_dir.glob(f"{method}/seed*/checkpoints/last/pretrained_model"))
    if not checkpoints:
        return "not trained"
    import lerobot_policy_hyper  # noqa: F401  registers the adapter policy types
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class

    from lerobot_hyper.frozen_base import count_parameters

    config = PreTrainedConfig.from_pretrained(checkpoints[0], cli_overrides=["--device=cpu"])
    with contextlib.redirect_stdout(sys.stderr):  # LeRobot's loader prints a line; stdout is the table
        policy = get_policy_class(config.type).from_pretrained(checkpoints[0], config=config)
    return f"{count_parameters(policy):,}"


def cell(rates: list[float]) -> str:
    if not rates:
        return "not evaluated"
    spread = statistics.stdev(rates) if len(rates) > 1 else 0.0
    return f"{statistics.mean(rates):.1f} +- {spread:.1f} ({len(rates)} seed{'s' if len(rates) > 1 else ''})"


def main() -> None:
    eval_dir, methods = Path(sys.argv[1]), sys.argv[2:]
    print("| method | trainable parameters | target training tasks (%) | held-out tasks, zero-shot (%) |\n|---|---|---|---|")
    per_task = {}
    for method in methods:
        cells = []
        for split in SPLITS:
            infos = [json.loads(p.read_text()) for p in sorted(eval_dir.glob(f"{method}/seed*/{split}/eval_info.json"))]
            cells.append(cell([info["overall"]["pc_success"] for info in infos]))
            for info in infos:
                for task in info["per_task"]:
                    successes = per_task.setdefault((method, task["task_group"]), [0, 0])
                    successes[0] += sum(task["metrics"]["successes"])
                    successes[1] += len(task["metrics"]["successes"])
        print(f"| {method} | {trainable_parameters(eval_dir.parent / 'train', method)} | {cells[0]} | {cells[1]} |")
    print("\nsuccesses per task, all evaluated seeds together:")
    for (method, task), (succeeded, episodes) in per_task.items():
        print(f"  {method:<24} {task:<26} {succeeded}/{episodes}")
    print(f"(success rates from lerobot-eval, {eval_dir})")


if __name__ == "__main__":
    main()
