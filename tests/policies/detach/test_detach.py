"""DeTaCH policy: registration, config, generation semantics, gradients, caching, save/load and bad input."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import SMALL_DETACH_OVERRIDES, TINY_TASKS, make_tiny_dataset
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import dataset_to_policy_features
from lerobot.policies.factory import make_policy, make_pre_post_processors

import lerobot_policy_hyper  # noqa: F401
from lerobot_hyper.target_mlp import run_target_mlp
from lerobot_hyper.text_encoders import TextEncoderUnavailableError
from lerobot_policy_hyper.detach.configuration_detach import DetachConfig
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy

FEATURES = {
    "observation.image": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
    "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
}
ACTION_FEATURES = {"action": PolicyFeature(FeatureType.ACTION, (4,))}


def small_config(**overrides) -> DetachConfig:
    kwargs = {
        **SMALL_DETACH_OVERRIDES,
        "input_features": dict(FEATURES),
        "output_features": dict(ACTION_FEATURES),
    }
    return DetachConfig(**{**kwargs, **overrides})


def random_batch(batch_size=6, tasks=TINY_TASKS, chunk=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "observation.image": torch.rand(batch_size, 3, 32, 32, generator=g),
        "observation.state": torch.randn(batch_size, 4, generator=g),
        "action": torch.randn(batch_size, chunk, 4, generator=g),
        "action_is_pad": torch.zeros(batch_size, chunk, dtype=torch.bool),
        "task": [tasks[i % len(tasks)] for i in range(batch_size)],
    }


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    return DetachPolicy(small_config())


def test_discovered_by_lerobot_without_flags():
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins; "
        "register_third_party_plugins(); "
        "from lerobot.configs.policies import PreTrainedConfig; from lerobot.policies.factory import "
        "get_policy_class; "
        "print('detach' in PreTrainedConfig.get_known_choices(), get_policy_class('detach').__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "DetachPolicy"]


def test_config_json_round_trip(tmp_path):
    config = small_config(
        num_refinement_steps=2, hypernetwork="detach", adapted_instructions=["open the door"]
    )
    config.save_pretrained(tmp_path)
    loaded = PreTrainedConfig.from_pretrained(tmp_path)
    assert isinstance(loaded, DetachConfig)
    assert loaded == config


def test_paper_default_target_size():
    # 512-d ResNet-18 features + an 8-d state, 7-d action: the paper's ~0.57M generated parameters.
    config = DetachConfig(
        text_encoder="minilm",
        chunk_size=1,
        n_action_steps=1,
        input_features={
            "observation.images.image": PolicyFeature(FeatureType.VISUAL, (3, 128, 128)),
            "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (7,))},
    )
    policy = DetachPolicy(config)
    assert 0.55e6 < policy.target_shape.num_parameters < 0.6e6
    assert len(policy.hypernetwork.steps) == 3


def test_action_shapes(policy):
    batch = random_batch()
    policy.eval()
    chunk = policy.predict_action_chunk(batch)
    assert chunk.shape == (6, 4, 4)
    policy.reset()
    assert policy.select_action(batch).shape == (6, 4)


def test_per_instruction_generation_equals_per_sample_generation(policy):
    batch = random_batch(batch_size=5, tasks=("a", "b", "a", "c", "b"))
    with torch.no_grad():
        features = policy.observation_encoder(batch)
        distinct = policy.generate_weights(["a", "b", "c"])
        grouped = run_target_mlp(features, distinct, torch.tensor([0, 1, 0, 2, 1]))
        per_sample = policy.generate_weights(batch["task"])
        each = run_target_mlp(features, per_sample, torch.arange(5))
        alone = torch.cat(
            [run_target_mlp(features[i : i + 1], [w[i : i + 1] for w in per_sample]) for i in range(5)]
        )
    torch.testing.assert_close(grouped, each, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(grouped, alone, rtol=1e-5, atol=1e-5)
    assert not torch.allclose(distinct[0][0], distinct[0][1]), (
        "different instructions must get different weights"
    )


def test_gradients_reach_hypernetwork_and_visual_encoder_not_text_encoder():
    torch.manual_seed(0)
    policy = DetachPolicy(small_config())
    policy.train()
    loss, _ = policy.forward(random_batch())
    loss.backward()
    hyper_grads = [p.grad for p in policy.hypernetwork.parameters()]
    assert all(g is not None for g in hyper_grads)
    assert sum(float(g.abs().sum()) for g in hyper_grads) > 0
    assert sum(float(p.grad.abs().sum()) for p in policy.observation_encoder.parameters()) > 0
    text_model = policy.text_features.encoder.model
    assert all(not p.requires_grad and p.grad is None for p in text_model.parameters())
    policy_params = {id(p) for p in policy.parameters()}
    assert not any(id(p) in policy_params for p in text_model.parameters())
    assert not any(k.startswith("text") for k in policy.state_dict())


def test_channels_last_on_cpu_changes_layout_not_results():
    """The CPU layout (docs/profiling.md) must give the plain NCHW path's actions and gradients."""
    torch.manual_seed(0)
    fast = DetachPolicy(small_config())
    plain = DetachPolicy(small_config())
    plain.load_state_dict(fast.state_dict())
    plain.observation_encoder.use_channels_last_on_cpu(False)
    conv = fast.observation_encoder.backbones[0].conv1.weight
    assert conv.is_contiguous()  # training mode: optimiser states and checkpoints need contiguous tensors
    batch = random_batch()
    for policy in (fast, plain):
        policy.eval()
    assert conv.is_contiguous(memory_format=torch.channels_last) and not conv.is_contiguous()
    assert plain.observation_encoder.backbones[0].conv1.weight.is_contiguous()
    actions = [policy.predict_action_chunk(batch) for policy in (fast, plain)]
    torch.testing.assert_close(actions[0], actions[1], rtol=1e-4, atol=1e-5)
    grads = []
    for policy in (fast, plain):
        policy.train()
        policy.forward(batch)[0].backward()
        grads.append(policy.observation_encoder.backbones[0].layer4[1].conv2.weight.grad)
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-3, atol=1e-5)
    assert conv.is_contiguous()
    fast.eval().to("cpu", dtype=torch.float32)  # a move re-applies the layout of the device it lands on
    assert fast.observation_encoder.backbones[0].conv1.weight.is_contiguous(memory_format=torch.channels_last)


