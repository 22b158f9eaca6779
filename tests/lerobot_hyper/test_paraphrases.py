"""Language variation (DeTaCH Sec. 4.4, Table 4): the shipped Meta-World paraphrases, training draws per
sample, evaluation on unseen paraphrases through lerobot-eval, and the generated-parameter manifold recipe
(Fig. 3 / 4)."""

import importlib.util
import json
import os
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import REPO_ROOT, SMALL_DETACH_OVERRIDES, TINY_TASKS, make_tiny_dataset
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.metaworld import TASK_DESCRIPTIONS

import lerobot_policy_hyper  # noqa: F401
from lerobot_hyper.paraphrases import ParaphraseSampler, load_paraphrase_set, normalized
from lerobot_hyper.target_mlp import run_target_mlp
from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig
from lerobot_hyper_envs.metaworld.env import MetaworldTaskEnv
from lerobot_hyper_envs.metaworld.splits import MT50
from lerobot_policy_hyper.detach.configuration_detach import DetachConfig
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy

RECIPE = REPO_ROOT / "recipes" / "detach_parameter_manifold.py"
BIN = Path(sys.executable).parent
FIELD = "--policy.train_paraphrases"
STATE_FEATURES = {"observation.state": PolicyFeature(FeatureType.STATE, (4,))}
ACTION_FEATURES = {"action": PolicyFeature(FeatureType.ACTION, (4,))}


def shipped() -> dict:
    text = files("lerobot_hyper_envs.metaworld").joinpath("paraphrases.json").read_text("utf-8")
    return json.loads(text)["tasks"]


def test_every_mt50_task_has_20_training_and_5_unseen_paraphrases_of_lerobots_instruction():
    tasks = shipped()
    assert sorted(tasks) == sorted(MT50)
    for task, entry in tasks.items():
        assert entry["instruction"] == TASK_DESCRIPTIONS[task], task
        assert len(entry["train"]) >= 20 and len(entry["unseen"]) >= 5, task


def test_no_paraphrase_repeats_an_instruction_or_another_paraphrase():
    # Compared after case folding and dropping punctuation: "Open the drawer." repeats "open the drawer".
    instructions = {normalized(TASK_DESCRIPTIONS[task]): task for task in MT50}
    owner = {}
    for task, entry in shipped().items():
        for split in ("train", "unseen"):
            for text in entry[split]:
                key = normalized(text)
                assert key not in instructions, f"{task} {split} {text!r}: {instructions[key]}'s instruction"
                assert key not in owner, f"{task} {split} {text!r} repeats {owner[key]}"
                owner[key] = f"{task} ({split})"  # train and unseen of one task are disjoint too


def test_paraphrases_vary_the_wording():
    # A.9.9: verbs, object words and sentence structure vary. Per task, the paraphrases start with many
    # different words, and most use words the instruction does not.
    for task, entry in shipped().items():
        texts = entry["train"] + entry["unseen"]
        assert len({normalized(t).split()[0] for t in texts}) >= 8, task
        original = set(normalized(entry["instruction"]).split())
        assert sum(bool(set(normalized(t).split()) - original) for t in texts) >= 0.8 * len(texts), task


def test_tasks_sharing_an_instruction_share_one_training_pool():
    paraphrases = load_paraphrase_set("metaworld", FIELD)
    tasks = shipped()
    # LeRobot 0.4 describes push-v3 and push-back-v3 with the same sentence: a frame cannot tell them apart.
    assert TASK_DESCRIPTIONS["push-v3"] == TASK_DESCRIPTIONS["push-back-v3"]
    pool = paraphrases.training_pool(TASK_DESCRIPTIONS["push-v3"], FIELD)
    assert pool == (TASK_DESCRIPTIONS["push-v3"], *tasks["push-back-v3"]["train"], *tasks["push-v3"]["train"])
    reach = paraphrases.training_pool(TASK_DESCRIPTIONS["reach-v3"], FIELD)
    assert reach == (TASK_DESCRIPTIONS["reach-v3"], *tasks["reach-v3"]["train"])
    assert not set(reach) & set(tasks["reach-v3"]["unseen"])


