"""What `lerobot-eval` wrote to `eval_info.json`, read once for every results printer, plot and recipe.

Both LeRobot 0.4 and 0.7 write `{"per_task": [{"task_group", "task_id", "metrics": {"successes": [...],
"sum_rewards": [...], ...}}], "per_group": ..., "overall": ...}`; the per-episode lists are the raw results
every summary here is computed from, so a table never depends on which aggregate a LeRobot version adds.
"""

import json
import re
import statistics
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class TaskOutcome:
    """One task's episodes: `group` is its `--env.task` item (a task or split name), `task_id` its index
    there."""

    group: str
    task_id: int
    successes: tuple[bool, ...]
    sum_rewards: tuple[float, ...]

    @property
    def success_rate(self) -> float:
        """Percent of episodes that succeeded."""
        return 100.0 * sum(self.successes) / len(self.successes)

    @property
    def mean_return(self) -> float:
        return statistics.mean(self.sum_rewards)


def read_eval_info(path: str | Path) -> list[TaskOutcome]:
    """The tasks of one `eval_info.json`, in lerobot-eval's order; a clear error for a file of another
    kind."""
    path = Path(path)
    try:
        info = json.loads(path.read_text())
        return [
            TaskOutcome(
                group=str(row["task_group"]),
                task_id=int(row["task_id"]),
                successes=tuple(bool(s) for s in row["metrics"]["successes"]),
                sum_rewards=tuple(float(r) for r in row["metrics"]["sum_rewards"]),
            )
            for row in info["per_task"]
        ]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(
            f"{path} is not an eval_info.json written by lerobot-eval (expected per_task rows with "
            "per-episode "
            f"metrics): {type(err).__name__}: {err}"
        ) from err


def overall_success_rate(tasks: list[TaskOutcome]) -> float:
    """Percent of all episodes that succeeded (lerobot-eval's `overall.pc_success`)."""
    episodes = [s for task in tasks for s in task.successes]
    return 100.0 * sum(episodes) / len(episodes)


def mean_and_std(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for one value): the spread over seeds every table reports."""
    return statistics.mean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def seed_results(method_dir: Path, split: str | None = None) -> dict[str, list[TaskOutcome]]:
    """`<method_dir>/seed<k>/eval_info.json` of every seed (with `split`:
    `<method_dir>/seed<k>/<split>/eval_info.json`, one evaluation of several per seed), keyed by the seed
    folder's name, in seed order.
    """
    pattern = f"seed*/{split}/eval_info.json" if split else "seed*/eval_info.json"
    seed_dirs = {path.parents[1] if split else path.parent: path for path in method_dir.glob(pattern)}
    order = sorted(seed_dirs, key=lambda d: int(d.name.removeprefix("seed")))
    return {seed_dir.name: read_eval_info(seed_dirs[seed_dir]) for seed_dir in order}


def learning_curve_results(seed_dir: Path) -> dict[int, list[TaskOutcome]]:
    """The evaluations of one run's intermediate checkpoints,
    `<seed_dir>/learning_curve/step<N>/eval_info.json`, keyed by training step, in step order."""
    paths = {
        int(path.parent.name.removeprefix("step")): path
        for path in seed_dir.glob("learning_curve/step*/eval_info.json")
    }
    return {step: read_eval_info(paths[step]) for step in sorted(paths)}


def page_table_block(results: str) -> re.Pattern:
    """A docs page's table of the results folder `results` (as the page's marker writes it): the lines between
    `<!-- table: <results> -->` and `<!-- end table -->`, which the printers rewrite with --page."""
    return re.compile(rf"(<!-- table: {re.escape(results)} -->)\n(.*?)\n?(<!-- end table -->)", re.S)


def update_page_table(page: Path, results: Path, table: str) -> None:
    """Replace the page's table of `results` with `table`."""
    if not page.is_file():
        raise ValueError(
            f"--page={page}: no such file (expected a docs page with a table block of {results.as_posix()})."
        )
    text = page.read_text()
    block = page_table_block(results.as_posix())
    if not block.search(text):
        raise ValueError(
            f"--page={page} has no '<!-- table: {results.as_posix()} -->' ... '<!-- end table -->' block."
        )
    page.write_text(block.sub(lambda match: f"{match.group(1)}\n{table}\n{match.group(3)}", text))
