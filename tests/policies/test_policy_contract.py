"""The contract every policy type of this package keeps with LeRobot, checked the same way for each (after
LeRobot's tests/policies/test_policies.py): config defaults, save/load identity at atol=0, processors that
round-trip, a batch that forward leaves as it was, select_action after reset, and strict loading.

Each case is a tiny policy on the tiny LeRobotDataset, its trainable weights moved off their initial values
(zero-initialised adapter heads would otherwise hide what a checkpoint loses), saved once as `lerobot-train`
saves `pretrained_model/`. What the policy was built from (a base checkpoint, a policy zoo) is deleted after
saving: a checkpoint loads and acts from its own directory.
"""

import copy
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch
from conftest import SMALL_DETACH_OVERRIDES, SMALL_GEN_HYPRL_OVERRIDES
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import get_policy_class, make_policy, make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lora_bases import MIXED_FRAMES, save_base_checkpoint, tiny_act_config, tiny_detach_config
from safetensors.torch import load_file, save_file

from lerobot_hyper.checkpoints import CheckpointMismatchError
from lerobot_policy_hyper.detach.configuration_detach import DetachConfig
from lerobot_policy_hyper.gen_hyprl import GenHypRLConfig
from lerobot_policy_hyper.hyper_lora.configuration_hyper_lora import HyperLoraConfig
from lerobot_policy_hyper.mt_lora.configuration_mt_lora import MtLoraConfig

REPO_ID = "local/tiny"
CASES = ["detach", "detach_monolithic", "hyper_lora_act", "hyper_lora_detach", "mt_lora_act", "gen_hyprl"]


@dataclass
class Case:
    policy: PreTrainedPolicy
    saved: Path  # the policy's pretrained_model directory
    raw_batch: dict  # dataset frames of both instructions, as the dataloader gives them
    batch: dict  # raw_batch through the policy's preprocessor
    preprocessor: object
    postprocessor: object
    required: dict  # the config fields a user must pass (all others at their defaults)


def build_zoo(dataset_root: Path, root: Path) -> Path:
    """A behaviour-cloning zoo of the tiny dataset: 2 tasks x 2 checkpoints of a 52-16-16-4 MLP."""
    from lerobot_hyper_envs.zoo.build import main as zoo_main

    argv = [
        "lerobot-hyper-zoo",
        "--source=bc",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={dataset_root}",
        f"--output_dir={root}",
        "--steps=40",
        "--save_from_step=20",
        "--save_every=20",
        "--seeds_per_task=1",
        "--hidden_dim=16",
        "--image_size=4",
        "--optimizer.lr=3e-3",
    ]
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", argv)
        zoo_main()
    return root


def make_config(case: str, inputs: Path, dataset_root: Path) -> tuple[PreTrainedConfig, dict]:
    """The case's tiny config and its required fields; writes what it is built from (base, zoo) under
    `inputs`."""
    if case in ("detach", "detach_monolithic"):
        hypernetwork = {"hypernetwork": "monolithic"} if case == "detach_monolithic" else {}
        return DetachConfig(**SMALL_DETACH_OVERRIDES, **hypernetwork, push_to_hub=False), {}
    if case == "gen_hyprl":
        required = {"zoo_path": str(build_zoo(dataset_root, inputs / "zoo"))}
        # The hyplatent stage acts without HypFormer; pairing=task: this zoo has no rollouts of its own.
        config = GenHypRLConfig(
            **required,
            **SMALL_GEN_HYPRL_OVERRIDES,
            stage="hyplatent",
            use_hypformer=False,
            pairing="task",
            device="cpu",
            push_to_hub=False,
        )
        return config, required
    adapter, base = case.rsplit("_", 1)
    base_config = {"act": tiny_act_config, "detach": tiny_detach_config}[base]()
    required = {"base_policy_path": str(save_base_checkpoint(base_config, dataset_root, inputs / base))}
    if adapter == "hyper_lora":
        return HyperLoraConfig(**required, text_encoder="minilm", device="cpu", push_to_hub=False), required
    return MtLoraConfig(**required, device="cpu", push_to_hub=False), required


