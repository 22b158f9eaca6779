"""LeRobot policy plugins of lerobot_policy_hyper.

LeRobot's CLIs import this package (its distribution name starts with `lerobot_policy_`); importing the
configuration modules registers `--policy.type=detach` and the other policy types.
"""

from .detach import DetachConfig, make_detach_pre_post_processors

__all__ = ["DetachConfig", "make_detach_pre_post_processors"]
