"""The full-scale recipes of the LIBERO, Meta-World ML45 and SIMPLER-style runs, each run end to end at a tiny
size."""

import json
import os
import subprocess
from pathlib import Path

import pytest
from conftest import REPO_ROOT

RECIPES = REPO_ROOT / "recipes"


def run_recipe(name: str, out: Path, **sizes) -> str:
    env = {
        **os.environ,
        "OUT": str(out),
        "DEVICE": "cpu",
        "SMALL": "1",
        **{k: str(v) for k, v in sizes.items()},
    }
    result = subprocess.run(["bash", str(RECIPES / name)], capture_output=True, text=True, env=env)
    assert result.returncode == 0, f"{name} failed:\n{result.stdout[-4000:]}\n{result.stderr[-6000:]}"
    return result.stdout


@pytest.mark.slow
@pytest.mark.libero
def test_detach_libero90_recipe(libero_replayed, tmp_path):
    root, _, _ = libero_replayed
    printed = run_recipe(
        "detach_libero90.sh",
        tmp_path,
        DATASET_REPO_ID="local/libero_test",
        DATASET_ROOT=root,
        WRIST_KEY="observation.images.image2",
        TRAIN_EPISODES="all",
        TRAIN_TASK_IDS="[0]",
        HELD_OUT_TASK_IDS="[0]",
        STEPS=2,
        BATCH_SIZE=4,
        EVAL_EPISODES=1,
        EPISODE_LENGTH=4,
        ADAPT_STEPS=2,
        NUM_WORKERS=0,
    )
    assert printed.count("overall success rate:") == 2  # training tasks, then the adapted held-out task
    assert (tmp_path / "adapted" / "task0" / "pretrained_model" / "model.safetensors").is_file()


@pytest.mark.libero
def test_libero90_split_is_the_papers():
    from lerobot_hyper_envs.libero.splits import split_task_ids

    held_out = split_task_ids("held_out")
    assert held_out == [6, 7, 8, 9, 10, 21, 26, 33, 48, 74]
    assert len(split_task_ids("train")) == 80 and not set(held_out) & set(split_task_ids("train"))


@pytest.mark.libero
def test_libero90_split_refuses_a_dataset_not_in_task_order(libero_replayed):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from lerobot_hyper_envs.libero.splits import split_episodes

    meta = LeRobotDatasetMetadata("local/libero_test", root=libero_replayed[0])
    with pytest.raises(ValueError, match="has 2 episodes; expected 90 tasks x --episodes_per_task=50"):
        split_episodes(meta, "train")


@pytest.mark.slow
def test_detach_metaworld_ml45_recipe(tmp_path):
    printed = run_recipe(
        "detach_metaworld_ml45.sh",
        tmp_path,
        TRAIN_TASKS="reach-v3",
        TEST_TASKS="reach-v3",
        EPISODES=1,
        K_SHOT=1,
        STEPS=2,
        BATCH_SIZE=4,
        ADAPT_STEPS=2,
        EVAL=0,
        IMAGE_SIZE=32,
        NUM_WORKERS=0,
    )
    assert "lerobot-eval skipped (EVAL=0)" in printed
    assert (tmp_path / "adapted" / "reach-v3" / "pretrained_model" / "model.safetensors").is_file()


def split_results(results: Path, base: str, method: str, seed: int, split: str) -> dict:
    return json.loads((results / base / method / f"seed{seed}" / split / "eval_info.json").read_text())


@pytest.mark.slow
@pytest.mark.maniskill
def test_hyper_lora_simpler_recipe(tmp_path):
    """The whole recipe at a tiny size: record demos, pretrain the base, train Hyper-LoRA on the target task
    for two seeds, lerobot-eval each adapter on the training and the held-out split in ManiSkill (the frozen
    base's rows run the same shared commands in the domain-adaptation test below).
    """
    results = tmp_path / "results"
    printed = run_recipe(
        "hyper_lora_simpler.sh",
        tmp_path,
        RESULTS=results,
        SOURCE_TASKS="PickCube-v1",
        TARGET_TRAIN_TASKS="PushCube-v1",
        TARGET_HELDOUT_TASKS="PullCube-v1",
        EPISODES=1,
        BASE_STEPS=2,
        ADAPT_STEPS=2,
        CURVE_EVERY=0,
        BATCH_SIZE=4,
        EVAL_EPISODES=1,
        EPISODE_LENGTH=5,
        SEEDS="1000 1001",
        METHODS="hyper_lora_tf_dropout",
    )
    for seed in (1000, 1001):
        for split, task in (("train_tasks", "PushCube-v1"), ("heldout_tasks", "PullCube-v1")):
            info = split_results(results, "detach", "hyper_lora_tf_dropout", seed, split)
            assert [row["task_group"] for row in info["per_task"]] == [task]
            assert info["overall"]["n_episodes"] == 1
    checkpoint = (
        tmp_path
        / "train"
        / "detach"
        / "hyper_lora_tf_dropout"
        / "seed1000"
        / "checkpoints"
        / "last"
        / "pretrained_model"
    )
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "hyper_lora" and config["text_encoder"] == "minilm"
    assert "hyper_lora_tf_dropout" in printed  # the printed table has a row per method


