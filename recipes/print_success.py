"""Print the success rates that lerobot-eval wrote to eval_info.json, per task and overall."""

import json
import sys


def main(path: str) -> None:
    info = json.load(open(path))
    for row in info["per_task"]:
        metrics = row["metrics"]
        successes = metrics["successes"]
        print(f"{row['task_group']:<28} success {100 * sum(successes) / len(successes):5.1f}% ({sum(successes)}/{len(successes)})")
    overall = info["overall"]
    print(f"overall success rate: {overall['pc_success']:.1f}% over {overall['n_episodes']} episodes "
          f"(lerobot-eval, {path})")


if __name__ == "__main__":
    main(sys.argv[1])
