"""Named Meta-World v3 task splits, LeRobot's Meta-World task tables, and the resolver of `--env.task` values.

The benchmark splits (MT10, MT50, ML10 and ML45 train/test) come from the installed `metaworld` package's
static env dicts, so they follow whatever that release defines; building the benchmark objects
(`metaworld.MT10()`, ...) would instantiate every environment and is much slower. LeRobot's difficulty groups
(`easy`, `medium`, `hard`, `very_hard`) are the ones `--env.type=metaworld` accepts.
"""

import json

import metaworld.env_dict as mw_env_dict
import metaworld.policies

from lerobot_hyper.errors import ConfigError
from lerobot_hyper.lerobot_compat import lerobot_metaworld_tables_path

# LeRobot's Meta-World tables (task -> instruction, task -> scripted expert, difficulty groups): the
# instructions a dataset recorded here, `--env.type=mw_multitask` and LeRobot's own `--env.type=metaworld` all
# share. Read from LeRobot's file as its Meta-World module reads them, not by importing that module, which
# imports LeRobot's processors: the env's worker processes import this module.
_lerobot_tables = json.loads(lerobot_metaworld_tables_path().read_text())
TASK_DESCRIPTIONS: dict[str, str] = _lerobot_tables["TASK_DESCRIPTIONS"]
TASK_POLICY_MAPPING: dict[str, type] = {
    task: getattr(metaworld.policies, policy)
    for task, policy in _lerobot_tables["TASK_POLICY_MAPPING"].items()
}
DIFFICULTY_TO_TASKS: dict[str, list[str]] = _lerobot_tables["DIFFICULTY_TO_TASKS"]

MT10: list[str] = list(mw_env_dict.MT10_V3)
MT50: list[str] = list(mw_env_dict.MT50_V3)
ML10_TRAIN: list[str] = list(mw_env_dict.ML10_V3["train"])
ML10_TEST: list[str] = list(mw_env_dict.ML10_V3["test"])
ML45_TRAIN: list[str] = list(mw_env_dict.ML45_V3["train"])
ML45_TEST: list[str] = list(mw_env_dict.ML45_V3["test"])

SPLITS: dict[str, list[str]] = {
    "MT10": MT10,
    "MT50": MT50,
    "ML10_train": ML10_TRAIN,
    "ML10_test": ML10_TEST,
    "ML45_train": ML45_TRAIN,
    "ML45_test": ML45_TEST,
    **DIFFICULTY_TO_TASKS,
}

# A task is usable only if LeRobot's env can build it and describe it in language.
VALID_TASKS: list[str] = sorted(TASK_DESCRIPTIONS)


def resolve_tasks(spec: str) -> list[str]:
    """Expand a comma list of task names and/or split names into task names (first occurrence order, no
    repeats).

    Example: `resolve_tasks("ML10_test,reach-v3")` gives the 5 ML10 test tasks followed by `reach-v3`.
    """
    items = [item.strip() for item in spec.split(",") if item.strip()]
    unknown = [item for item in items if item not in SPLITS and item not in TASK_DESCRIPTIONS]
    if not items or unknown:
        raise ConfigError(
            f"--env.task={spec!r} must name Meta-World v3 tasks or splits; unknown: {unknown}. "
            f"Valid splits: {', '.join(SPLITS)}. Valid tasks: {', '.join(VALID_TASKS)}."
        )
    tasks = [task for item in items for task in SPLITS.get(item, [item])]
    invalid = sorted(set(tasks) - set(TASK_DESCRIPTIONS))
    if invalid:
        raise ConfigError(f"--env.task={spec!r}: the split(s) contain tasks LeRobot cannot run: {invalid}.")
    return list(dict.fromkeys(tasks))
