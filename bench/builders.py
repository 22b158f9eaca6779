"""Every policy the benchmarks compare, built in-process for the same Meta-World features (no zoo, no Hub).

The features are those of LeRobot's `--env.type=metaworld` and of `lerobot-hyper-record`: one RGB camera at
`image_size` and the 4-d state, a 4-d action. Baselines are LeRobot's own ACT and Diffusion Policy at their
default sizes (no pretrained backbone, since nothing downloads); hyper_lora adapts a default-size ACT with
these features.
"""

import tempfile
from pathlib import Path

import torch
from common import metaworld_features
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

from lerobot_policy_hyper.detach.configuration_detach import DetachConfig
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy
from lerobot_policy_hyper.gen_hyprl.configuration_gen_hyprl import GenHypRLConfig
from lerobot_policy_hyper.gen_hyprl.modeling_gen_hyprl import GenHypRLPolicy
from lerobot_policy_hyper.gen_hyprl.zoo.format import ZooArchitecture
from lerobot_policy_hyper.hyper_lora.configuration_hyper_lora import HyperLoraConfig
from lerobot_policy_hyper.hyper_lora.modeling_hyper_lora import HyperLoraPolicy

TEXT_ENCODER = "minilm"  # offline; the T5 default would need the Hub
# lerobot-hyper-zoo's default Meta-World architecture: the camera at 8x8 plus the state, 2 x 128 ReLU layers.
ZOO_IMAGE_SIZE, ZOO_HIDDEN, ZOO_LAYERS = 8, 128, 2


def _common(image_size: int) -> dict:
    inputs, outputs = metaworld_features(image_size)
    return {"input_features": inputs, "output_features": outputs, "device": "cpu"}


def detach(image_size: int, chunk_size: int, n_action_steps: int = 1, **overrides) -> DetachPolicy:
    return DetachPolicy(
        DetachConfig(
            text_encoder=TEXT_ENCODER,
            image_size=image_size,
            chunk_size=chunk_size,
            n_action_steps=n_action_steps,
            **_common(image_size),
            **overrides,
        )
    )


def act_config(image_size: int, chunk_size: int, n_action_steps: int = 1) -> ACTConfig:
    return ACTConfig(
        pretrained_backbone_weights=None,
        chunk_size=chunk_size,
        n_action_steps=n_action_steps,
        **_common(image_size),
    )


def act(image_size: int, chunk_size: int, n_action_steps: int = 1) -> ACTPolicy:
    return ACTPolicy(act_config(image_size, chunk_size, n_action_steps))


def diffusion(image_size: int) -> DiffusionPolicy:
    return DiffusionPolicy(
        DiffusionConfig(
            pretrained_backbone_weights=None,
            crop_shape=None,
            n_action_steps=1,
            horizon=16,
            **_common(image_size),
        )
    )


def hyper_lora(image_size: int, chunk_size: int, n_action_steps: int = 1) -> HyperLoraPolicy:
    """Hyper-LoRA on a freshly initialised default-size ACT, saved as the checkpoint it loads its base
    from."""
    with tempfile.TemporaryDirectory() as directory:
        act(image_size, chunk_size, n_action_steps).save_pretrained(Path(directory))
        return HyperLoraPolicy(
            HyperLoraConfig(base_policy_path=directory, text_encoder=TEXT_ENCODER, device="cpu")
        )


def gen_hyprl(image_size: int, instructions: list[str]) -> GenHypRLPolicy:
    """Gen-HypRL at the paper's sizes, as after its hyplatent stage (it acts from its generator; no zoo is
    read: the architecture is given and the seen tasks' conditions are the stored buffer). Speed does not
    depend on the trained values, only on the sizes."""
    architecture = ZooArchitecture(
        dims=(3 * ZOO_IMAGE_SIZE**2 + 4, *[ZOO_HIDDEN] * ZOO_LAYERS, 4),
        state_keys=("observation.state",),
        image_key="observation.image",
        image_size=ZOO_IMAGE_SIZE,
    )
    config = GenHypRLConfig(
        stage="hyplatent",
        zoo_architecture=architecture,
        seen_instructions=list(instructions),
        use_hypformer=False,
        **_common(image_size),
    )
    return GenHypRLPolicy(config)


def stateless_select(policy: torch.nn.Module, batch: dict):
    """select_action as at an episode's first step: reset() empties the queues, so each call runs
    inference."""

    def call():
        policy.reset()
        with torch.inference_mode():
            return policy.select_action(batch)

    return call