@pytest.mark.parametrize(
    "overrides",
    [
        {"num_refinement_steps": 0},  # WIN only
        {"use_win": False, "num_refinement_steps": 1},  # learned shared initial weights
        {"hypernetwork": "hyperzero", "num_refinement_steps": 0},  # direct MLP generator
    ],
)
def test_ablations_build_and_train(overrides):
    torch.manual_seed(0)
    policy = DetachPolicy(small_config(**overrides))
    loss, _ = policy.forward(random_batch())
    loss.backward()
    assert torch.isfinite(loss)
    assert sum(float(p.grad.abs().sum()) for p in policy.hypernetwork.parameters() if p.grad is not None) > 0


def test_weights_cached_per_instruction_and_invalidated_by_updates():
    torch.manual_seed(0)
    policy = DetachPolicy(small_config())
    policy.eval()
    batch = random_batch()
    first = policy.predict_action_chunk(batch)
    assert len(policy._generated) == 2
    calls = []
    original = policy.generate_weights
    policy.generate_weights = lambda texts: calls.append(texts) or original(texts)
    torch.testing.assert_close(policy.predict_action_chunk(batch), first)
    assert calls == [], "cached weights must be reused at inference"
    with torch.no_grad():
        next(policy.hypernetwork.parameters()).add_(0.1)
    policy.predict_action_chunk(batch)
    assert sorted(c[0] for c in calls) == sorted(TINY_TASKS), "a weight change must invalidate the cache"


def test_zero_shot_instruction_gets_generated_weights(policy):
    batch = random_batch(batch_size=2, tasks=("stack the blue cube on the red cube",))
    policy.eval()
    chunk = policy.predict_action_chunk(batch)
    assert chunk.shape == (2, 4, 4) and torch.isfinite(chunk).all()


