"""MT-LoRA (one peft LoRA shared by all tasks) on a real LeRobot ACT base, through the real CLIs; and its
trainable parameter count against Hyper-LoRA's at the paper's design point (rank 48 vs generated rank 4)."""

import json
import shutil

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import get_policy_class
from lora_bases import mixed_batch, save_base_checkpoint, short_eval, tiny_act_config, train_cli
from peft import LoraConfig, inject_adapter_in_model

from lerobot_hyper.batched_lora import find_lora_targets
from lerobot_hyper.frozen_base import count_parameters
from lerobot_hyper.lora_targets import default_lora_targets
from lerobot_policy_hyper.hyper_lora.hypernetwork_hyper_lora import HyperLoraHypernetwork
from lerobot_policy_hyper.mt_lora.configuration_mt_lora import MtLoraConfig
from lerobot_policy_hyper.mt_lora.modeling_mt_lora import MtLoraPolicy

T5_SMALL_DIM = 512


@pytest.fixture(scope="module")
def act_base_dir(tmp_path_factory, tiny_dataset_root) -> str:
    return str(
        save_base_checkpoint(tiny_act_config(), tiny_dataset_root, tmp_path_factory.mktemp("bases") / "act")
    )


def mt_lora(base_dir: str, **overrides) -> MtLoraPolicy:
    torch.manual_seed(0)
    return MtLoraPolicy(MtLoraConfig(base_policy_path=base_dir, device="cpu", **overrides))


def perturb_lora(policy: MtLoraPolicy) -> None:
    torch.manual_seed(1)
    with torch.no_grad():
        for name, parameter in policy.named_parameters():
            if "lora_B" in name:
                parameter.normal_(std=0.05)


def test_untrained_mt_lora_is_bit_identical_to_the_base(act_base_dir, tiny_dataset_root):
    policy = mt_lora(act_base_dir)
    batch = mixed_batch(policy.config, tiny_dataset_root)
    base = get_policy_class("act").from_pretrained(act_base_dir)
    assert torch.equal(policy.predict_action_chunk(batch), base.predict_action_chunk(batch))
    perturb_lora(policy)
    policy.reset()
    assert not torch.allclose(policy.predict_action_chunk(batch), base.predict_action_chunk(batch))


def test_only_the_lora_and_named_base_modules_train(act_base_dir, tiny_dataset_root):
    policy = mt_lora(act_base_dir, trainable_base_modules=["model.action_head"])
    base = get_policy_class("act").from_pretrained(act_base_dir)
    assert policy.target_names == [
        t.name for t in find_lora_targets(base, default_lora_targets("act").pattern)
    ]
    policy.train()
    loss, _ = policy.forward(mixed_batch(policy.config, tiny_dataset_root))
    loss.backward()
    for name, parameter in policy.named_parameters():
        trainable = ".lora_A." in name or ".lora_B." in name or name.startswith("base.model.action_head.")
        assert parameter.requires_grad == trainable, name
        assert (parameter.grad is not None) == trainable, name
    lora_parameters = sum(p.numel() for n, p in policy.named_parameters() if "lora_" in n)
    assert lora_parameters == sum(48 * (32 + 64) for _ in policy.target_names)
    print(
        f"\nmt_lora on tiny ACT: {len(policy.target_names)} adapted layers, {count_parameters(policy):,} "
        "trainable"
    )


def test_trainable_counts_of_rank_48_mt_lora_and_hyper_lora_at_act_scale():
    """The paper picks rank 48 for MT-LoRA so its trainable parameters match Hyper-LoRA's (Appendix 5.3) on
    Octo's 12 transformer layers. Hyper-LoRA's heads are shared across layers while MT-LoRA grows with the
    layer count, so on LeRobot's default ACT (dim 512, feed-forward 3200, 4 encoder + 1 decoder layers,
    T5-small features) rank 48 gives 2.3x fewer parameters than Hyper-LoRA (4,162,304 vs 1,781,760; a rank of
    112 would match).
    """
    config = ACTConfig(
        device="cpu",
        pretrained_backbone_weights=None,
        input_features={
            "observation.image": PolicyFeature(type=FeatureType.VISUAL, shape=(3, 96, 96)),
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(4,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))},
    )
    act = ACTPolicy(config)
    targets = find_lora_targets(act, default_lora_targets("act").pattern)
    hypernetwork = HyperLoraHypernetwork(  # the paper's Transformer context encoder (Appendix 5.3)
        targets,
        text_dim=T5_SMALL_DIM,
        context_encoder="transformer",
        dim=128,
        rank=4,
        dropout=0.1,
        mlp_hidden_dim=128,
        transformer_num_layers=2,
        transformer_num_heads=4,
        transformer_ffn_dim=256,
    )
    hyper_lora_count = count_parameters(hypernetwork)
    act.requires_grad_(False)
    inject_adapter_in_model(LoraConfig(r=48, lora_alpha=48, target_modules=[t.name for t in targets]), act)
    mt_lora_count = count_parameters(act)
    matching_rank = hyper_lora_count / sum(t.in_features + t.out_features for t in targets)
    print(
        f"\nACT (default size), {len(targets)} adapted layers: hyper_lora {hyper_lora_count:,} trainable, "
        f"mt_lora rank 48 {mt_lora_count:,} trainable, ratio {hyper_lora_count / mt_lora_count:.2f}; "
        f"the mt_lora rank with hyper_lora's count would be {matching_rank:.0f}"
    )
    assert (hyper_lora_count, mt_lora_count) == (4_162_304, 1_781_760)
    heads = sum(
        129 * 4 * (t.in_features + t.out_features) for t in targets[:2]
    )  # 2 kinds, shared by 5 blocks
    assert hyper_lora_count - heads == 331_520, (
        "context encoder: text projection, 5 layer tokens, 2 TF blocks"
    )
    assert 1 / 3 < hyper_lora_count / mt_lora_count < 3


def test_model_card_names_base_targets_and_trainable_count(act_base_dir):
    from lerobot_hyper.model_card import generate_model_card

    policy = mt_lora(act_base_dir)
    card = str(generate_model_card(policy, {"dataset": {"repo_id": "local/tiny"}}))
    assert "MT-LoRA policy (`mt_lora`)" in card and "pretrained `act` policy" in card
    assert f"adapts {len(policy.target_names)} of its linear layers" in card
    assert f"Trainable parameters: {count_parameters(policy)}." in card
    assert (
        "- peft" in card
        and "datasets: local/tiny" in card
        and 'pip install "lerobot_policy_hyper[peft]"' in card
    )


def test_missing_base_and_bad_regex_give_clear_errors(act_base_dir):
    with pytest.raises(FileNotFoundError, match="base_policy_path='/no/such/checkpoint' does not exist"):
        MtLoraConfig(base_policy_path="/no/such/checkpoint")
    with pytest.raises(ValueError, match="matches no nn.Linear"):
        mt_lora(act_base_dir, lora_target_modules=r"model\.missing")


def test_mt_lora_trains_and_evaluates_through_the_clis(act_base_dir, tiny_dataset_root, tmp_path):
    base_copy = tmp_path / "base"
    shutil.copytree(act_base_dir, base_copy)
    checkpoint = train_cli(
        ["--policy.type=mt_lora", f"--policy.base_policy_path={base_copy}"],
        tiny_dataset_root,
        tmp_path / "train",
    )
    shutil.rmtree(base_copy)
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "mt_lora" and config["base_embedded"] and config["base_config"]["type"] == "act"
    info = short_eval(checkpoint)
    assert info["overall"]["n_episodes"] == 1