def perturb_trainable(policy: PreTrainedPolicy) -> None:
    torch.manual_seed(1)
    with torch.no_grad():
        for parameter in policy.parameters():
            if parameter.requires_grad:
                parameter.add_(0.05 * torch.randn_like(parameter))


@pytest.fixture(scope="module", params=CASES)
def case(request, tiny_dataset_root, tmp_path_factory) -> Case:
    torch.set_num_threads(1)  # tiny networks on shared cores
    work = tmp_path_factory.mktemp(request.param)
    config, required = make_config(request.param, work / "inputs", tiny_dataset_root)
    dataset = LeRobotDataset(REPO_ID, root=tiny_dataset_root)
    torch.manual_seed(0)
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    frames = LeRobotDataset(
        REPO_ID, root=tiny_dataset_root, delta_timestamps=resolve_delta_timestamps(config, dataset.meta)
    )
    raw_batch = torch.utils.data.default_collate([frames[i] for i in MIXED_FRAMES])
    batch = preprocessor(copy.deepcopy(raw_batch))
    if request.param == "gen_hyprl":
        policy.forward(batch)  # the hyplatent stage fixes the seen tasks' conditions: from here it acts
    perturb_trainable(policy)
    saved = work / "pretrained_model"
    for part in (policy, preprocessor, postprocessor):
        part.save_pretrained(saved)
    if required:  # the saved config names `inputs`, deleted; the defaults test builds from a copy
        shutil.copytree(work / "inputs", work / "copy_of_inputs")
        required = {
            field: value.replace(str(work / "inputs"), str(work / "copy_of_inputs"))
            for field, value in required.items()
        }
        shutil.rmtree(work / "inputs")
    policy.eval()
    return Case(policy, saved, raw_batch, batch, preprocessor, postprocessor, required)


def load(case: Case) -> PreTrainedPolicy:
    """The saved checkpoint as lerobot-eval loads it: the config from config.json, then the weights."""
    config = PreTrainedConfig.from_pretrained(case.saved)
    config.pretrained_path = case.saved
    return get_policy_class(config.type).from_pretrained(case.saved, config=config).eval()


def assert_same_values(actual, expected, where: str = "batch") -> None:
    """Deep comparison: equal keys, bit-identical tensors (values, dtype, shape), equal strings and lists."""
    if isinstance(expected, dict):
        assert actual.keys() == expected.keys(), f"{where}: keys {sorted(actual)} != {sorted(expected)}"
        for key in expected:
            assert_same_values(actual[key], expected[key], f"{where}[{key!r}]")
    elif isinstance(expected, torch.Tensor):
        assert isinstance(actual, torch.Tensor) and actual.dtype == expected.dtype, where
        assert torch.equal(actual, expected), f"{where}: tensor values differ"
    elif isinstance(expected, list | tuple):
        assert len(actual) == len(expected), where
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            assert_same_values(a, e, f"{where}[{i}]")
    else:
        assert actual == expected, f"{where}: {actual!r} != {expected!r}"


def acting_policy(policy: PreTrainedPolicy) -> PreTrainedPolicy:
    """Whose chunks select_action serves: the policy's own, or its frozen base's (hyper_lora, mt_lora)."""
    return getattr(policy, "base", policy)


def test_config_defaults_construct_and_validate(case):
    config_class = type(case.policy.config)
    name = case.policy.config.type
    assert PreTrainedConfig.get_choice_class(name) is config_class
    assert get_policy_class(name) is type(case.policy)
    config = config_class(**case.required)  # every other field at its default
    config.input_features = dict(case.policy.config.input_features)
    config.output_features = dict(case.policy.config.output_features)
    config.validate_features()
    assert config.get_optimizer_preset().build([torch.nn.Parameter(torch.zeros(2))]) is not None
    # The tiny config of the checkpoint reads back field for field.
    assert PreTrainedConfig.from_pretrained(case.saved) == case.policy.config


