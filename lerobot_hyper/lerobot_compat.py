"""The LeRobot names that moved between the releases this package supports (0.4.4 and 0.7.x), found in one
place.

Each function imports only what it returns, so nothing here imports a simulator until it is asked for.
"""

import importlib
import importlib.metadata
import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
from packaging.version import Version

LEROBOT_VERSION = Version(importlib.metadata.version("lerobot"))
# LeRobot 0.7 moved the simulator modules to `lerobot.sim.integrations`, tracks runs with Trackio instead of
# Weights & Biases, and builds envs from `EnvConfig.sim_settings()`.
LEROBOT_07 = LEROBOT_VERSION >= Version("0.7.0")


def lerobot_metaworld_module() -> ModuleType:
    """LeRobot's Meta-World module (task descriptions, scripted experts, difficulty groups); imports
    Meta-World."""
    name = "lerobot.sim.integrations.metaworld" if LEROBOT_07 else "lerobot.envs.metaworld"
    return importlib.import_module(name)


def lerobot_metaworld_tables_path() -> Path:
    """LeRobot's Meta-World tables (`metaworld_config.json`, beside its Meta-World module, which reads them),
    found without importing LeRobot: a worker process that only simulates would pay about 10 s for LeRobot's
    env and processor stack."""
    package = Path(importlib.util.find_spec("lerobot").origin).parent
    return package / ("sim/integrations" if LEROBOT_07 else "envs") / "metaworld_config.json"


def episode_saving_module() -> ModuleType:
    """The module whose `embed_images` `LeRobotDataset.save_episode` calls (LeRobot 0.7 moved episode writing
    into `lerobot.datasets.dataset_writer`)."""
    name = "lerobot.datasets.dataset_writer" if LEROBOT_07 else "lerobot.datasets.lerobot_dataset"
    return importlib.import_module(name)


def dataset_to_policy_features(features: dict) -> dict:
    if LEROBOT_07:
        from lerobot.utils.feature_utils import dataset_to_policy_features as convert
    else:
        from lerobot.datasets.utils import dataset_to_policy_features as convert
    return convert(features)


def observation_to_batch(vector_env, observation: dict) -> dict:
    """A vector env's observation as the policy-side batch `lerobot-eval` builds from it.

    LeRobot 0.7's vector envs return observations with LeRobot's keys already (`canonical_observations`);
    LeRobot 0.4.4's return the env's own keys (`pixels`, `agent_pos`).
    """
    from lerobot.envs import utils

    if vector_env.metadata.get("canonical_observations", False):
        return utils.prepare_canonical_observation(observation)
    return utils.preprocess_observation(observation)


def episode_success(info: dict, ended: np.ndarray) -> np.ndarray:
    """Which sub-envs succeeded in an episode that ended at this step.

    LeRobot 0.4.4's gymnasium vector envs report it in `info["final_info"]`; LeRobot 0.7's `LocalVectorEnv`
    has no `final_info` and keeps a finished env's `is_success` in `info`.
    """
    if "final_info" in info:
        return np.asarray(info["final_info"]["is_success"], dtype=bool) & ended
    return np.asarray(info.get("is_success", np.zeros_like(ended)), dtype=bool) & ended


def tracking_disabled_flags() -> list[str]:
    """`lerobot-train` flags that turn off experiment tracking: Trackio is on by default on 0.7, Weights &
    Biases is off by default on 0.4.4."""
    return ["--trackio.enable=false"] if LEROBOT_07 else ["--wandb.enable=false"]
