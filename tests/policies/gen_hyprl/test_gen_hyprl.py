"""Gen-HypRL: the policy zoo, the three stages, acting, and the CLIs (real LeRobotDatasets, LeRobot,
MuJoCo)."""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import SMALL_GEN_HYPRL_OVERRIDES, TINY_TASKS
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors
from safetensors.torch import save_file

from lerobot_hyper.target_mlp import MLPShape, check_weights_match, kaiming_rows
from lerobot_hyper_envs.zoo.build import main as zoo_main
from lerobot_policy_hyper.gen_hyprl import GenHypRLConfig
from lerobot_policy_hyper.gen_hyprl.zoo import (
    MissingZooTaskError,
    PolicyZoo,
    UnsafeZooPathError,
    ZooArchitectureError,
    ZooFeaturizer,
    act,
    flatten_weights,
    unflatten_weights,
)
from lerobot_policy_hyper.gen_hyprl.zoo.format import weights_to_tensors

REPO_ID = "local/tiny"
ZOO_DIMS = (52, 16, 16, 4)  # 4 x 4 x 3 image + 4-d state -> 16 -> 16 -> 4 actions
ZOO_STEPS = (40, 80, 120)
EVAL_STEPS = 20  # Meta-World steps recorded and evaluated in the CLI test
# Sizes small enough for CPU tests; the defaults are the paper's.
SMALL = SMALL_GEN_HYPRL_OVERRIDES


def run_cli(main, *argv: str) -> None:
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", ["cli", *argv])
        main()