def test_the_wheel_ships_the_paraphrases(tmp_path):
    import shutil
    import zipfile

    # Built from a copy of the package sources, so the build leaves nothing in the repository.
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO_ROOT / name, source / name)
    for folder in ("lerobot_hyper", "policies", "envs"):
        shutil.copytree(REPO_ROOT / folder, source / folder, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(source),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("lerobot_policy_hyper-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        assert json.loads(archive.read("lerobot_hyper_envs/metaworld/paraphrases.json"))["tasks"] == shipped()


def write_set(path: Path, tasks: dict) -> Path:
    path.write_text(json.dumps({"tasks": tasks}))
    return path


TINY_SET = {
    "reach": {
        "instruction": TINY_TASKS[0],
        "train": ["touch the red goal", "move to the red target"],
        "unseen": ["go to the crimson goal"],
    },
    "push": {
        "instruction": TINY_TASKS[1],
        "train": [
            "shove the puck to the goal",
            "slide the puck to the target",
            "move the puck onto the goal",
        ],
        "unseen": ["nudge the puck to the goal"],
    },
}


@pytest.mark.parametrize(
    "tasks, message",
    [
        (
            {**TINY_SET, "push": {**TINY_SET["push"], "train": ["Touch the red goal."]}},
            r"push's train paraphrase 'Touch the red goal\.' repeats reach \(train\)'s",
        ),
        (
            {**TINY_SET, "push": {**TINY_SET["push"], "unseen": ["Shove the puck to the goal!"]}},
            r"push's unseen paraphrase .* repeats push \(train\)'s",
        ),
        (
            {**TINY_SET, "push": {**TINY_SET["push"], "train": ["Reach the red goal"]}},
            r"push \(train\) has a paraphrase equal to the instruction of reach",
        ),
        ({"reach": {"instruction": "x", "train": "not a list", "unseen": []}}, r"task 'reach' must be"),
        ({"reach": {"instruction": "x", "train": [""], "unseen": []}}, r"task 'reach' holds an empty"),
    ],
)
def test_a_set_that_repeats_or_is_malformed_is_rejected(tmp_path, tasks, message):
    with pytest.raises(ValueError, match=message):
        load_paraphrase_set(str(write_set(tmp_path / "set.json", tasks)), FIELD)


def test_a_missing_set_names_the_option_and_the_shipped_sets(tmp_path):
    with pytest.raises(FileNotFoundError, match=rf"{FIELD}='/nowhere.json' .* \(metaworld\)"):
        load_paraphrase_set("/nowhere.json", FIELD)


@pytest.fixture
def tiny_set(tmp_path) -> str:
    return str(write_set(tmp_path / "tiny.json", TINY_SET))


def test_sampler_draws_every_pool_member_uniformly_and_reproducibly(tiny_set):
    sampler = ParaphraseSampler(load_paraphrase_set(tiny_set, FIELD), FIELD)
    instructions, inverse = list(TINY_TASKS), torch.arange(4000) % 2
    torch.manual_seed(0)
    drawn = sampler(instructions, inverse)
    torch.manual_seed(0)
    assert sampler(instructions, inverse) == drawn
    for task_index, entry in enumerate(TINY_SET.values()):
        mine = [text for text, u in zip(drawn, inverse.tolist(), strict=True) if u == task_index]
        pool = [entry["instruction"], *entry["train"]]
        counts = np.array([mine.count(text) for text in pool])
        assert counts.sum() == len(mine), "every draw comes from the sample's own pool, never from unseen"
        assert np.abs(counts / len(mine) - 1 / len(pool)).max() < 0.04, counts


def test_bounded_sampler_keeps_k_paraphrases_per_instruction_and_uniform_draws(tiny_set):
    sampler = ParaphraseSampler(load_paraphrase_set(tiny_set, FIELD), FIELD, per_batch=2)
    torch.manual_seed(0)
    inverse = torch.arange(64) % 2
    counts = {}
    for _ in range(400):
        drawn = sampler(list(TINY_TASKS), inverse)
        for u in (0, 1):
            assert len({text for text, i in zip(drawn, inverse.tolist(), strict=True) if i == u}) <= 2
        for text in drawn[1::2]:  # samples of the second instruction (pool of 4)
            counts[text] = counts.get(text, 0) + 1
    frequencies = np.array(list(counts.values())) / sum(counts.values())
    assert len(counts) == 4 and np.abs(frequencies - 0.25).max() < 0.02, counts


def test_an_instruction_outside_the_set_names_itself_and_the_option(tiny_set):
    sampler = ParaphraseSampler(load_paraphrase_set(tiny_set, FIELD), FIELD)
    with pytest.raises(ValueError, match=rf"{FIELD}: the instruction 'open the door' is not in"):
        sampler(["open the door"], torch.zeros(3, dtype=torch.long))


def state_policy(**overrides) -> DetachPolicy:
    config = {
        **SMALL_DETACH_OVERRIDES,
        "chunk_size": 1,
        "n_action_steps": 1,
        "input_features": dict(STATE_FEATURES),
        "output_features": dict(ACTION_FEATURES),
        **overrides,
    }
    return DetachPolicy(DetachConfig(**config))


def state_batch(batch_size=32, seed=0) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {
        "observation.state": torch.randn(batch_size, 4, generator=g),
        "action": torch.randn(batch_size, 4, generator=g),
        "task": [TINY_TASKS[i % 2] for i in range(batch_size)],
    }


@pytest.mark.parametrize("hypernetwork", ["detach", "monolithic"])
def test_training_forward_paraphrases_and_acting_does_not(tiny_set, hypernetwork):
    torch.manual_seed(0)
    policy = state_policy(train_paraphrases=tiny_set, hypernetwork=hypernetwork)
    batch = state_batch(batch_size=64)
    policy.train()
    torch.manual_seed(1)
    loss, info = policy.forward(batch)
    assert info["n_instructions"] == 7  # 32 draws each from pools of 3 and 4 strings: all of them
    torch.manual_seed(1)
    assert torch.equal(policy.forward(batch)[0], loss), "the same seed draws the same paraphrases"
    policy.requires_grad_(False)  # frozen, as an adapter policy's base: its adapters follow the instructions
    assert policy.forward(batch)[1]["n_instructions"] == 2
    policy.requires_grad_(True).eval()
    assert policy.forward(batch)[1]["n_instructions"] == 2
    policy.select_action({key: value for key, value in batch.items() if key != "action"})
    assert len(policy._generated) == 2, "acting generates for the instructions it is given only"


def test_bounded_paraphrases_bound_the_instructions_a_batch_generates(tiny_set):
    policy = state_policy(train_paraphrases=tiny_set, train_paraphrases_per_batch=1).train()
    assert policy.forward(state_batch())[1]["n_instructions"] == 2
    with pytest.raises(ValueError, match="train_paraphrases_per_batch needs train_paraphrases"):
        state_policy(train_paraphrases_per_batch=2)
    with pytest.raises(ValueError, match="train_paraphrases_per_batch=0 must be >= 1"):
        state_policy(train_paraphrases=tiny_set, train_paraphrases_per_batch=0)


def test_a_dataset_instruction_outside_the_set_fails_before_training(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    make_tiny_dataset(tmp_path / "data", with_image=False)
    meta = LeRobotDatasetMetadata("local/tiny", root=tmp_path / "data")
    config = DetachConfig(
        **{**SMALL_DETACH_OVERRIDES, "chunk_size": 1, "n_action_steps": 1}, train_paraphrases="metaworld"
    )
    with pytest.raises(
        ValueError,
        match=rf"{FIELD}: the instruction '{TINY_TASKS[0]}' is not in the "
        r"paraphrase set 'metaworld'",
    ):
        make_policy(config, ds_meta=meta)


def test_acting_from_a_checkpoint_does_not_need_its_paraphrase_file(tmp_path, tiny_set):
    policy = state_policy(train_paraphrases=tiny_set)
    policy.save_pretrained(tmp_path / "ckpt")
    Path(tiny_set).unlink()
    loaded = DetachPolicy.from_pretrained(tmp_path / "ckpt")
    observation = {"observation.state": torch.randn(2, 4), "task": list(TINY_TASKS)}
    torch.testing.assert_close(loaded.select_action(observation), policy.select_action(observation))


def test_monolithic_per_instruction_weights_compute_its_actions():
    # The recipe compares the monolithic baseline through these weights: they must be the MLP it acts with.
    torch.manual_seed(0)
    policy = state_policy(hypernetwork="monolithic").eval()
    observation = {"observation.state": torch.randn(6, 4), "task": [TINY_TASKS[i % 2] for i in range(6)]}
    group = torch.arange(6) % 2
    weights = policy.observation_mlp_weights(list(TINY_TASKS))
    assert weights[0].shape[-1] == policy.observation_encoder.feature_dim + 1
    assert not torch.equal(weights[0][0], weights[0][1]) and torch.equal(weights[1][0], weights[1][1])
    features = policy.observation_encoder(observation)
    expected = policy.predict_action_chunk(observation)[:, 0]
    torch.testing.assert_close(run_target_mlp(features, weights, group, "relu"), expected)


def test_env_gives_unseen_paraphrase_seed_mod_n_and_the_original_by_default():
    unseen = shipped()["reach-v3"]["unseen"]
    env = MetaworldTaskEnv("reach-v3", obs_type="agent_pos", instruction_type="unseen_paraphrase")
    for seed in (1000, 1003, 1007, 12):
        env.reset(seed=seed)
        assert env.task_description == unseen[seed % len(unseen)]
    env.reset()
    assert env.task_description == unseen[(12 + 1) % len(unseen)], "an unseeded episode takes the next one"
    env.close()
    original = MetaworldTaskEnv("reach-v3", obs_type="agent_pos")
    original.reset(seed=3)
    assert original.task_description == TASK_DESCRIPTIONS["reach-v3"]
    original.close()


def test_env_config_passes_the_instruction_type_to_every_sub_env():
    config = MetaworldMultitaskEnvConfig(
        task="reach-v3", obs_type="agent_pos", instruction_type="unseen_paraphrase"
    )
    assert config.env_kwargs("reach-v3")["instruction_type"] == "unseen_paraphrase"
    from lerobot.envs import factory

    vector_env = factory.make_env(config, n_envs=3)["reach-v3"][0]  # as lerobot-eval builds its envs
    vector_env.reset(seed=[1000, 1001, 1002])
    assert list(vector_env.call("task_description")) == shipped()["reach-v3"]["unseen"][:3]
    vector_env.close()
    with pytest.raises(
        ValueError,
        match=r"--env.instruction_type='paraphrase': expected one of original, "
        "unseen_paraphrase",
    ):
        MetaworldMultitaskEnvConfig(task="reach-v3", instruction_type="paraphrase")


# ---- through the real CLIs -----------------------------------------------------------------------------

E2E_TASKS = ("reach-v3", "push-v3")
# lerobot-eval, recording the `task` strings the detach policy is given (first argument: the JSON to write).
RECORDING_EVAL = """
import json, sys
from lerobot.scripts.lerobot_eval import main
from lerobot_policy_hyper.detach.modeling_detach import DetachPolicy
received, act = [], DetachPolicy.predict_action_chunk
def recording(self, batch, **kwargs):
    received.append(list(batch["task"]))
    return act(self, batch, **kwargs)
DetachPolicy.predict_action_chunk = recording
out = sys.argv.pop(1)
try:
    main()
finally:
    open(out, "w").write(json.dumps(received))
"""


def run(*args) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run([str(a) for a in args], capture_output=True, text=True, env=env)
    assert result.returncode == 0, f"{args[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
    return result.stdout + result.stderr


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, Path]:
    """State-only demos of two tasks; a tiny detach and a tiny monolithic baseline trained on them with
    per-sample paraphrases by lerobot-train."""
    out = tmp_path_factory.mktemp("paraphrases")
    run(
        BIN / "lerobot-hyper-record",
        f"--env.task={','.join(E2E_TASKS)}",
        "--episodes_per_task=1",
        "--obs_type=agent_pos",
        "--full_state=true",
        f"--dataset.root={out / 'data'}",
        "--dataset.repo_id=local/paraphrases",
        "--seed=0",
    )
    sizes = {**SMALL_DETACH_OVERRIDES, "chunk_size": 1, "n_action_steps": 1}
    flags = [f"--policy.{k}={v}" for k, v in sizes.items()]
    checkpoints = {}
    for hypernetwork in ("detach", "monolithic"):
        run(
            BIN / "lerobot-train",
            "--policy.type=detach",
            *flags,
            f"--policy.hypernetwork={hypernetwork}",
            "--policy.train_paraphrases=metaworld",
            "--policy.push_to_hub=false",
            "--dataset.repo_id=local/paraphrases",
            f"--dataset.root={out / 'data'}",
            "--batch_size=16",
            "--steps=3",
            "--save_freq=3",
            "--num_workers=0",
            "--wandb.enable=false",
            f"--output_dir={out / hypernetwork}",
        )
        checkpoints[hypernetwork] = out / hypernetwork / "checkpoints" / "last" / "pretrained_model"
        config = json.loads((checkpoints[hypernetwork] / "config.json").read_text())
        assert config["train_paraphrases"] == "metaworld"
    return checkpoints


@pytest.mark.slow
def test_lerobot_eval_gives_the_policy_the_unseen_paraphrases(trained, tmp_path):
    script = tmp_path / "recording_eval.py"
    script.write_text(RECORDING_EVAL)
    run(
        sys.executable,
        script,
        tmp_path / "received.json",
        f"--policy.path={trained['detach']}",
        "--env.type=mw_multitask",
        f"--env.task={','.join(E2E_TASKS)}",
        "--env.obs_type=agent_pos",
        "--env.full_state=true",
        "--env.instruction_type=unseen_paraphrase",
        "--env.episode_length=2",
        "--eval.n_episodes=5",
        "--eval.batch_size=5",
        "--seed=1000",
        "--policy.device=cpu",
        f"--output_dir={tmp_path / 'eval'}",
    )
    received = json.loads((tmp_path / "received.json").read_text())
    assert len(received) == 2 * len(E2E_TASKS), "2 steps of one batch of 5 episodes per task"
    for task, steps in zip(E2E_TASKS, (received[:2], received[2:]), strict=True):
        # Episode i is seeded 1000 + i and gets unseen paraphrase (1000 + i) mod 5 = i, at every step.
        assert steps == [shipped()[task]["unseen"]] * 2, task
    eval_info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert eval_info["overall"]["n_episodes"] == 5 * len(E2E_TASKS)


def recipe_module():
    spec = importlib.util.spec_from_file_location("manifold", RECIPE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_manifold_metrics_tell_clustered_from_instruction_blind_weights():
    metrics = recipe_module().manifold_metrics
    rng = np.random.default_rng(0)
    tasks = [t for t in ("a", "b", "c") for _ in range(8)]
    kinds = (["instruction"] + ["train"] * 5 + ["unseen"] * 2) * 3
    centres = {"a": 0.0, "b": 5.0, "c": -5.0}
    clustered = np.stack([centres[t] + 0.1 * rng.standard_normal(20) for t in tasks])
    result = metrics(clustered, tasks, kinds)
    assert result["nn_accuracy"] == 1.0 and result["nn_accuracy_unseen"] == 1.0
    assert result["across_over_within"] > 10
    blind = 3.0 + 0.1 * rng.standard_normal((24, 20))  # weights that ignore the task
    result = metrics(blind, tasks, kinds)
    assert result["nn_accuracy"] < 0.7 and result["across_over_within"] == pytest.approx(1.0, abs=0.1)
    assert result["across_over_norm"] < 0.05


@pytest.mark.slow
def test_manifold_recipe_plots_and_scores_each_checkpoint(trained, tmp_path):
    output = tmp_path / "results" / "manifold.png"
    printed = run(
        sys.executable,
        RECIPE,
        "--checkpoints",
        trained["detach"],
        trained["monolithic"],
        "--labels",
        "detach",
        "monolithic",
        f"--tasks={','.join(E2E_TASKS)}",
        f"--output={output}",
    )
    assert output.stat().st_size > 10_000
    summary = json.loads(output.with_suffix(".json").read_text())
    counts = {task: 1 + len(shipped()[task]["train"]) + len(shipped()[task]["unseen"]) for task in E2E_TASKS}
    assert len(summary["points"]) == sum(counts.values())
    labels = [panel["label"] for panel in summary["panels"]]
    assert labels == ["text embedding (minilm)", "detach", "monolithic"]
    for panel in summary["panels"]:
        assert len(panel["xy"]) == len(summary["points"]) and np.isfinite(panel["xy"]).all()
        assert f"{panel['label']:<44} {100 * panel['metrics']['nn_accuracy']:>7.1f}%" in printed
    text, detach, monolithic = (panel["metrics"] for panel in summary["panels"])
    # The frozen encoder tells these two tasks' phrasings apart, and both policies' weights differ between
    # instructions, as MLPs of the same shape.
    assert text["nn_accuracy"] > 0.9
    assert detach["across_task_distance"] > 0 and monolithic["across_task_distance"] > 0
    hidden = SMALL_DETACH_OVERRIDES["target_hidden_dim"]
    assert monolithic["dim"] == detach["dim"] and detach["dim"] > hidden * (hidden + 1)