def test_adapted_weights_survive_save_load(tmp_path, policy):
    adapted = DetachPolicy(small_config())
    adapted.load_state_dict(policy.state_dict())
    tuned = [w + 0.5 for w in adapted.generate_weights(["open the window"])]
    adapted.set_adapted_weights("open the window", tuned)
    adapted.save_pretrained(tmp_path)
    loaded = DetachPolicy.from_pretrained(tmp_path)
    assert loaded.config.adapted_instructions == ["open the window"]
    for stored, expected in zip(loaded.cached_weights(["open the window"]), tuned, strict=True):
        torch.testing.assert_close(stored, expected.detach())


@pytest.mark.parametrize("chunk_size", [4, 1])
def test_training_through_lerobot_dataset_lowers_loss(recorded_metaworld_root, chunk_size):
    torch.manual_seed(0)
    dataset_meta = LeRobotDataset("local/metaworld_test", root=recorded_metaworld_root).meta
    config = DetachConfig(
        **{**SMALL_DETACH_OVERRIDES, "chunk_size": chunk_size, "n_action_steps": chunk_size}
    )
    policy = make_policy(config, ds_meta=dataset_meta)
    preprocessor, _ = make_pre_post_processors(config, dataset_stats=dataset_meta.stats)
    # Without action chunking nothing is queried across frames: the batch's action is (B, action_dim).
    delta = config.action_delta_indices
    assert (delta is None) == (chunk_size == 1)
    dataset = LeRobotDataset(
        "local/metaworld_test",
        root=recorded_metaworld_root,
        delta_timestamps=None if delta is None else {"action": [i / dataset_meta.fps for i in delta]},
    )
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=16, shuffle=True, generator=torch.Generator().manual_seed(0)
    )
    batches = [preprocessor(batch) for _, batch in zip(range(4), loader, strict=False)]
    assert {task for batch in batches for task in batch["task"]} > {batches[0]["task"][0]}, (
        "both tasks present"
    )

    def mean_loss() -> float:
        with torch.no_grad():
            return sum(policy.forward(batch)[0].item() for batch in batches) / len(batches)

    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-3)
    policy.train()
    before = mean_loss()
    for step in range(60):
        loss, _ = policy.forward(batches[step % len(batches)])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = mean_loss()
    assert after < 0.95 * before, (before, after)  # measured: 1.01 -> 0.81 (chunk 4), 0.97 -> 0.89 (chunk 1)


# ---- bad input
# -------------------------------------------------------------------------------------------------


def test_missing_or_empty_task_strings_are_rejected(policy):
    batch = random_batch()
    del batch["task"]
    with pytest.raises(ValueError, match="'task'"):
        policy.forward(batch)
    batch = random_batch()
    batch["task"][2] = ""
    with pytest.raises(ValueError, match="sample 2"):
        policy.forward(batch)


def test_nan_observation_is_rejected(policy):
    batch = random_batch()
    batch["observation.state"][0, 1] = float("nan")
    with pytest.raises(ValueError, match="observation.state.*NaN"):
        policy.predict_action_chunk(batch)


def test_missing_configured_feature_is_rejected(policy):
    batch = random_batch()
    del batch["observation.image"]
    with pytest.raises(KeyError, match="observation.image"):
        policy.predict_action_chunk(batch)


def test_dataset_without_camera_or_state_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="at least one observation input"):
        DetachPolicy(small_config(input_features={}))


def test_state_only_dataset_works(tmp_path):
    root = tmp_path / "state_only"
    dataset = make_tiny_dataset(root, with_image=False)
    policy = make_policy(DetachConfig(**SMALL_DETACH_OVERRIDES), ds_meta=dataset.meta)
    assert policy.observation_encoder.image_keys == []
    batch = random_batch()
    del batch["observation.image"]
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    assert dataset_to_policy_features(dataset.meta.features).keys() >= {"observation.state", "action"}


