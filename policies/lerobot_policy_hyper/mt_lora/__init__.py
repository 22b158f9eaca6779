"""MT-LoRA: one peft LoRA shared by all tasks, on a frozen pretrained LeRobot policy (Hyper-LoRA's
baseline)."""

from .configuration_mt_lora import MtLoraConfig
from .processor_mt_lora import make_mt_lora_pre_post_processors

__all__ = ["MtLoraConfig", "make_mt_lora_pre_post_processors"]
