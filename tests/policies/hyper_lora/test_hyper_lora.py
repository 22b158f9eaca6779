"""Hyper-LoRA on real LeRobot base policies (ACT, DeTaCH) built on a real tiny LeRobotDataset, through the
real CLIs.

Measured trainable parameter counts are printed (run with -s); at the paper's scale they are compared with
MT-LoRA's in tests/policies/mt_lora/test_mt_lora.py.
"""

import json
import re
import shutil

import pytest
import torch
from lerobot.policies.factory import get_policy_class
from lora_bases import (
    METAWORLD_TASK,
    mixed_batch,
    run_cli,
    save_base_checkpoint,
    short_eval,
    tiny_act_config,
    tiny_detach_config,
    train_cli,
)
from torch import nn

from lerobot_hyper.batched_lora import MASKED_MAX_EXTRA_WORK, BatchedLoRA, LowRankAdapters, find_lora_targets
from lerobot_hyper.frozen_base import count_parameters
from lerobot_hyper.lora_targets import PerInstructionBase, default_lora_targets
from lerobot_policy_hyper.hyper_lora.configuration_hyper_lora import HyperLoraConfig
from lerobot_policy_hyper.hyper_lora.modeling_hyper_lora import HyperLoraPolicy

BASE_CONFIGS = {"act": tiny_act_config, "detach": tiny_detach_config}


@pytest.fixture(scope="module")
def base_dirs(tmp_path_factory, tiny_dataset_root) -> dict[str, str]:
    root = tmp_path_factory.mktemp("bases")
    return {
        name: str(save_base_checkpoint(make_config(), tiny_dataset_root, root / name))
        for name, make_config in BASE_CONFIGS.items()
    }


def hyper_lora(base_dir: str, **overrides) -> HyperLoraPolicy:
    config = HyperLoraConfig(base_policy_path=base_dir, text_encoder="minilm", device="cpu", **overrides)
    torch.manual_seed(0)
    return HyperLoraPolicy(config)


def select(batch: dict, rows: list[int]) -> dict:
    return {
        key: value[rows]
        if isinstance(value, torch.Tensor)
        else [value[i] for i in rows]
        if isinstance(value, list)
        else value
        for key, value in batch.items()
    }


def perturb_heads(policy: HyperLoraPolicy, std: float = 0.05) -> None:
    """Give the hypernetwork a non-zero, instruction-dependent update (as after some training)."""
    torch.manual_seed(1)
    with torch.no_grad():
        for head in policy.hypernetwork.heads.values():
            head.linear.weight.normal_(std=std)
            head.linear.bias.normal_(std=std)


def instruction_rows(batch: dict) -> dict[str, list[int]]:
    rows: dict[str, list[int]] = {}
    for i, task in enumerate(batch["task"]):
        rows.setdefault(task, []).append(i)
    return rows


# ---- the shared per-sample LoRA core
# --------------------------------------------------------------------------
@pytest.mark.parametrize("layout", ["(B, in)", "(B, T, in)", "(T, B, in)"])
@pytest.mark.parametrize(
    ("in_features", "out_features", "strategy"), [(6, 5, "grouped"), (128, 96, "masked")]
)
def test_batched_lora_gives_each_sample_its_adapter(layout, in_features, out_features, strategy):
    torch.manual_seed(0)
    model = nn.Sequential(nn.Linear(in_features, out_features)).requires_grad_(False)
    batch_axis = 1 if layout == "(T, B, in)" else 0
    lora = BatchedLoRA(model, find_lora_targets(model, r"0"), batch_axis=batch_axis)
    shape = {
        "(B, in)": (7, in_features),
        "(B, T, in)": (7, 3, in_features),
        "(T, B, in)": (3, 7, in_features),
    }
    x = torch.randn(*shape[layout])
    down, up = torch.randn(3, 2, in_features), torch.randn(3, out_features, 2)
    masked_work = 3 * 2 * (in_features + out_features) <= MASKED_MAX_EXTRA_WORK * in_features * out_features
    assert masked_work == (strategy == "masked")
    sample_index = torch.tensor([2, 0, 1, 2, 2, 0, 1])
    with lora.applied(LowRankAdapters({"0": down}, {"0": up}, ["a", "b", "c"], sample_index, scale=0.5)):
        adapted = model(x)
    rows_first = x if batch_axis == 0 else x.transpose(0, 1)
    expected = [
        model(rows_first[k]) + 0.5 * rows_first[k] @ (up[a] @ down[a]).T
        for k, a in enumerate(sample_index.tolist())
    ]
    torch.testing.assert_close(adapted, torch.stack(expected, dim=batch_axis), rtol=1e-4, atol=1e-4)
    base_out = nn.functional.linear(x, model[0].weight, model[0].bias)
    assert torch.equal(model(x), base_out), "outside `applied` the layer is exactly the base layer"


