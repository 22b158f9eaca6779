"""LeRobot policy plugins of lerobot_policy_hyper.

LeRobot's CLIs import this package (its distribution name starts with `lerobot_policy_`); importing the
configuration modules registers `--policy.type=detach` and the other policy types.
"""

import lerobot_hyper_envs.cheetah_vel  # noqa: F401  registers --env.type=cheetah_vel for LeRobot's CLIs
import lerobot_hyper_envs.libero  # noqa: F401  points --env.type=libero at the set-up's LIBERO config and assets
import lerobot_hyper_envs.maniskill  # noqa: F401  registers --env.type=maniskill3

from .detach import DetachConfig, make_detach_pre_post_processors
from .gen_hyprl import GenHypRLConfig, make_gen_hyprl_pre_post_processors

__all__ = ["DetachConfig", "GenHypRLConfig", "make_detach_pre_post_processors", "make_gen_hyprl_pre_post_processors"]
