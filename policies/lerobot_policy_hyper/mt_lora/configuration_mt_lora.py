"""Configuration of MT-LoRA, the paper's multi-task LoRA baseline: one peft LoRA shared by all tasks of the
domain.

Same frozen base, target layers and processors as Hyper-LoRA (lerobot_hyper.frozen_base); rank 48 so that its
trainable parameters are comparable with Hyper-LoRA's (paper Appendix 5.3). `lora_alpha` has peft's meaning
(the update is scaled by lora_alpha / lora_rank); the default 48 gives the scale 1 of Hyper-LoRA's default
alpha.
"""

import importlib.util
from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_hyper.errors import ConfigError
from lerobot_hyper.extras import MissingExtraError, install_command
from lerobot_hyper.frozen_base import FrozenBaseConfig


@PreTrainedConfig.register_subclass("mt_lora")
@dataclass
class MtLoraConfig(FrozenBaseConfig):
    lora_rank: int = 48
    lora_alpha: float = 48.0
    lora_dropout: float = 0.0

    def __post_init__(self):
        if importlib.util.find_spec("peft") is None:
            # Here rather than at the policy's import, whose error LeRobot replaces with "not available".
            raise MissingExtraError(
                f"--policy.type=mt_lora needs peft, which is not installed: {install_command('peft')}",
                name="peft",
            )
        super().__post_init__()
        if self.lora_rank < 1:
            raise ConfigError(f"lora_rank={self.lora_rank} must be >= 1.")
        if not 0.0 <= self.lora_dropout < 1.0:
            raise ConfigError(f"lora_dropout={self.lora_dropout} must be in [0, 1).")