class PerInstructionNet(nn.Module):
    """Runs its layer once per distinct instruction, as DeTaCH's hypernetwork does."""

    def __init__(self):
        super().__init__()
        self.layer = nn.Linear(4, 4).requires_grad_(False)
        self.codes = {"a": torch.ones(4), "b": -torch.ones(4), "c": torch.arange(4.0)}

    def generate(self, instructions: list[str]) -> torch.Tensor:
        return self.layer(torch.stack([self.codes[text] for text in instructions]))


def test_batched_lora_routes_per_instruction_calls_and_rejects_other_row_counts():
    net = PerInstructionNet()
    lora = BatchedLoRA(net, find_lora_targets(net, r"layer"))
    lora.route_instruction_method(net, PerInstructionNet.generate)
    down, up = torch.randn(3, 1, 4), torch.randn(3, 4, 1)
    adapters = LowRankAdapters(
        {"layer": down}, {"layer": up}, ["a", "b", "c"], torch.tensor([0, 1, 2, 2, 1]), 1.0
    )
    with lora.applied(adapters):
        per_call = [net.generate([text]) for text in "cab"]  # one instruction per call, in any order
        together = net.generate(["b", "a"])
        with pytest.raises(ValueError, match="3 rows along its batch axis"):
            net.layer(torch.randn(3, 4))
    for text, out in zip("cab", per_call, strict=True):
        i = "abc".index(text)
        torch.testing.assert_close(out[0], net.generate([text])[0] + net.codes[text] @ (up[i] @ down[i]).T)
    torch.testing.assert_close(together, torch.cat([per_call[2], per_call[1]]))


def test_detach_declares_the_per_instruction_base_protocol(base_dirs):
    """hyper_lora routes detach's adapted layers and drops its caches through the protocol the base declares:
    a renamed method or a lost declaration fails here, not at run time."""
    from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy

    assert DetachPolicy.instruction_method is DetachPolicy.generate_weights
    detach = get_policy_class("detach").from_pretrained(base_dirs["detach"])
    assert isinstance(detach, PerInstructionBase)
    assert not isinstance(get_policy_class("act").from_pretrained(base_dirs["act"]), PerInstructionBase)
    routed = hyper_lora(base_dirs["detach"]).base
    assert routed.generate_weights.__wrapped__ == DetachPolicy.generate_weights.__get__(routed)


def test_find_lora_targets_layer_index_kind_and_errors(base_dirs):
    act = get_policy_class("act").from_pretrained(base_dirs["act"])
    targets = find_lora_targets(act, default_lora_targets("act").pattern)
    assert [(t.name, t.layer, t.kind) for t in targets] == [
        ("model.encoder.layers.0.linear1", 0, "linear1_32x64"),
        ("model.encoder.layers.0.linear2", 0, "linear2_64x32"),
        ("model.encoder.layers.1.linear1", 1, "linear1_32x64"),
        ("model.encoder.layers.1.linear2", 1, "linear2_64x32"),
        ("model.decoder.layers.0.linear1", 2, "linear1_32x64"),
        ("model.decoder.layers.0.linear2", 2, "linear2_64x32"),
    ]
    with pytest.raises(ValueError, match="matches no nn.Linear module.*model.encoder.layers.0"):
        find_lora_targets(act, r"model\.nothing\..*")
    with pytest.raises(ValueError, match="a Conv2d"):
        find_lora_targets(act, r"model\.backbone\.conv1")
    with pytest.raises(ValueError, match="output projection of an nn.MultiheadAttention"):
        find_lora_targets(act, r"model\.encoder\.layers\.0\.self_attn\.out_proj")
    with pytest.raises(ValueError, match="no default lora_target_modules for base policy type 'diffusion'"):
        default_lora_targets("diffusion")


