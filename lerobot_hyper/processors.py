"""LeRobot's four standard processor steps, shared by every policy of this package.

Pre: rename -> add batch dim -> device -> normalise; post: unnormalise -> cpu. The step names are the ones
lerobot-train and lerobot-eval override from the CLI, so every policy keeps exactly these steps.
"""

from typing import Any

from lerobot.configs.policies import PreTrainedConfig
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RenameObservationsProcessorStep,
    UnnormalizerProcessorStep,
)
from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
from lerobot.utils.constants import POLICY_POSTPROCESSOR_DEFAULT_NAME, POLICY_PREPROCESSOR_DEFAULT_NAME

PreProcessor = PolicyProcessorPipeline[dict[str, Any], dict[str, Any]]
PostProcessor = PolicyProcessorPipeline[PolicyAction, PolicyAction]


def make_standard_pre_post_processors(
    config: PreTrainedConfig, dataset_stats: dict[str, dict[str, Any]] | None = None
) -> tuple[PreProcessor, PostProcessor]:
    features = {**config.input_features, **config.output_features}
    input_steps = [
        RenameObservationsProcessorStep(rename_map={}),
        AddBatchDimensionProcessorStep(),
        DeviceProcessorStep(device=config.device),
        NormalizerProcessorStep(
            features=features, norm_map=config.normalization_mapping, stats=dataset_stats
        ),
    ]
    output_steps = [
        UnnormalizerProcessorStep(
            features=config.output_features, norm_map=config.normalization_mapping, stats=dataset_stats
        ),
        DeviceProcessorStep(device="cpu"),
    ]
    return (
        PreProcessor(steps=input_steps, name=POLICY_PREPROCESSOR_DEFAULT_NAME),
        PostProcessor(
            steps=output_steps,
            name=POLICY_POSTPROCESSOR_DEFAULT_NAME,
            to_transition=policy_action_to_transition,
            to_output=transition_to_policy_action,
        ),
    )
