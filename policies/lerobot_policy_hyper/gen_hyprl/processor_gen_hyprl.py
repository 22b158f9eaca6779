"""Pre/post-processing of Gen-HypRL: LeRobot's four standard steps, all with identity normalisation.

Decoded zoo policies standardise their own inputs with statistics stored in the zoo (their fixed
architecture), and output actions in the env's units, so the normaliser steps only keep the pipeline shape
LeRobot's CLIs expect. The instruction rides through in `task`.
"""

from typing import Any

from lerobot_hyper.processors import PostProcessor, PreProcessor, make_standard_pre_post_processors

from .configuration_gen_hyprl import GenHypRLConfig


def make_gen_hyprl_pre_post_processors(
    config: GenHypRLConfig, dataset_stats: dict[str, dict[str, Any]] | None = None, dataset_meta=None
) -> tuple[PreProcessor, PostProcessor]:
    return make_standard_pre_post_processors(config, dataset_stats)