@pytest.mark.parametrize(
    ("policy_type", "name", "layer", "kind"),
    # Module names of LeRobot's SmolVLA / pi0 (built with transformers 4.57), checked without their weights.
    [
        (
            "smolvla",
            "model.vlm_with_expert.vlm.model.text_model.layers.3.mlp.gate_proj",
            "vlm.model.text_model.layers.3",
            "gate_proj",
        ),
        (
            "smolvla",
            "model.vlm_with_expert.lm_expert.layers.3.mlp.down_proj",
            "lm_expert.layers.3",
            "down_proj",
        ),
        (
            "pi0",
            "model.paligemma_with_expert.paligemma.model.language_model.layers.0.mlp.up_proj",
            "paligemma.model.language_model.layers.0",
            "up_proj",
        ),
        (
            "pi05",
            "model.paligemma_with_expert.gemma_expert.model.layers.17.mlp.gate_proj",
            "gemma_expert.model.layers.17",
            "gate_proj",
        ),
    ],
)
def test_default_targets_of_vla_bases_are_their_transformer_mlps(policy_type, name, layer, kind):
    match = re.fullmatch(default_lora_targets(policy_type).pattern, name)
    assert match and match.group("layer") == layer and match.group("kind") == kind
    assert not re.fullmatch(default_lora_targets(policy_type).pattern, name.replace("mlp", "self_attn"))


# ---- the policy
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("base_type", ["act", "detach"])
def test_untrained_hyper_lora_is_bit_identical_to_the_base(base_type, base_dirs, tiny_dataset_root):
    policy = hyper_lora(base_dirs[base_type])
    batch = mixed_batch(policy.config, tiny_dataset_root)
    base = get_policy_class(base_type).from_pretrained(base_dirs[base_type])
    assert torch.equal(policy.predict_action_chunk(batch), base.predict_action_chunk(batch))
    print(
        f"\nhyper_lora on tiny {base_type}: {len(policy.targets)} adapted layers, "
        f"{count_parameters(policy):,} trainable parameters"
    )


def test_gradients_reach_only_the_hypernetwork_and_named_base_modules(base_dirs, tiny_dataset_root):
    policy = hyper_lora(base_dirs["act"], trainable_base_modules=["model.action_head"])
    policy.train()
    loss, info = policy.forward(mixed_batch(policy.config, tiny_dataset_root))
    loss.backward()
    assert info["n_instructions"] == 2
    trainable_prefixes = ("hypernetwork.", "base.model.action_head.")
    for name, parameter in policy.named_parameters():
        if name.startswith(trainable_prefixes):
            assert parameter.requires_grad and parameter.grad is not None, name
        else:
            assert not parameter.requires_grad and parameter.grad is None, name
    text_encoder = policy.text_features.encoder.model
    assert all(not p.requires_grad and p.grad is None for p in text_encoder.parameters())
    assert not any(name.startswith("text") for name in policy.state_dict()), "the text encoder is not saved"
    heads = policy.hypernetwork.heads.values()
    assert all(h.linear.weight.grad[h.rank * h.in_features :].abs().sum() > 0 for h in heads), (
        "W_up learns at once"
    )
    assert {id(p) for p in policy.get_optim_params()} == {
        id(p) for p in policy.parameters() if p.requires_grad
    }
    with pytest.raises(ValueError, match="no sub-module 'model.nope'"):
        hyper_lora(base_dirs["act"], trainable_base_modules=["model.nope"])