@pytest.mark.slow
def test_hyper_lora_domain_adaptation_recipe(tmp_path):
    """Meta-World state-only domain adaptation at a tiny size: the frozen base, MT-LoRA at the matched rank
    and Hyper-LoRA on it, each evaluated on the training, held-out and paraphrased splits, with a learning
    curve (its last point is the training split's result)."""
    results = tmp_path / "results"
    printed = run_recipe(
        "hyper_lora_domain_adaptation.sh",
        tmp_path,
        RESULTS=results,
        BASES="detach",
        SOURCE_TASKS="reach-v3",
        TARGET_TRAIN_TASKS="drawer-close-v3,button-press-v3",
        TARGET_HELDOUT_TASKS="window-close-v3",
        SOURCE_EPISODES=1,
        TARGET_EPISODES=1,
        BASE_STEPS=4,
        ADAPT_STEPS=4,
        CURVE_EVERY=2,
        EVAL_EPISODES=2,
        SEEDS=1000,
        METHODS="pretrained mt_lora_matched hyper_lora_tf",
    )
    for method in ("pretrained", "mt_lora_matched", "hyper_lora_tf"):
        info = split_results(results, "detach", method, 1000, "heldout_tasks")
        assert [row["task_group"] for row in info["per_task"]] == ["window-close-v3"]
        assert (
            split_results(results, "detach", method, 1000, "train_tasks_paraphrased")["overall"]["n_episodes"]
            == 4
        )
    match = json.loads((results / "detach" / "parameter_match.json").read_text())
    assert abs(match["relative_difference"]) <= 0.1
    assert (
        match["mt_lora_trainable_parameters"]
        == json.loads(
            (results / "detach" / "mt_lora_matched" / "seed1000" / "trainable_parameters.json").read_text()
        )["trainable_parameters"]
    )
    frozen = json.loads(
        (results / "detach" / "pretrained" / "seed1000" / "trainable_parameters.json").read_text()
    )
    assert frozen["trainable_parameters"] == 0 and frozen["total_parameters"] > 0
    curve = results / "detach" / "hyper_lora_tf" / "seed1000" / "learning_curve"
    assert [p.name for p in curve.iterdir()] == ["step2"]
    assert "mt_lora_matched" in printed


@pytest.mark.slow
def test_make_demo_default_shows_a_working_policy(tmp_path):
    """`make demo` as a newcomer runs it first (its recipe at its default sizes, in the set-up's LeRobot 0.7
    venv): it must print a success rate that shows the trained policy works in the simulator, >= 80 % over
    its 10 episodes per task."""
    import re

    venv = REPO_ROOT / ".venv07"
    assert (venv / "bin" / "lerobot-train").is_file(), f"{venv} is missing: run `make setup`"
    env = {**os.environ, "OUT": str(tmp_path), "VENV": str(venv)}
    result = subprocess.run(
        ["bash", str(RECIPES / "detach_metaworld.sh")], capture_output=True, text=True, env=env
    )
    assert result.returncode == 0, f"{result.stdout[-4000:]}\n{result.stderr[-6000:]}"
    per_task = re.findall(r"^(\S+)\s+success\s+([\d.]+)% \((\d+)/(\d+)\)$", result.stdout, re.M)
    assert [task for task, *_ in per_task] == ["drawer-close-v3", "button-press-topdown-v3"]
    assert all(int(episodes) >= 10 for *_, episodes in per_task)
    overall = float(re.search(r"overall success rate: ([\d.]+)%", result.stdout).group(1))
    assert overall >= 80.0, result.stdout[-2000:]


