"""LeRobot policy plugins of lerobot_policy_hyper.

LeRobot's CLIs import this package (its distribution name starts with `lerobot_policy_`); importing the
configuration modules registers `--policy.type=detach` and the other policy types.
"""

import lerobot_hyper_envs.cheetah_vel  # noqa: F401  registers --env.type=cheetah_vel for LeRobot's CLIs
import lerobot_hyper_envs.libero  # noqa: F401  points --env.type=libero at the set-up's LIBERO config and assets
import lerobot_hyper_envs.maniskill  # noqa: F401  registers --env.type=maniskill3
import lerobot_hyper_envs.metaworld.configuration  # noqa: F401  registers --env.type=mw_multitask

from .detach import DetachConfig, make_detach_pre_post_processors
from .gen_hyprl import GenHypRLConfig, make_gen_hyprl_pre_post_processors
from .hyper_lora import HyperLoraConfig, make_hyper_lora_pre_post_processors  # noqa: F401
from .mt_lora import MtLoraConfig, make_mt_lora_pre_post_processors  # noqa: F401

__all__ = ["DetachConfig", "GenHypRLConfig", "make_detach_pre_post_processors", "make_gen_hyprl_pre_post_processors"]