def test_checkpoint_of_another_policy_type_is_rejected(tmp_path):
    from lerobot.policies.act.configuration_act import ACTConfig

    act_config = ACTConfig(
        pretrained_backbone_weights=None,
        dim_model=32,
        n_heads=2,
        dim_feedforward=32,
        n_encoder_layers=1,
        chunk_size=4,
        n_action_steps=4,
        input_features=dict(FEATURES),
        output_features=dict(ACTION_FEATURES),
        device="cpu",
    )
    act_config.save_pretrained(tmp_path)
    with pytest.raises(TypeError, match="detach checkpoint"):
        DetachPolicy.from_pretrained(tmp_path)


def test_corrupt_or_mismatched_checkpoint_is_rejected(tmp_path, policy):
    policy.save_pretrained(tmp_path / "corrupt")
    weights = tmp_path / "corrupt" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])
    with pytest.raises(ValueError, match="Cannot load detach weights from .*model.safetensors"):
        DetachPolicy.from_pretrained(tmp_path / "corrupt")
    # Weights of a differently sized detach do not load silently into random-initialised modules.
    DetachPolicy(small_config(target_hidden_dim=16)).save_pretrained(tmp_path / "other")
    policy.config.save_pretrained(tmp_path / "other")
    with pytest.raises(ValueError, match="Cannot load detach weights"):
        DetachPolicy.from_pretrained(tmp_path / "other")


def test_unreachable_text_encoder_names_the_offline_option():
    with pytest.raises(TextEncoderUnavailableError, match="minilm"):
        DetachPolicy(small_config(text_encoder="google-t5/t5-small"))


def test_t5_loading_code_runs_on_a_local_checkpoint(tmp_path):
    from transformers import AutoTokenizer, T5Config, T5Model

    from lerobot_hyper.text_encoders import resolve_text_encoder_path

    # The real T5 loading path (encoder-decoder -> its encoder), exercised on a tiny local T5.
    config = T5Config(vocab_size=30522, d_model=32, d_kv=8, d_ff=64, num_layers=1, num_heads=4)
    T5Model(config).save_pretrained(tmp_path)
    AutoTokenizer.from_pretrained(resolve_text_encoder_path("minilm")).save_pretrained(tmp_path)
    policy = DetachPolicy(small_config(text_encoder=str(tmp_path)))
    assert policy.text_features.encoder.dim == 32
    assert type(policy.text_features.encoder.model).__name__ == "T5Stack"
    assert policy.predict_action_chunk(random_batch()).shape == (6, 4, 4)


def test_push_to_hub_uploads_weights_config_and_model_card(tmp_path, policy, monkeypatch):
    from huggingface_hub import HfApi
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    uploaded = {}

    def fake_upload_folder(self, *, folder_path, **kwargs):
        uploaded["files"] = sorted(p.name for p in Path(folder_path).iterdir())
        uploaded["card"] = (Path(folder_path) / "README.md").read_text()
        return type("Commit", (), {"repo_url": type("Url", (), {"url": "https://hub/x"})()})()

    # Only the network calls are replaced; LeRobot's push path and our model card run for real.
    monkeypatch.setattr(
        HfApi, "create_repo", lambda self, repo_id, **kw: type("Repo", (), {"repo_id": repo_id})()
    )
    monkeypatch.setattr(HfApi, "upload_folder", fake_upload_folder)
    policy.config.repo_id = "user/detach_test"
    cfg = TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/metaworld_test"), policy=policy.config)
    policy.push_model_to_hub(cfg)
    assert {"config.json", "model.safetensors", "README.md", "train_config.json"} <= set(uploaded["files"])
    assert "DeTaCH" in uploaded["card"] and "local/metaworld_test" in uploaded["card"]
    assert "minilm" in uploaded["card"]