@pytest.mark.parametrize("context_encoder", ["transformer", "mlp"])
def test_mixed_batch_gives_each_sample_its_instructions_adapter_act(
    context_encoder, base_dirs, tiny_dataset_root
):
    policy = hyper_lora(base_dirs["act"], context_encoder=context_encoder)
    perturb_heads(policy)
    batch = mixed_batch(policy.config, tiny_dataset_root)
    mixed = policy.predict_action_chunk(batch)
    rows = instruction_rows(batch)
    assert len(rows) == 2
    for task_rows in rows.values():
        alone = policy.predict_action_chunk(select(batch, task_rows))
        torch.testing.assert_close(mixed[task_rows], alone, rtol=1e-5, atol=1e-5)
    swapped = dict(batch, task=[next(t for t in rows if t != task) for task in batch["task"]])
    assert not torch.allclose(policy.predict_action_chunk(swapped), mixed), (
        "the instruction changes the adapter"
    )
    base = get_policy_class("act").from_pretrained(base_dirs["act"])
    assert not torch.allclose(base.predict_action_chunk(batch), mixed), (
        "the adapters change the base's actions"
    )


def test_mixed_batch_gives_each_sample_its_instructions_adapter_detach(base_dirs, tiny_dataset_root):
    """DeTaCH's adapted layers run once per distinct instruction (its hypernetwork); compare per-sample
    losses."""
    policy = hyper_lora(base_dirs["detach"])
    perturb_heads(policy)
    policy.eval()
    batch = mixed_batch(policy.config, tiny_dataset_root)
    with torch.no_grad():
        mixed, _ = policy.forward(batch, reduction="none")
        for task_rows in instruction_rows(batch).values():
            alone, _ = policy.forward(select(batch, task_rows), reduction="none")
            torch.testing.assert_close(mixed[task_rows], alone, rtol=1e-5, atol=1e-6)
        base_loss, _ = policy.base.forward(batch, reduction="none")
    assert not torch.allclose(base_loss, mixed), "the adapters change the generated policy"


@pytest.mark.parametrize("base_type", ["act", "detach"])
def test_adapters_are_cached_per_instruction_and_refreshed_when_the_hypernetwork_changes(
    base_type, base_dirs, tiny_dataset_root
):
    """DeTaCH also caches its generated weights per instruction: those must not outlive the adapters
    either."""
    policy = hyper_lora(base_dirs[base_type])
    perturb_heads(policy)
    batch = select(mixed_batch(policy.config, tiny_dataset_root), [0, 2])
    first = policy.predict_action_chunk(batch)
    cached = policy.cached_adapters(batch["task"][:1])
    assert len(policy._generated) == 1 and policy.cached_adapters(batch["task"][:1])[0] is cached[0]
    assert torch.equal(policy.predict_action_chunk(batch), first)
    perturb_heads(policy, std=0.1)  # an optimiser step, in effect
    second = policy.predict_action_chunk(batch)
    assert not torch.equal(second, first)
    assert torch.equal(policy.predict_action_chunk(batch), second)


def test_loss_falls_on_the_tiny_dataset(base_dirs, tiny_dataset_root):
    """ACT's own training loss; only its L1 term can fall (the VAE encoder's KL term is not adapted)."""
    policy = hyper_lora(base_dirs["act"])
    batch = mixed_batch(policy.config, tiny_dataset_root)
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
    policy.train()
    l1_losses = []
    for _ in range(20):
        loss, info = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        l1_losses.append(info["l1_loss"])
    first, last = sum(l1_losses[:5]) / 5, sum(l1_losses[-5:]) / 5
    print(f"\nhyper_lora on tiny ACT, L1 loss over 20 steps on a fixed batch: {first:.4f} -> {last:.4f}")
    assert last < 0.8 * first


def test_model_card_names_base_targets_and_trainable_count(base_dirs):
    from lerobot_hyper.model_card import generate_model_card

    policy = hyper_lora(base_dirs["act"])
    policy.config.tags = ["mine"]
    card = str(generate_model_card(policy, {"dataset": {"repo_id": "local/tiny"}}))
    assert "Hyper-LoRA policy (`hyper_lora`)" in card and "pretrained `act` policy" in card
    assert f"LoRA matrices for\n{len(policy.targets)} linear layers" in card
    assert f"Trainable parameters: {count_parameters(policy)}." in card
    assert all(tag in card for tag in ("- hypernetwork", "- lora", "- mine", "- hyper_lora"))


