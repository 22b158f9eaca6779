"""Pre/post-processing of mt_lora: the base policy's own saved pipelines, with the normalisation stats the
base was trained with (a new domain's data is normalised as the base expects it); only the device follows this
config. The pipelines are saved with every mt_lora checkpoint, which then no longer needs the base checkpoint.
"""

from typing import Any

from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from lerobot_hyper.frozen_base import base_processors

from .configuration_mt_lora import MtLoraConfig


def make_mt_lora_pre_post_processors(
    config: MtLoraConfig, dataset_stats: dict[str, dict[str, Any]] | None = None, dataset_meta=None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return base_processors(config)
