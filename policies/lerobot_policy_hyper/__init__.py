"""LeRobot policy plugins of lerobot_policy_hyper.

LeRobot's CLIs import this package (its distribution name starts with `lerobot_policy_`); importing the
configuration modules registers `--policy.type=detach`, `hyper_lora`, `mt_lora` and `gen_hyprl`. Nothing here
imports a simulator, peft, stable-baselines3 or matplotlib, or changes LeRobot: a policy whose extra is
missing fails when it is built, naming the extra.

This is also the only module of the distribution LeRobot imports (LeRobot 0.4.4 discovers no env plugins), so
it calls the env plugins' entry point, `lerobot_hyper_envs.register_env_types()`, which registers `--env.type=
mw_multitask`, `cheetah_vel` and `maniskill3` from their config modules alone.
"""

import lerobot_hyper_envs

from .detach import DetachConfig, make_detach_pre_post_processors
from .gen_hyprl import GenHypRLConfig, make_gen_hyprl_pre_post_processors
from .hyper_lora import HyperLoraConfig, make_hyper_lora_pre_post_processors
from .mt_lora import MtLoraConfig, make_mt_lora_pre_post_processors

lerobot_hyper_envs.register_env_types()

__all__ = [
    "DetachConfig",
    "GenHypRLConfig",
    "HyperLoraConfig",
    "MtLoraConfig",
    "make_detach_pre_post_processors",
    "make_gen_hyprl_pre_post_processors",
    "make_hyper_lora_pre_post_processors",
    "make_mt_lora_pre_post_processors",
]
