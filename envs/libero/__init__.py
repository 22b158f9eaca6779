"""LIBERO support: LeRobot's own `--env.type=libero` made to run offline with the PyPI asset wheels (`config`), and
demo converters into LeRobotDatasets with the Hub's `lerobot/libero` schema (`schema`, `replay`, `convert`).

Importing this package (`lerobot_policy_hyper` does, so LeRobot's CLIs do) points hf-libero at the config the set-up
wrote; see `config.activate`.
"""

from .config import activate

activate()