def test_missing_unknown_and_adapter_base_paths_give_clear_errors(tmp_path, base_dirs):
    with pytest.raises(FileNotFoundError, match="base_policy_path='/no/such/checkpoint' does not exist"):
        HyperLoraConfig(base_policy_path="/no/such/checkpoint")
    with pytest.raises(FileNotFoundError, match="has no config.json"):
        HyperLoraConfig(base_policy_path=str(tmp_path))
    (tmp_path / "config.json").write_text(json.dumps({"type": "not_a_policy"}))
    with pytest.raises(
        ValueError, match="type 'not_a_policy', which is not a registered LeRobot policy type"
    ):
        HyperLoraConfig(base_policy_path=str(tmp_path))
    with pytest.raises(ValueError, match="base_policy_path is required"):
        HyperLoraConfig()
    adapter_dir = tmp_path / "adapter"
    adapter_dir.mkdir()
    HyperLoraConfig(base_policy_path=base_dirs["act"], text_encoder="minilm")._save_pretrained(adapter_dir)
    with pytest.raises(ValueError, match="adapters wrap a plain policy"):
        HyperLoraConfig(base_policy_path=str(adapter_dir))
    with pytest.raises(ValueError, match="matches no nn.Linear"):
        hyper_lora(base_dirs["act"], lora_target_modules=r"model\.missing")


def test_cli_reports_a_missing_base(tiny_dataset_root, tmp_path):
    with pytest.raises(AssertionError, match="base_policy_path='/no/such/ckpt' does not exist"):
        train_cli(
            ["--policy.type=hyper_lora", "--policy.base_policy_path=/no/such/ckpt"],
            tiny_dataset_root,
            tmp_path,
        )


# ---- the CLIs
# --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def trained_checkpoints(base_dirs, tiny_dataset_root, tmp_path_factory) -> dict[str, str]:
    """`lerobot-train --policy.type=hyper_lora` on each base; the base checkpoints are deleted afterwards."""
    checkpoints = {}
    for base_type, base_dir in base_dirs.items():
        root = tmp_path_factory.mktemp(f"hyper_lora_{base_type}")
        base_copy = root / "base"
        shutil.copytree(base_dir, base_copy)
        checkpoints[base_type] = str(
            train_cli(
                [
                    "--policy.type=hyper_lora",
                    f"--policy.base_policy_path={base_copy}",
                    "--policy.text_encoder=minilm",
                ],
                tiny_dataset_root,
                root / "train",
            )
        )
        shutil.rmtree(base_copy)
    return checkpoints


@pytest.mark.parametrize("base_type", ["act", "detach"])
def test_trained_checkpoint_evaluates_on_its_own(base_type, trained_checkpoints):
    info = short_eval(trained_checkpoints[base_type])
    assert info["overall"]["n_episodes"] == 1
    config = json.loads(open(f"{trained_checkpoints[base_type]}/config.json").read())
    assert (
        config["type"] == "hyper_lora"
        and config["base_embedded"]
        and config["base_config"]["type"] == base_type
    )


@pytest.mark.slow
def test_lerobot_eval_runs_a_trained_checkpoint(trained_checkpoints, tmp_path):
    """The real `lerobot-eval` CLI on the real simulator, in the env the domain-adaptation recipe evaluates
    with (episodes cut to 50 steps: LeRobot's own env, at 480 px and 500 steps, is covered by
    test_cli_end_to_end).
    """
    run_cli(
        "lerobot-eval",
        f"--policy.path={trained_checkpoints['detach']}",
        "--env.type=mw_multitask",
        f"--env.task={METAWORLD_TASK}",
        "--env.observation_size=32",
        "--env.episode_length=50",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--policy.device=cpu",
        f"--output_dir={tmp_path / 'eval'}",
    )
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert [row["task_group"] for row in info["per_task"]] == [METAWORLD_TASK]
