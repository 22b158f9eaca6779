"""Plot the success rate of every task in a `lerobot-eval` `eval_info.json` of Meta-World tasks.

Works for `--env.type=mw_multitask` and LeRobot's `--env.type=metaworld`: both name each `per_task` entry by
its group (an item of `--env.task`: a split or a task) and its index in that group, which this resolves to the
task. Prints the table it plots.

Example:
    lerobot-hyper-plot-success --eval_info=outputs/eval/eval_info.json   # writes
    outputs/eval/success_per_task.png
"""

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on the machines this runs on
import matplotlib.pyplot as plt
from lerobot.configs import parser

from lerobot_hyper.errors import ConfigPathError
from lerobot_hyper.eval_results import TaskOutcome, overall_success_rate, read_eval_info
from lerobot_hyper_envs.metaworld.splits import resolve_tasks


@dataclass
class PlotSuccessConfig:
    # The eval_info.json written by lerobot-eval (or by lerobot-train's evaluation).
    eval_info: Path
    # PNG to write; default: success_per_task.png next to eval_info.
    output: Path | None = None

    def __post_init__(self):
        self.eval_info = Path(self.eval_info)
        if not self.eval_info.is_file():
            raise ConfigPathError(
                f"--eval_info={self.eval_info} is not a file: expected the eval_info.json that "
                "lerobot-eval writes into its --output_dir."
            )
        if self.output is None:
            self.output = self.eval_info.with_name("success_per_task.png")


def task_name(outcome: TaskOutcome) -> str:
    """The Meta-World task behind a `per_task` entry: index `task_id` of its group (a split or a task)."""
    return resolve_tasks(outcome.group)[outcome.task_id]


def group_success(outcomes: list[TaskOutcome]) -> dict[str, float]:
    groups = dict.fromkeys(o.group for o in outcomes)
    return {g: overall_success_rate([o for o in outcomes if o.group == g]) for g in groups}


def plot_success(outcomes: list[TaskOutcome], output: Path) -> None:
    groups = group_success(outcomes)
    colors = {group: plt.cm.tab10(i % 10) for i, group in enumerate(groups)}
    tasks = [task_name(o) for o in outcomes]
    labels = [
        task if task == o.group else f"{task} ({o.group})" for task, o in zip(tasks, outcomes, strict=True)
    ]
    figure, axes = plt.subplots(figsize=(8, 1.5 + 0.3 * len(outcomes)))
    axes.barh(
        range(len(outcomes)), [o.success_rate for o in outcomes], color=[colors[o.group] for o in outcomes]
    )
    axes.set_yticks(range(len(outcomes)), labels)
    axes.invert_yaxis()  # first task on top
    axes.set_xlim(0, 100)
    axes.set_xlabel("success (%)")
    if len(groups) > 1 and any(task != o.group for task, o in zip(tasks, outcomes, strict=True)):
        handles = [plt.Rectangle((0, 0), 1, 1, color=colors[g]) for g in groups]
        axes.legend(
            handles,
            [f"{g}: {rate:.0f}%" for g, rate in groups.items()],
            loc="upper left",
            bbox_to_anchor=(1.01, 1),
        )
    episodes = sum(len(o.successes) for o in outcomes)
    axes.set_title(f"Success per task: {overall_success_rate(outcomes):.1f}% overall, {episodes} episodes")
    figure.tight_layout()
    figure.savefig(output, dpi=120)
    plt.close(figure)


@parser.wrap()
def plot(cfg: PlotSuccessConfig) -> list[TaskOutcome]:
    outcomes = read_eval_info(cfg.eval_info)
    tasks = [task_name(o) for o in outcomes]
    group_width = max(len("group"), *(len(o.group) for o in outcomes))
    task_width = max(len("task"), *(len(t) for t in tasks))
    print(f"{'group':<{group_width}} {'task':<{task_width}} {'success %':>9} {'episodes':>8}")
    for task, o in zip(tasks, outcomes, strict=True):
        print(f"{o.group:<{group_width}} {task:<{task_width}} {o.success_rate:>9.1f} {len(o.successes):>8}")
    for group, rate in group_success(outcomes).items():
        episodes = sum(len(o.successes) for o in outcomes if o.group == group)
        print(f"group {group}: {rate:.1f}% of {episodes} episodes")
    episodes = sum(len(o.successes) for o in outcomes)
    print(f"overall: {overall_success_rate(outcomes):.1f}% of {episodes} episodes")
    plot_success(outcomes, cfg.output)
    print(f"wrote {cfg.output}")
    return outcomes


def main():
    plot()


if __name__ == "__main__":
    main()