@pytest.mark.slow
def test_detach_mt10_and_fewshot_recipes(tmp_path):
    """The MT10 comparison and the few-shot adaptation recipes end to end at a tiny size: record,
    lerobot-train per method, lerobot-eval, results copied where the printer reads them; a rerun skips what is
    done.
    """
    sizes = dict(
        METHODS="detach_t1 monolithic",
        SEEDS=1000,
        DEMOS=1,
        STEPS=4,
        EVAL_EPISODES=1,
        TASKS="reach-v3,push-v3",
        CURVE_SEEDS=1000,
        OUT=tmp_path / "mt10",
        RESULTS=tmp_path / "results_mt10",
    )
    printed = run_recipe("detach_mt10.sh", tmp_path, **sizes)
    for method in ("detach_t1", "monolithic"):
        # Checkpoints every STEPS/3 = 2 steps, each evaluated for the learning curve.
        for result in ("seed1000", "seed1000/learning_curve/step2", "seed1000/learning_curve/step4"):
            info = json.loads((tmp_path / "results_mt10" / method / result / "eval_info.json").read_text())
            assert [row["task_group"] for row in info["per_task"]] == ["reach-v3", "push-v3"]
    assert "| detach (WIN + T=1) | 1 |" in printed and "| monolithic (fused language) | 1 |" in printed
    assert "| method | seed | step 2 | step 4 |" in printed
    # The last checkpoint is the run's result: its lerobot-eval output is copied into the curve, not rerun.
    assert printed.count(" reused: ") == 2
    results = tmp_path / "results_mt10" / "monolithic" / "seed1000"
    assert (results / "learning_curve" / "step4" / "eval_info.json").read_text() == (
        results / "eval_info.json"
    ).read_text()
    again = run_recipe("detach_mt10.sh", tmp_path, **sizes)
    assert "trained (4 steps)" in again and ": train 4 steps" not in again and "evaluated:" in again

    printed = run_recipe(
        "detach_fewshot.sh",
        tmp_path,
        TASKS="button-press-v3,door-close-v3",
        K_SHOT=1,
        ADAPT_STEPS=2,
        EVAL_EPISODES=1,
        SEEDS=1000,
        MT10_OUT=tmp_path / "mt10",
        OUT=tmp_path / "fewshot",
        RESULTS=tmp_path / "results_fewshot",
    )
    for method in ("detach_zero_shot", "detach_adapted", "detach_scratch", "monolithic_adapted"):
        info = json.loads((tmp_path / "results_fewshot" / method / "seed1000" / "eval_info.json").read_text())
        assert [row["task_group"] for row in info["per_task"]] == ["button-press-v3", "door-close-v3"]
    adapted = (
        tmp_path / "fewshot" / "adapt" / "detach_adapted" / "seed1000" / "door-close-v3" / "pretrained_model"
    )
    assert len(json.loads((adapted / "config.json").read_text())["adapted_instructions"]) == 2
    assert "| detach adapted (K demos) | 1 |" in printed


@pytest.mark.slow
@pytest.mark.parametrize(
    ("recipe", "domain"),
    [("gen_hyprl_metaworld.sh", "metaworld"), ("gen_hyprl_cheetah_vel.sh", "cheetah_vel")],
)
def test_gen_hyprl_recipe_runs_the_protocol_and_resumes(recipe, domain, tmp_path):
    """The whole protocol at its smoke size (SMOKE=1: zoo, every method x seed through lerobot-train and
    lerobot-eval, references, tables); a second run finds every step done and only prints the tables again."""
    env = {
        **os.environ,
        "OUT": str(tmp_path),
        "SMOKE": "1",
        "SEEDS": "0",
        "PATH": f"{REPO_ROOT / '.venv' / 'bin'}:" + os.environ["PATH"],
    }
    # One method: the other rows differ from `paper` in policy flags of the same commands (task pairing, h
    # alone, the authors' MSE term), each tested in tests/policies/gen_hyprl/test_gen_hyprl.py.
    env["METHODS"] = "paper"
    if domain == "cheetah_vel":
        # One training split: a nested ablation split runs the same commands on fewer velocities again.
        env["SPLITS"] = "1,3,8"
    first = subprocess.run(["bash", str(RECIPES / recipe)], capture_output=True, text=True, env=env)
    assert first.returncode == 0, f"{recipe} failed:\n{first.stdout[-4000:]}\n{first.stderr[-6000:]}"
    settings = json.loads((tmp_path / "results" / "settings.json").read_text())
    assert settings["domain"] == domain
    infos = sorted((tmp_path / "results" / "runs").rglob("eval_info.json"))
    assert infos and all(json.loads(path.read_text())["overall"]["n_episodes"] > 0 for path in infos)
    assert "`paper`" in first.stdout
    again = subprocess.run(["bash", str(RECIPES / recipe)], capture_output=True, text=True, env=env)
    assert again.returncode == 0, again.stderr[-4000:]
    assert "Start offline training" not in again.stderr + again.stdout and "`paper`" in again.stdout
