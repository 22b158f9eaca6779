"""The Gen-HypRL recipes' helpers: how lerobot-eval outputs become table rows, and which zoo rollouts a split reads."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_hyper_envs.cheetah_vel import VELOCITIES, instruction_for_velocity
from lerobot_hyper_envs.cheetah_vel.tasks import SPLITS

RECIPES = Path(__file__).resolve().parents[1] / "recipes"


def recipe_module(name: str):
    spec = importlib.util.spec_from_file_location(name, RECIPES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_eval_info(run_dir: Path, per_task: list[tuple[str, int, list[float]]]) -> None:
    run_dir.mkdir(parents=True)
    info = {"per_task": [{"task_group": group, "task_id": task_id, "metrics": {"sum_rewards": rewards}}
                         for group, task_id, rewards in per_task]}
    (run_dir / "eval_info.json").write_text(json.dumps(info))


def test_eval_runs_are_keyed_by_task(tmp_path):
    results = recipe_module("gen_hyprl_results")
    write_eval_info(tmp_path / "cheetah" / "test", [("cheetah_vel", 2, [-10.0, -30.0]), ("cheetah_vel", 15, [-5.0])])
    write_eval_info(tmp_path / "mw" / "all", [("drawer-close-v3", 0, [1.0]), ("reach-v3", 0, [0.0])])
    write_eval_info(tmp_path / "one" / "task_7", [("cheetah_vel", 7, [-1.0])])
    assert results.task_scores(tmp_path / "cheetah", "return") == {"task_2": [-10.0, -30.0], "task_15": [-5.0]}
    assert results.task_scores(tmp_path / "mw", "return") == {"drawer-close-v3": [1.0], "reach-v3": [0.0]}
    assert results.task_scores(tmp_path / "one", "return") == {"task_7": [-1.0]}
    assert sorted(["task_15", "task_2"], key=results.natural_order) == ["task_2", "task_15"]
    # Episode e ran sampled policy e mod K: per-policy means, then mean / top-k over policies.
    summary = results.policy_summary([0.0, 10.0, 2.0, 30.0], num_policies=2)
    assert summary["mean"] == pytest.approx(np.mean([1.0, 20.0])) and summary["top-5"] == summary["mean"]


def test_zoo_summary_counts_only_the_trained_tasks(tmp_path):
    results = recipe_module("gen_hyprl_results")
    entries = [{"task": "1", "mean_return": -10.0, "success": None}, {"task": "1", "mean_return": -20.0,
               "success": None}, {"task": "3", "mean_return": -50.0, "success": None}]
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": entries}))
    assert results.zoo_summary(tmp_path, "return") == {"1": (-15.0, -10.0), "3": (-50.0, -50.0)}
    assert results.zoo_summary(tmp_path, "return", ["1"]) == {"1": (-15.0, -10.0)}


def test_split_episodes_select_the_splits_velocities(tmp_path):
    split_episodes = recipe_module("zoo_split_episodes").split_episodes
    root = tmp_path / "rollouts"
    dataset = LeRobotDataset.create(repo_id="local/rollouts", fps=20, root=root, use_videos=False,
                                    features={"observation.state": {"dtype": "float32", "shape": (2,), "names": None}})
    in_split = SPLITS["train_10"][:2]
    outside = next(i for i in SPLITS["train"] if i not in SPLITS["train_10"])
    for index in (in_split[0], outside, in_split[1]):
        for _ in range(2):
            dataset.add_frame({"observation.state": np.zeros(2, np.float32),
                               "task": instruction_for_velocity(VELOCITIES[index])})
        dataset.save_episode()
    dataset.finalize()
    assert split_episodes(str(root), f"{in_split[0]},{in_split[1]}") == [0, 2]
    assert split_episodes(str(root), str(outside)) == [1]
    with pytest.raises(SystemExit, match="no rollouts of"):
        split_episodes(str(root), "train_10")