@pytest.fixture(scope="module")
def zoo_root(tiny_dataset_root, tmp_path_factory):
    root = tmp_path_factory.mktemp("zoo") / "tiny_zoo"
    run_cli(
        zoo_main,
        "--source=bc",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={tiny_dataset_root}",
        f"--output_dir={root}",
        "--steps=120",
        "--save_from_step=40",
        "--save_every=40",
        "--seeds_per_task=2",
        "--hidden_dim=16",
        "--image_size=4",
        "--optimizer.lr=3e-3",
    )
    return root


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """These models are tiny and the machine has 2 shared cores: more torch threads only contend."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def make_gen_policy(stage: str, zoo, dataset_root, repo_id: str = REPO_ID, **overrides):
    """A gen_hyprl on the tiny behaviour-cloning zoo, which has no rollouts: its demos are paired by task
    unless `overrides` say otherwise."""
    torch.manual_seed(0)
    config = GenHypRLConfig(
        stage=stage,
        zoo_path=str(zoo),
        device="cpu",
        push_to_hub=False,
        **{**SMALL, "pairing": "task", **overrides},
    )
    return make_policy(config, ds_meta=LeRobotDatasetMetadata(repo_id, root=dataset_root))


def frame_batches(dataset_root, batch_size: int, seed: int = 0):
    """Random batches of the dataset's frames, holding the keys gen_hyprl reads from them (`episode_index`,
    `task`); skipping image decoding keeps hundreds of steps cheap (the CLI test runs lerobot-train's loader).
    """
    dataset = LeRobotDataset(REPO_ID, root=dataset_root)
    columns = dataset.hf_dataset.select_columns(["episode_index", "task_index"]).with_format("torch")[:]
    task_of_index = {int(index): task for task, index in dataset.meta.tasks["task_index"].items()}
    generator = torch.Generator().manual_seed(seed)
    while True:
        frames = torch.randint(len(columns["episode_index"]), (batch_size,), generator=generator)
        yield {
            "episode_index": columns["episode_index"][frames],
            "task": [task_of_index[int(i)] for i in columns["task_index"][frames]],
        }


def train(policy, dataset_root, steps: int, batch_size: int = 16) -> list[float]:
    """lerobot-train's update: forward, backward and a step of the stage's optimiser preset."""
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    losses = []
    for _, batch in zip(range(steps), frame_batches(dataset_root, batch_size), strict=False):
        policy.train()
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    return losses


def dataset_batch(dataset_root, size: int = 8) -> dict:
    dataset = LeRobotDataset(REPO_ID, root=dataset_root)
    return next(iter(torch.utils.data.DataLoader(dataset, batch_size=size, shuffle=True)))


def test_zoo_holds_checkpoints_of_one_architecture(zoo_root, tiny_dataset_root):
    zoo = PolicyZoo(zoo_root)
    assert zoo.architecture.dims == ZOO_DIMS and zoo.instructions == list(TINY_TASKS)
    entries = zoo.manifest.entries
    assert sorted({(e.instruction, e.seed, e.step) for e in entries}) == sorted(
        (t, s, n) for t in TINY_TASKS for s in (0, 1) for n in ZOO_STEPS
    )
    assert all(e.source == "bc" and e.success is None and e.task == e.instruction for e in entries)
    assert zoo.flat_parameters().shape == (len(entries), MLPShape(ZOO_DIMS).num_parameters)

    # Behaviour cloning learnt each task: a task's own policy imitates its demos better than the other task's.
    dataset = LeRobotDataset(REPO_ID, root=tiny_dataset_root)
    featurizer = ZooFeaturizer(zoo.architecture, zoo.input_mean, zoo.input_std)
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=len(dataset))))
    features = featurizer(batch)
    last = {e.instruction: zoo.load_weights(e) for e in entries if e.step == ZOO_STEPS[-1] and e.seed == 0}
    for task in TINY_TASKS:
        frames = torch.tensor([t == task for t in batch["task"]])
        errors = {
            other: (act(features[frames], w, zoo.architecture) - batch["action"][frames]).square().mean()
            for other, w in last.items()
        }
        assert errors[task] < 0.5 * min(v for k, v in errors.items() if k != task)


def test_bad_zoos_are_refused_with_clear_errors(zoo_root, tmp_path):
    copy = tmp_path / "zoo"
    shutil.copytree(zoo_root, copy)
    odd = PolicyZoo(copy).manifest.entries[3]
    save_file(weights_to_tensors(kaiming_rows(MLPShape((52, 8, 16, 4)))), str(copy / odd.file))
    with pytest.raises(ZooArchitectureError, match=rf"{odd.file}.*share the architecture"):
        PolicyZoo(copy).flat_parameters()
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        PolicyZoo(copy / "policies")
    with pytest.raises(FileNotFoundError, match="Hub dataset repo"):  # a repo id, fetched offline: not cached
        PolicyZoo("someone/missing_zoo")


@pytest.mark.parametrize("file", ["../../secret.safetensors", "/etc/passwd", "policies/../../x.safetensors"])
def test_manifest_paths_must_stay_inside_the_zoo(zoo_root, tmp_path, file):
    """A downloaded zoo cannot make the loader read a file outside its folder."""
    copy = tmp_path / "zoo"
    shutil.copytree(zoo_root, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["entries"][1]["file"] = file
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(UnsafeZooPathError, match=r"entries\[1\]\.file=.*relative path inside the zoo folder"):
        PolicyZoo(copy)


def test_manifest_path_through_a_link_out_of_the_zoo_is_refused(zoo_root, tmp_path):
    copy = tmp_path / "zoo"
    shutil.copytree(zoo_root, copy)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (copy / "policies" / "link").symlink_to(outside)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["entries"][0]["file"] = "policies/link/x.safetensors"
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(UnsafeZooPathError, match="outside the zoo folder"):
        PolicyZoo(copy)


def test_task_without_zoo_policies_is_a_clear_error(zoo_root, tiny_dataset_root, tmp_path):
    copy = tmp_path / "zoo"
    shutil.copytree(zoo_root, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["entries"] = [e for e in manifest["entries"] if e["instruction"] == TINY_TASKS[0]]
    (copy / "manifest.json").write_text(json.dumps(manifest))
    policy = make_gen_policy("autoencoder", copy, tiny_dataset_root)
    with pytest.raises(MissingZooTaskError, match=rf"no policy.*'{TINY_TASKS[1]}'"):
        policy.forward(dataset_batch(tiny_dataset_root))


def test_autoencoder_reconstructs_zoo_parameters(zoo_root, tiny_dataset_root):
    policy = make_gen_policy("autoencoder", zoo_root, tiny_dataset_root, autoencoder_lr=3e-3)
    # One step on a batch of lerobot-train's loader and preprocessor, then fast steps.
    preprocessor, _ = make_pre_post_processors(policy.config)
    loss, logs = policy.forward(preprocessor(dataset_batch(tiny_dataset_root)))
    assert torch.isfinite(loss) and logs["reconstruction_mse"] > 0
    losses = train(policy, tiny_dataset_root, steps=1200)
    assert losses[-1] < 0.01 * losses[0]

    zoo = PolicyZoo(zoo_root)
    parameters = zoo.flat_parameters()
    policy.eval()
    with torch.no_grad():
        latents = policy.autoencoder.encode(parameters)
        assert latents.shape == (
            len(parameters),
            2,
            SMALL["autoencoder_latent_dim"],
        )  # chunks: layer 0 | layers 1-2
        reconstruction = policy.autoencoder.decode(latents)
    zoo_mean = parameters.mean(0, keepdim=True).expand_as(parameters).contiguous()
    assert (reconstruction - parameters).norm() < 0.1 * parameters.norm()
    assert (reconstruction - parameters).norm() < 0.2 * (
        zoo_mean - parameters
    ).norm()  # each policy, not the mean
    # The decoded policies act like the zoo's.
    features = policy.featurizer(dataset_batch(tiny_dataset_root, size=24))
    group = torch.arange(24) % len(parameters)
    actions = {
        name: act(features, unflatten_weights(flat, zoo.architecture.shape), zoo.architecture, group)
        for name, flat in [("zoo", parameters), ("decoded", reconstruction), ("mean", zoo_mean)]
    }
    gap = (actions["decoded"] - actions["zoo"]).abs().mean()
    assert gap < 0.05 and gap < 0.2 * (actions["mean"] - actions["zoo"]).abs().mean()


def test_behaviour_embedding_pairs_trajectories_with_their_final_states(zoo_root, tiny_dataset_root):
    policy = make_gen_policy("embedding", zoo_root, tiny_dataset_root, embedding_lr=1e-3)
    losses = train(policy, tiny_dataset_root, steps=200)
    assert sum(losses[-10:]) < 0.2 * sum(losses[:10])
    _, logs = policy.forward(next(frame_batches(tiny_dataset_root, batch_size=32)))
    assert logs["n_episodes"] == 4 and logs["pairing_accuracy"] == 1.0
    assert policy.get_optim_params() == list(policy.behaviour.parameters())


def test_generator_output_decodes_to_runnable_policies(zoo_root, tiny_dataset_root):
    policy = make_gen_policy("hyplatent", zoo_root, tiny_dataset_root, num_sampled_policies=3)
    losses = train(policy, tiny_dataset_root, steps=4)
    assert all(torch.isfinite(torch.tensor(losses)))
    assert policy.config.seen_instructions == list(TINY_TASKS)
    policy.config.use_hypformer = False
    with pytest.raises(RuntimeError, match="HypFormer is not trained"):
        policy.sample_latents(TINY_TASKS[0], 1, use_hypformer=True, seed=0)

    weights = policy.policies_for(TINY_TASKS[0])
    check_weights_match(weights, MLPShape(ZOO_DIMS))
    assert all(w.shape[0] == 3 for w in weights)
    assert not torch.equal(
        flatten_weights(weights)[0], flatten_weights(weights)[1]
    )  # noise -> diverse policies

    batch = dataset_batch(tiny_dataset_root, size=5)
    policy.reset()
    actions = policy.select_action(batch)
    assert actions.shape == (5, 4) and torch.isfinite(actions).all() and actions.abs().max() <= 1
    # Rows run the policy of their episode number within their task, cycling through the sampled policies.
    slots = policy._policy_slots.tolist()
    for task in TINY_TASKS:
        mine = [slot for slot, t in zip(slots, batch["task"], strict=True) if t == task]
        assert mine == [k % 3 for k in range(len(mine))]
    assert len(policy._generated) == len(set(batch["task"]))  # decoded once per instruction, then cached
    torch.testing.assert_close(policy.select_action(batch), actions)  # same rollout: same policies


def test_hypformer_loss_falls(zoo_root, tiny_dataset_root):
    policy = make_gen_policy("hypformer", zoo_root, tiny_dataset_root)
    losses = train(policy, tiny_dataset_root, steps=300)
    assert sum(losses[-10:]) < 0.6 * sum(losses[:10])
    assert (
        not policy.generator.training
    )  # frozen stages stay in eval mode under lerobot-train's policy.train()


def test_unseen_task_uses_a_prompt_demonstration(zoo_root, tiny_dataset_root):
    policy = make_gen_policy("hyplatent", zoo_root, tiny_dataset_root)
    train(policy, tiny_dataset_root, steps=2)
    # Pretend only the first task was seen: the second then needs a prompt demonstration.
    policy.config.seen_instructions = [TINY_TASKS[0]]
    policy.seen_conditions = policy.seen_conditions[:1]
    with pytest.raises(KeyError, match="prompt demonstration"):
        policy.conditions_for(TINY_TASKS[1])
    policy.config.prompt_dataset_repo_id, policy.config.prompt_dataset_root = REPO_ID, str(tiny_dataset_root)
    episodes = policy._training_data().episodes
    rows = episodes.rows_of(TINY_TASKS[1])
    with torch.no_grad():  # one condition per prompt episode: tau_e = (h, v) of that episode
        h = policy.behaviour.embed_trajectory(episodes.trajectories[rows])
        v = policy.behaviour.embed_final_states(episodes.final_states[rows])
    conditions = policy.conditions_for(TINY_TASKS[1])
    assert conditions.shape == (2, 2 * SMALL["embedding_dim"])
    torch.testing.assert_close(conditions, torch.cat([h, v], dim=1))
    with pytest.raises(KeyError, match="no episode"):
        policy.conditions_for("stack the blocks")
    # Sampled policy k is generated from prompt episode k mod 2.
    policy.eval()
    latents = policy.sample_latents(TINY_TASKS[1], 4, use_hypformer=False, seed=3)
    normalized = policy.condition_normalizer.normalize(conditions)
    expected = policy.sample_generator(normalized[[0, 1, 0, 1]], 1, torch.Generator().manual_seed(3))[:, 0]
    torch.testing.assert_close(latents, expected)
    # Prompts take precedence over the stored condition of a seen task.
    policy.config.seen_instructions = list(TINY_TASKS)
    torch.testing.assert_close(policy.conditions_for(TINY_TASKS[1]), conditions)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("stage", "diffusion", "expected one of"),
        ("condition", "text", "expected one of"),
        ("num_sampled_policies", 0, ">= 1"),
        ("hypformer_num_heads", 3, "divisible"),
    ],
)
def test_bad_config_is_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        GenHypRLConfig(**{field: value})


@pytest.mark.slow
def test_train_all_stages_and_eval_on_metaworld_through_the_clis(metaworld_sac_zoo, tmp_path):
    """The paper's pipeline through the CLIs: a SAC zoo on Meta-World's state with each policy's own rollout
    -> four lerobot-train stages on those rollouts -> lerobot-eval in mw_multitask (state only), each sampled
    policy generated from a prompt demo recorded past success by lerobot-hyper-record."""
    from lerobot.scripts.lerobot_eval import main as eval_main
    from lerobot.scripts.lerobot_train import main as train_main

    from lerobot_hyper_envs.metaworld.record import main as record_main

    zoo = PolicyZoo(metaworld_sac_zoo)
    prompts = tmp_path / "prompts"
    run_cli(
        record_main,
        "--env.task=reach-v3",
        f"--dataset.root={prompts}",
        "--obs_type=agent_pos",
        "--full_state=true",
        "--episodes_per_task=2",
        "--post_success_steps=3",
        "--dataset.repo_id=local/prompts",
    )
    sizes = [f"--policy.{k}={json.dumps(v) if isinstance(v, list) else v}" for k, v in SMALL.items()]
    data = [
        f"--dataset.repo_id={zoo.manifest.rollouts_repo_id}",
        f"--dataset.root={zoo.rollouts_root}",
        "--batch_size=8",
        "--steps=6",
        "--save_freq=6",
        "--num_workers=0",
        "--policy.push_to_hub=false",
    ]
    previous = None
    for stage in ("autoencoder", "embedding", "hyplatent", "hypformer"):
        start = (
            [
                "--policy.type=gen_hyprl",
                f"--policy.zoo_path={metaworld_sac_zoo}",
                "--policy.device=cpu",
                *sizes,
            ]
            if previous is None
            else [f"--policy.path={previous}"]
        )
        run_cli(train_main, *start, f"--policy.stage={stage}", *data, f"--output_dir={tmp_path / stage}")
        previous = tmp_path / stage / "checkpoints" / "last" / "pretrained_model"
        config = json.loads((previous / "config.json").read_text())
        assert (config["stage"], config["pairing"], config["behaviour_condition"]) == (
            stage,
            "own_rollout",
            "trajectory_and_post_success",
        )

    out = tmp_path / "eval"
    run_cli(
        eval_main,
        f"--policy.path={previous}",
        "--policy.num_sampled_policies=2",
        "--policy.prompt_dataset_repo_id=local/prompts",
        f"--policy.prompt_dataset_root={prompts}",
        "--env.type=mw_multitask",
        "--env.task=reach-v3",
        "--env.obs_type=agent_pos",
        "--env.full_state=true",
        f"--env.episode_length={EVAL_STEPS}",
        "--env.observation_size=32",
        "--env.render_size=32",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        f"--output_dir={out}",
    )
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert [row["task_group"] for row in info["per_task"]] == ["reach-v3"]
    # Two sampled policies, one per prompt demo: two different rollouts.
    rewards = info["per_task"][0]["metrics"]["sum_rewards"]
    assert len(rewards) == 2 and rewards[0] != rewards[1]


def rollout_policy(stage: str, zoo_root, dataset_root=None, repo_id=None, **overrides):
    """A gen_hyprl on a zoo with rollouts, trained (by default) on that zoo's rollouts dataset."""
    zoo = PolicyZoo(zoo_root)
    return make_gen_policy(
        stage,
        zoo_root,
        dataset_root or zoo.rollouts_root,
        repo_id=repo_id or zoo.manifest.rollouts_repo_id,
        **{"pairing": "own_rollout", **overrides},
    )


def test_each_zoo_policy_trains_with_its_own_rollout(metaworld_sac_zoo):
    zoo = PolicyZoo(metaworld_sac_zoo)
    policy = rollout_policy("hyplatent", metaworld_sac_zoo)
    data = policy._training_data()
    owner = {e: row for row, entry in enumerate(zoo.manifest.entries) for e in entry.rollout_episodes}
    rows = torch.arange(len(data.episodes.instructions))
    expected = torch.tensor([owner[int(e)] for e in data.episodes.episode_index])
    assert torch.equal(data.policy_rows(rows), expected)
    assert torch.equal(data.policy_rows(rows.flip(0)), expected.flip(0))
    # Within a task, every policy has its own condition (tau_e of its own rollout), not the task's.
    assert policy._episode_conditions.shape == (len(rows), 2 * SMALL["embedding_dim"])
    assert len(torch.unique(policy._episode_conditions, dim=0)) == len(rows)
    batch = {"episode_index": data.episodes.episode_index.repeat(2), "task": data.episodes.instructions * 2}
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    for _ in range(3):
        loss, logs = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        assert torch.isfinite(loss)
    assert policy.config.seen_instructions == zoo.instructions


def test_own_rollout_pairing_needs_a_zoo_with_rollouts(zoo_root, tiny_dataset_root):
    policy = make_gen_policy("autoencoder", zoo_root, tiny_dataset_root, pairing="own_rollout")
    with pytest.raises(ValueError, match="records no rollouts of its policies.*--policy.pairing=task"):
        policy.forward(next(frame_batches(tiny_dataset_root, batch_size=4)))


def test_own_rollout_pairing_refuses_episodes_its_policies_did_not_produce(metaworld_sac_zoo, tmp_path):
    """Episodes with the rollouts' tasks, indices and states but other actions are not the zoo's rollouts."""
    zoo = PolicyZoo(metaworld_sac_zoo)
    rollouts = LeRobotDataset(zoo.manifest.rollouts_repo_id, root=zoo.rollouts_root)
    keys = ["observation.state", "observation.environment_state", "action"]
    features = {key: rollouts.meta.features[key] for key in keys}
    other = LeRobotDataset.create(
        repo_id="local/other",
        fps=rollouts.meta.fps,
        root=tmp_path / "other",
        features=features,
        use_videos=False,
    )
    frames = rollouts.hf_dataset.with_format("numpy")[:]
    tasks = {int(i): task for task, i in rollouts.meta.tasks["task_index"].items()}
    for episode in range(rollouts.meta.total_episodes):
        for row in np.flatnonzero(frames["episode_index"] == episode):
            frame = {key: frames[key][row] for key in keys}
            frame["action"] = np.clip(frame["action"] + 0.1, -1, 1).astype(np.float32)
            other.add_frame({**frame, "task": tasks[int(frames["task_index"][row])]})
        other.save_episode()
    other.finalize()
    policy = rollout_policy(
        "autoencoder", metaworld_sac_zoo, dataset_root=tmp_path / "other", repo_id="local/other"
    )
    with pytest.raises(
        ValueError, match=r"Episode \d+ of dataset local/other was not produced by .*actions differ"
    ):
        policy.forward({"episode_index": torch.tensor([0]), "task": [zoo.manifest.entries[0].instruction]})


@pytest.mark.parametrize("weight", [0.0, 1000.0])
def test_hyplatent_is_eqs_3_to_5_unless_the_authors_mse_term_is_switched_on(
    zoo_root, tiny_dataset_root, weight
):
    policy = make_gen_policy("hyplatent", zoo_root, tiny_dataset_root, generator_reconstruction_weight=weight)
    policy.train()
    loss, logs = policy.forward(
        next(frame_batches(tiny_dataset_root, batch_size=8))
    )  # a discriminator step too
    expected = (
        logs["generator_adversarial"]
        + 1e3 * logs["auxiliary"]
        + logs["discriminator"]
        + weight * logs["generator_reconstruction"]
    )
    assert loss.item() == pytest.approx(expected, rel=1e-5) and logs["generator_reconstruction"] > 0
    # Q, the auxiliary head reconstructing tau_e, is a 2-layer MLP.
    linears = [m for m in policy.discriminator.auxiliary_head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [
        (SMALL["discriminator_hidden_dims"][-1], SMALL["auxiliary_hidden_dims"][0]),
        (SMALL["auxiliary_hidden_dims"][0], 2 * SMALL["embedding_dim"]),
    ]


@pytest.mark.parametrize(
    ("behaviour_condition", "dim"), [("trajectory_and_post_success", 16), ("trajectory", 8)]
)
def test_the_condition_is_h_and_v_or_h_alone(zoo_root, tiny_dataset_root, behaviour_condition, dim):
    policy = make_gen_policy(
        "hyplatent", zoo_root, tiny_dataset_root, behaviour_condition=behaviour_condition
    )
    train(policy, tiny_dataset_root, steps=1)
    data = policy._training_data()
    with torch.no_grad():
        h = policy.behaviour.embed_trajectory(data.episodes.trajectories)
        v = policy.behaviour.embed_final_states(data.episodes.final_states)
    raw = torch.cat([h, v], dim=1) if dim == 16 else h
    assert (
        policy.seen_conditions.shape == (len(TINY_TASKS), dim)
        and policy.generator.lift.in_features == 8 + dim
    )
    torch.testing.assert_close(policy._episode_conditions, policy.condition_normalizer.normalize(raw))


def test_a_hub_zoo_is_pinned_to_the_commit_it_was_read_at(zoo_root, tiny_dataset_root, tmp_path):
    """A zoo given as a Hub repo id is read from huggingface_hub's cache (offline here) and its commit is
    stored in the checkpoint's config, so later stages and reloads read the same files."""
    from huggingface_hub import constants

    commit = "0123456789abcdef0123456789abcdef01234567"
    repo = Path(constants.HF_HUB_CACHE) / "datasets--lerobot-hyper-tests--pinned_zoo"
    shutil.rmtree(repo, ignore_errors=True)
    shutil.copytree(zoo_root, repo / "snapshots" / commit)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(commit)
    try:
        policy = make_gen_policy("autoencoder", "lerobot-hyper-tests/pinned_zoo", tiny_dataset_root)
        assert policy.config.zoo_revision == commit
        policy.save_pretrained(tmp_path / "checkpoint")
        assert json.loads((tmp_path / "checkpoint" / "config.json").read_text())["zoo_revision"] == commit
        loss, _ = policy.forward(
            next(frame_batches(tiny_dataset_root, batch_size=4))
        )  # reads the pinned files
        assert torch.isfinite(loss)
    finally:
        shutil.rmtree(repo)
