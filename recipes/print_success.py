"""Print the success rates that lerobot-eval wrote to eval_info.json, per task and overall.

python recipes/print_success.py outputs/eval/eval_info.json
"""

import sys

from lerobot_hyper.eval_results import overall_success_rate, read_eval_info


def main(path: str) -> None:
    tasks = read_eval_info(path)
    for task in tasks:
        print(
            f"{task.group:<28} success {task.success_rate:5.1f}% "
            f"({sum(task.successes)}/{len(task.successes)})"
        )
    episodes = sum(len(task.successes) for task in tasks)
    print(
        f"overall success rate: {overall_success_rate(tasks):.1f}% over {episodes} episodes (lerobot-eval, "
        f"{path})"
    )


if __name__ == "__main__":
    main(sys.argv[1])