def test_save_load_gives_identical_weights_and_actions(case):
    loaded = load(case)
    expected, actual = case.policy.state_dict(), loaded.state_dict()
    assert actual.keys() == expected.keys()
    for key, tensor in expected.items():
        assert torch.equal(actual[key], tensor), f"{key} differs after save/load"
    case.policy.reset()
    loaded.reset()
    chunk = case.policy.predict_action_chunk(copy.deepcopy(case.batch))
    assert torch.isfinite(chunk).all()
    assert torch.equal(loaded.predict_action_chunk(copy.deepcopy(case.batch)), chunk)


def test_saved_processors_give_identical_outputs(case):
    preprocessor, postprocessor = make_pre_post_processors(
        case.policy.config,
        pretrained_path=str(case.saved),
        preprocessor_overrides={"device_processor": {"device": "cpu"}},
    )
    expected = case.preprocessor(copy.deepcopy(case.raw_batch))
    assert_same_values(preprocessor(copy.deepcopy(case.raw_batch)), expected)
    if (
        case.policy.config.type != "gen_hyprl"
    ):  # gen_hyprl's normalisers are identities (zoo policies standardise)
        state = "observation.state"
        assert not torch.equal(expected[state], case.raw_batch[state]), (
            "no statistics for the round trip to lose"
        )
    action = case.policy.predict_action_chunk(copy.deepcopy(case.batch))[:, 0]
    assert torch.equal(postprocessor(action.clone()), case.postprocessor(action.clone()))


def test_forward_leaves_the_batch_unchanged(case):
    batch = copy.deepcopy(case.batch)
    case.policy.train()
    try:
        loss, _ = case.policy.forward(batch)
    finally:
        case.policy.eval()
    assert torch.isfinite(loss)
    assert_same_values(batch, case.batch)
    case.policy.predict_action_chunk(batch)
    assert_same_values(batch, case.batch)


def test_select_action_after_reset_serves_the_chunk_of_a_fresh_policy(case):
    fresh = load(case)
    expected_chunk = fresh.predict_action_chunk(copy.deepcopy(case.batch))
    fresh.reset()
    steps = getattr(acting_policy(case.policy).config, "n_action_steps", 1)
    assert expected_chunk.shape[1] >= steps
    case.policy.reset()
    case.policy.select_action(copy.deepcopy(case.batch))  # a half-served chunk that reset() must drop
    case.policy.reset()
    for step in range(steps):
        first = case.policy.select_action(copy.deepcopy(case.batch))
        assert torch.equal(first, fresh.select_action(copy.deepcopy(case.batch))), f"step {step}"
        assert torch.equal(first, expected_chunk[:, step]), f"step {step} is not the chunk's action {step}"
    queue = getattr(acting_policy(case.policy), "_action_queue", None)
    if queue is not None:  # chunked policies serve n_action_steps actions per chunk, then predict anew
        assert len(queue) == 0


@pytest.mark.parametrize("damage", ["missing", "reshaped"])
def test_a_checkpoint_with_a_missing_or_reshaped_tensor_is_refused_naming_it(case, damage, tmp_path):
    damaged = tmp_path / "damaged"
    shutil.copytree(case.saved, damaged)
    weights = load_file(damaged / "model.safetensors")
    trainable = {name for name, p in case.policy.named_parameters() if p.requires_grad}
    key = sorted(trainable & weights.keys())[0]
    if damage == "missing":
        del weights[key]
    else:
        weights[key] = torch.zeros(weights[key].shape[0] + 1, *weights[key].shape[1:])
    save_file(weights, damaged / "model.safetensors")
    config = PreTrainedConfig.from_pretrained(damaged)
    with pytest.raises(CheckpointMismatchError, match=f"Cannot load .*'{key}'") as refused:
        get_policy_class(config.type).from_pretrained(damaged, config=config)
    assert ("missing" if damage == "missing" else "another shape") in str(refused.value)