# ---- the refinement loop (Algorithm 1), chunked generation and the monolithic baseline
# -------------------------
def _with_nonzero_update_heads(policy: DetachPolicy, seed: int = 0) -> DetachPolicy:
    """Zero-initialised meta-network heads make a fresh step the identity; give them random weights."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for step in policy.hypernetwork.steps:
            for head in step.update_heads:
                head[-1].linear.weight.copy_(torch.randn(head[-1].linear.weight.shape, generator=g))
    return policy


def _refine_once(policy: DetachPolicy, weights, instruction: str):
    hypernetwork = policy.hypernetwork
    text = policy.text_features([instruction], "cpu")
    row_tokens = [encoder(rows) for encoder, rows in zip(hypernetwork.row_encoders, weights, strict=True)]
    from lerobot_hyper.attention import padding_mask

    return hypernetwork.steps[0](
        weights, row_tokens, hypernetwork.text_proj(text.tokens), padding_mask(text.mask)
    )


@pytest.mark.parametrize("input_activation", ["algorithm1", "input_neurons"])
def test_a_refinement_step_changes_weights_depending_on_the_current_weights(input_activation):
    torch.manual_seed(0)
    policy = _with_nonzero_update_heads(DetachPolicy(small_config(input_activation=input_activation)))
    with torch.no_grad():
        initial = policy.hypernetwork.initial(policy.text_features([TINY_TASKS[0]], "cpu"))
        other = [w + 0.5 * torch.randn_like(w) for w in initial]
        step_a = [
            new - old for new, old in zip(_refine_once(policy, initial, TINY_TASKS[0]), initial, strict=True)
        ]
        step_b = [
            new - old for new, old in zip(_refine_once(policy, other, TINY_TASKS[0]), other, strict=True)
        ]
        step_c = [
            new - old for new, old in zip(_refine_once(policy, initial, TINY_TASKS[1]), initial, strict=True)
        ]
    assert all(float(d.abs().max()) > 1e-4 for d in step_a), "every layer is updated"
    assert not all(torch.allclose(a, b) for a, b in zip(step_a, step_b, strict=True)), (
        "the update depends on theta"
    )
    assert not all(torch.allclose(a, c) for a, c in zip(step_a, step_c, strict=True)), (
        "... and on the instruction"
    )


def test_tau0_of_algorithm1_reads_the_first_layers_weights():
    torch.manual_seed(0)
    step = DetachPolicy(small_config()).hypernetwork.steps[0]
    text_tokens = torch.randn(1, 5, 32)
    padding = torch.zeros(1, 5, dtype=torch.bool)
    omega = torch.randn(1, step.shape.layer(0)[1], 32)
    tau0, tau0_padding = step._initial_activation(omega, text_tokens, padding)
    assert tau0.shape == (1, 5, 32) and torch.equal(tau0_padding, padding)
    assert not torch.allclose(
        step._initial_activation(omega + torch.randn_like(omega), text_tokens, padding)[0], tau0
    )


def test_after_one_optimiser_step_every_refinement_module_gets_a_gradient():
    torch.manual_seed(0)
    policy = DetachPolicy(small_config(num_refinement_steps=2))
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=policy.config.optimizer_lr)
    policy.forward(random_batch())[0].backward()
    # The zero-initialised meta-network heads move off zero: gradients now reach every module.
    optimizer.step()
    optimizer.zero_grad()
    policy.forward(random_batch(seed=1))[0].backward()
    for index, step in enumerate(policy.hypernetwork.steps):
        for name, module in step.named_children():
            norm = sum(float(p.grad.norm()) for p in module.parameters() if p.grad is not None)
            assert norm > 0, f"refinement step {index}: '{name}' got no gradient"
        for name, parameter in step.named_parameters(recurse=False):
            assert parameter.grad is not None and float(parameter.grad.norm()) > 0, f"step {index}: '{name}'"


def test_chunked_generation_gives_the_same_weights_and_gradients():
    tasks = tuple(f"task number {i}" for i in range(7))
    batch = random_batch(batch_size=14, tasks=tasks)
    results = []
    for chunk in (None, 3):
        torch.manual_seed(0)
        policy = DetachPolicy(small_config(max_instructions_per_chunk=chunk))
        policy.train()
        loss, info = policy.forward(batch)
        loss.backward()
        assert info["n_instructions"] == 7
        results.append((loss.detach(), [p.grad.clone() for p in policy.hypernetwork.parameters()]))
    (loss_a, grads_a), (loss_b, grads_b) = results
    torch.testing.assert_close(loss_a, loss_b, rtol=1e-5, atol=1e-6)
    for a, b in zip(grads_a, grads_b, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


def test_monolithic_baseline_fuses_the_instruction_into_one_shared_mlp():
    torch.manual_seed(0)
    policy = DetachPolicy(small_config(hypernetwork="monolithic"))
    detach = DetachPolicy(small_config())
    text_dim = policy.text_features.encoder.dim
    # Same width and depth as detach's target MLP; its first layer also reads the pooled instruction
    # embedding.
    assert policy.target_shape.dims[1:] == detach.target_shape.dims[1:]
    assert policy.target_shape.dims[0] == detach.target_shape.dims[0] + text_dim
    assert sum(p.numel() for p in policy.hypernetwork.parameters()) == policy.target_shape.num_parameters
    batch = random_batch()
    policy.eval()
    swapped = {**batch, "task": list(reversed(batch["task"]))}
    assert not torch.allclose(policy.predict_action_chunk(batch), policy.predict_action_chunk(swapped))
    policy.train()
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=3e-3)
    losses = []
    for _ in range(30):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss))
    assert losses[-1] < 0.7 * losses[0]


def test_camera_keys_select_the_cameras_the_policy_sees():
    features = {**FEATURES, "observation.images.wrist": PolicyFeature(FeatureType.VISUAL, (3, 32, 32))}
    policy = DetachPolicy(small_config(input_features=features, camera_keys=["observation.image"]))
    assert policy.observation_encoder.image_keys == ["observation.image"]
    assert "observation.images.wrist" not in policy.config.input_features
    with pytest.raises(ValueError, match=r"camera_keys=.*'observation.images.top'"):
        DetachPolicy(small_config(input_features=features, camera_keys=["observation.images.top"]))


def test_generated_rows_start_diverse_not_rank_collapsed():
    """Row tokens that share most of their content generate near rank-1 weight matrices (every hidden unit the
    same feature), which behaviour cloning cannot train out of; generated layers must start like a standard
    init.
    """
    torch.manual_seed(0)
    policy = DetachPolicy(small_config(target_hidden_dim=64))
    with torch.no_grad():
        weights = policy.generate_weights(list(TINY_TASKS))
    for rows in weights[:-1]:
        w = rows[0, :, :-1]
        cosine = torch.nn.functional.cosine_similarity(w[:, None], w[None], dim=-1)
        off_diagonal = cosine[~torch.eye(len(w), dtype=torch.bool)]
        assert off_diagonal.abs().mean() < 0.2, off_diagonal.abs().mean()
        singular = torch.linalg.svdvals(w)
        assert singular[0] < 2 * singular[1], singular[:5]  # no dominant direction shared by every row


@pytest.mark.parametrize("overrides", [{"num_refinement_steps": 0}, {"num_refinement_steps": 2}, {}])
def test_generated_policy_fits_a_two_task_mapping_like_a_plain_mlp(overrides, tmp_path):
    """Behaviour cloning of a deterministic two-task mapping (tests/conftest.py): the generated MLP must fit
    it as a directly trained MLP of the same size does (the monolithic baseline), at an ordinary learning
    rate.
    """
    dataset = make_tiny_dataset(tmp_path / "tiny", num_episodes_per_task=4, with_image=False)
    losses = {}
    for name, extra in (("generated", overrides), ("monolithic", {"hypernetwork": "monolithic"})):
        torch.manual_seed(0)
        config = DetachConfig(
            **{
                **SMALL_DETACH_OVERRIDES,
                "chunk_size": 1,
                "n_action_steps": 1,
                "target_hidden_dim": 64,
                **extra,
            }
        )
        policy = make_policy(config, ds_meta=dataset.meta)
        preprocessor, _ = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
        loader = torch.utils.data.DataLoader(
            dataset, batch_size=32, shuffle=True, generator=torch.Generator().manual_seed(0)
        )
        batches = [preprocessor(batch) for batch in loader]
        optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-3)
        history = []
        for step in range(200):
            loss, _ = policy.forward(batches[step % len(batches)])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            history.append(float(loss))
        losses[name] = (history[0], sum(history[-20:]) / 20)
    (start, end), (_, monolithic_end) = losses["generated"], losses["monolithic"]
    assert end < 0.1 * start, losses
    assert end < 3 * monolithic_end + 0.01, losses
