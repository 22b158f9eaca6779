"""The Gen-HypRL results: how lerobot-eval outputs become table rows, the PCA number, which zoo rollouts a
split reads, and the printers run on results folders (the smoke runs' outputs kept under
tests/recipes/fixtures, and every committed docs/results/gen_hyprl_*/ folder)."""

import importlib.util
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import REPO_ROOT
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_hyper.eval_results import page_table_block
from lerobot_hyper_envs.cheetah_vel import VELOCITIES, instruction_for_velocity
from lerobot_hyper_envs.cheetah_vel.tasks import SPLITS

RECIPES = REPO_ROOT / "recipes"
FIXTURES = Path(__file__).resolve().parent / "fixtures"
COMMITTED = sorted(
    p for p in (REPO_ROOT / "docs" / "results").glob("gen_hyprl_*") if (p / "settings.json").is_file()
)


def recipe_module(name: str):
    spec = importlib.util.spec_from_file_location(name, RECIPES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_eval_info(run_dir: Path, per_task: list[tuple[str, int, list[float]]]) -> Path:
    run_dir.mkdir(parents=True)
    info = {
        "per_task": [
            {
                "task_group": group,
                "task_id": task_id,
                "metrics": {"sum_rewards": rewards, "successes": [False] * len(rewards)},
            }
            for group, task_id, rewards in per_task
        ]
    }
    (run_dir / "eval_info.json").write_text(json.dumps(info))
    return run_dir / "eval_info.json"


def test_eval_episodes_are_keyed_by_task_and_summarised_per_sampled_policy(tmp_path):
    tables = recipe_module("gen_hyprl_tables")
    cheetah = write_eval_info(
        tmp_path / "cheetah", [("cheetah_vel", 2, [-10.0, -30.0]), ("cheetah_vel", 15, [-5.0])]
    )
    # --env.task=2,15 makes one group per velocity, named by its index.
    cheetah_by_index = write_eval_info(
        tmp_path / "cheetah_by_index", [("2", 2, [-10.0, -30.0]), ("15", 15, [-5.0])]
    )
    metaworld = write_eval_info(tmp_path / "mw", [("drawer-close-v3", 0, [1.0]), ("reach-v3", 0, [0.0])])
    assert tables.episode_scores(cheetah, "return") == {"task_2": [-10.0, -30.0], "task_15": [-5.0]}
    assert tables.episode_scores(cheetah_by_index, "return") == tables.episode_scores(cheetah, "return")
    assert tables.episode_scores(metaworld, "return") == {"drawer-close-v3": [1.0], "reach-v3": [0.0]}
    assert sorted(["task_15", "task_2"], key=tables.natural_order) == ["task_2", "task_15"]
    # Episode e ran sampled policy e mod K: per-policy means, then the mean and the best k over policies.
    summary = tables.policy_summary([0.0, 10.0, 2.0, 30.0, 4.0, 50.0], num_policies=2)
    assert summary["mean"] == pytest.approx(np.mean([2.0, 30.0])) and summary["top-5"] == summary["mean"]
    scores = list(range(12))
    summary = tables.policy_summary(scores, num_policies=12)
    assert summary["top-5"] == pytest.approx(np.mean(range(7, 12))) and summary["top-10"] == pytest.approx(
        6.5
    )


def test_own_task_rate_counts_generated_latents_nearest_to_their_own_task():
    own_task_nearest = recipe_module("gen_hyprl_latent_pca").own_task_nearest
    zoo = {"a": torch.zeros(3, 2), "b": torch.full((1, 2), 10.0)}
    near_a, near_b = torch.full((4, 2), 1.0), torch.full((4, 2), 9.0)
    result = own_task_nearest({"a": near_a, "b": torch.cat([near_a[:1], near_b[:3]])}, zoo)
    assert result["a"]["own_task_rate"] == 1.0 and result["b"]["own_task_rate"] == 0.75
    assert result["a"]["chance_rate"] == 0.75 and result["b"]["chance_rate"] == 0.25
    assert result["a"]["own_distance"] == pytest.approx(2**0.5)
    assert result["a"]["other_distance"] == pytest.approx((2 * 9**2) ** 0.5)


def test_collect_keeps_earlier_splits_and_refuses_other_settings(tmp_path):
    collect = recipe_module("gen_hyprl_tables").collect
    out, results = tmp_path / "out", tmp_path / "results"
    (out / "zoo").mkdir(parents=True)
    entry = {"task": "1", "instruction": "run", "success": False, "mean_return": -5.0, "task_parameter": 1}
    (out / "zoo" / "manifest.json").write_text(json.dumps({"architecture": {}, "entries": [entry]}))
    run = write_eval_info(out / "runs" / "train_10" / "paper" / "seed0" / "eval" / "test" / "hypformer", [])
    collect("cheetah_vel", out, results, ["SPLITS=train", "STEPS=2000"])
    collect("cheetah_vel", out, results, ["SPLITS=train_10 train", "STEPS=2000"])
    assert json.loads((results / "settings.json").read_text()) == {
        "domain": "cheetah_vel",
        "SPLITS": "train train_10",
        "STEPS": "2000",
    }
    assert (results / run.relative_to(out)).is_file()
    shutil.rmtree(results / "runs")
    with pytest.raises(SystemExit, match="STEPS=10: .* holds results made with STEPS=2000"):
        collect("cheetah_vel", out, results, ["SPLITS=train", "STEPS=10"])
    assert json.loads((results / "settings.json").read_text())["STEPS"] == "2000"
    assert not (results / "runs").exists()  # refused before anything was copied


def test_split_episodes_select_the_splits_velocities(tmp_path):
    split_episodes = recipe_module("zoo_split_episodes").split_episodes
    root = tmp_path / "rollouts"
    dataset = LeRobotDataset.create(
        repo_id="local/rollouts",
        fps=20,
        root=root,
        use_videos=False,
        features={"observation.state": {"dtype": "float32", "shape": (2,), "names": None}},
    )
    in_split = SPLITS["train_10"][:2]
    outside = next(i for i in SPLITS["train"] if i not in SPLITS["train_10"])
    for index in (in_split[0], outside, in_split[1]):
        for _ in range(2):
            dataset.add_frame(
                {
                    "observation.state": np.zeros(2, np.float32),
                    "task": instruction_for_velocity(VELOCITIES[index]),
                }
            )
        dataset.save_episode()
    dataset.finalize()
    assert split_episodes(str(root), f"{in_split[0]},{in_split[1]}") == [0, 2]
    assert split_episodes(str(root), str(outside)) == [1]
    with pytest.raises(SystemExit, match="no rollouts of"):
        split_episodes(str(root), "train_10")


def print_tables(domain: str, folder: Path) -> str:
    result = subprocess.run(
        [sys.executable, str(RECIPES / "gen_hyprl_tables.py"), domain, str(folder)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def table_lines(printed: str, title_start: str) -> list[list[str]]:
    """The cells of each row (header excluded) of the printed markdown table whose title starts with
    `title_start`."""
    block = printed.split(f"### {title_start}", 1)[1].split("\n### ", 1)[0]
    rows = [line.strip("| ").split(" | ") for line in block.splitlines() if line.startswith("| ")]
    return rows[1:]


def table_rows(printed: str, title_start: str) -> dict[str, list[str]]:
    """{first cell: the other cells} of that table."""
    return {row[0]: row[1:] for row in table_lines(printed, title_start)}


def expected_cell(values: list[float]) -> str:
    """Mean ± sample standard deviation over seeds."""
    return f"{values[0]:.2f}" if len(values) == 1 else f"{np.mean(values):.2f} ± {np.std(values, ddof=1):.2f}"


def mean_over_tasks(info: Path, key: str, scale: float) -> float:
    per_task = json.loads(info.read_text())["per_task"]
    return float(np.mean([np.mean(task["metrics"][key]) * scale for task in per_task]))


def write_success_info(path: Path, successes: dict[str, list[bool]]) -> None:
    path.parent.mkdir(parents=True)
    info = {
        "per_task": [
            {
                "task_group": task,
                "task_id": 0,
                "metrics": {"successes": values, "sum_rewards": [0.0] * len(values)},
            }
            for task, values in successes.items()
        ]
    }
    path.write_text(json.dumps(info))


def test_metaworld_tables_average_policies_tasks_and_seeds(tmp_path):
    """Two seeds, 4 sampled policies, 2 episodes each: the numbers of Tables 1 and 2 from known successes."""
    (tmp_path / "settings.json").write_text(json.dumps({"domain": "metaworld", "POLICIES": 4}))
    runs = tmp_path / "runs" / "paper"
    # Episode e ran policy e mod 4: seed 0's door-open policies succeed in 2/2, 1/2, 0/2, 0/2 episodes.
    door = {0: [True, True, False, False, True, False, False, False], 1: [True] * 8}
    for seed in (0, 1):
        for split, tasks in (
            ("seen", {"door-open-v3": door[seed], "dial-turn-v3": [False] * 8}),
            ("unseen", {"door-lock-v3": [True, False] * 4}),
        ):
            for variant in ("hypformer", "generator"):
                write_success_info(runs / f"seed{seed}" / "eval" / split / variant / "eval_info.json", tasks)
    printed = print_tables("metaworld", tmp_path)
    seen = table_rows(printed, "Seen tasks")
    door_open = [(100 + 50 + 0 + 0) / 4, 100.0]  # per seed, the mean over the 4 policies
    assert seen["door-open-v3"][:2] == [expected_cell(door_open)] * 2
    assert seen["door-open-v3"][2:] == ["62", "35", "27"]  # the paper's HypFormer, w/o HypFormer, MAA
    average = [(d + 0.0) / 2 for d in door_open]  # dial-turn never succeeds
    assert seen["**average**"][0] == expected_cell(average)
    summary = table_rows(printed, "Average success %")
    # top-5 / top-10 of 4 policies are all of them; unseen: policies 0 and 2 always succeed, 1 and 3 never.
    assert summary["`paper`"][:3] == [expected_cell(average)] * 3 and summary["`paper`"][6] == expected_cell(
        [50.0] * 2
    )


def test_metaworld_tables_from_the_smoke_run():
    folder = FIXTURES / "gen_hyprl_metaworld_smoke"
    printed = print_tables("metaworld", folder)
    seeds = sorted((folder / "runs" / "paper").glob("seed*"))
    # One episode per sampled policy: a task's mean over policies is its mean over episodes.
    for split, title in (("seen", "Seen tasks"), ("unseen", "Unseen tasks")):
        rows = table_rows(printed, title)
        for column, variant in enumerate(("hypformer", "generator")):
            values = [
                mean_over_tasks(s / "eval" / split / variant / "eval_info.json", "successes", 100)
                for s in seeds
            ]
            assert rows["**average**"][column] == expected_cell(values)
    summary = table_rows(printed, "Average success %")
    assert set(summary) == {"`paper`", "`before`", "paper"} and summary["paper"][0] == "70.3"
    rates = {
        name: [
            json.loads((s / "latent_pca.json").read_text())["tasks"]["reach-v3"][name]["own_task_rate"]
            for s in seeds
        ]
        for name in ("HypLatent", "HypFormer")
    }
    assert ["`paper`", "reach-v3", expected_cell(rates["HypLatent"]), expected_cell(rates["HypFormer"])] in [
        row[:4] for row in table_lines(printed, "Generated latents nearest")
    ]


def test_cheetah_vel_tables_from_the_smoke_run():
    folder = FIXTURES / "gen_hyprl_cheetah_vel_smoke"
    printed = print_tables("cheetah_vel", folder)
    settings = json.loads((folder / "settings.json").read_text())
    largest = settings["SPLITS"].split()[0]
    seeds = sorted((folder / "runs" / largest / "paper").glob("seed*"))
    rows = table_rows(printed, "Test velocities")
    for column, variant in ((0, "hypformer"), (2, "generator")):
        values = [
            mean_over_tasks(s / "eval" / "test" / variant / "eval_info.json", "sum_rewards", 1) for s in seeds
        ]
        assert rows["**average**"][column] == expected_cell(values)
    teacher = json.loads((folder / "baselines" / "teacher.json").read_text())["tasks"]
    assert rows["**average**"][-1] == f"{np.mean([np.mean(t['returns']) for t in teacher.values()]):.2f}"
    # One row per split and method, each from that split's own runs.
    ablation = [row[:3] for row in table_lines(printed, "Average return on the test velocities by number")]
    expected = []
    for split in settings["SPLITS"].split():
        for method in ("paper", "before"):
            seeds = sorted((folder / "runs" / split / method).glob("seed*"))
            values = [
                mean_over_tasks(s / "eval" / "test" / "hypformer" / "eval_info.json", "sum_rewards", 1)
                for s in seeds
            ]
            expected.append([f"{len(split.split(','))} (`{split}`)", f"`{method}`", expected_cell(values)])
    assert ablation == expected


def test_cheetah_vel_autoencoder_column_is_the_mean_over_seeds(tmp_path):
    folder = tmp_path / "results"
    shutil.copytree(FIXTURES / "gen_hyprl_cheetah_vel_smoke", folder)
    largest = json.loads((folder / "settings.json").read_text())["SPLITS"].split()[0]
    per_seed = {0: {"task_2": [-10.0, -20.0], "task_7": [-30.0]}, 1: {"task_2": [-40.0], "task_7": [-50.0]}}
    for seed, tasks in per_seed.items():
        path = folder / "baselines" / largest / "paper" / f"seed{seed}" / "autoencoder.json"
        path.parent.mkdir(parents=True)
        data = {"baseline": "autoencoder", "tasks": {t: {"returns": r} for t, r in tasks.items()}}
        path.write_text(json.dumps(data))
    rows = table_rows(print_tables("cheetah_vel", folder), "Test velocities")
    column = 6  # after HypFormer / w/o HypFormer (mean, top-5) and nearest-zoo (mean, best)
    assert rows["task_2"][column] == expected_cell([-15.0, -40.0])
    assert rows["task_7"][column] == expected_cell([-30.0, -50.0])
    assert rows["**average**"][column] == expected_cell([-22.5, -45.0])


def test_cheetah_vel_seen_table_puts_the_generator_beside_the_zoo_of_the_same_velocity(tmp_path):
    folder = tmp_path / "results"
    shutil.copytree(FIXTURES / "gen_hyprl_cheetah_vel_smoke", folder)
    largest = json.loads((folder / "settings.json").read_text())["SPLITS"].split()[0]
    printed = print_tables("cheetah_vel", folder)
    assert "(seen)" not in printed  # no run evaluated its training velocities
    # The test evaluation's episodes relabelled as training velocities 1 and 8: the same cells, other rows.
    for seed in (folder / "runs" / largest / "paper").glob("seed*"):
        info = json.loads((seed / "eval" / "test" / "hypformer" / "eval_info.json").read_text())
        for task in info["per_task"]:
            task["task_id"] = {2: 1, 7: 8}[task["task_id"]]
        (seed / "eval" / "seen" / "hypformer").mkdir(parents=True)
        (seed / "eval" / "seen" / "hypformer" / "eval_info.json").write_text(json.dumps(info))
    printed = print_tables("cheetah_vel", folder)
    test, seen = table_rows(printed, "Test velocities"), table_rows(printed, "Training velocities nearest")
    assert seen["task_1"][:2] == test["task_2"][:2] and seen["task_8"][:2] == test["task_7"][:2]
    assert seen["task_1"][2] == "-"  # the generator alone was not evaluated there
    zoo = json.loads((folder / "zoo_summary.json").read_text())["tasks"]
    assert seen["task_8"][4:] == [
        f"{np.mean(zoo['8']['mean_return']):.2f}",
        f"{np.max(zoo['8']['mean_return']):.2f}",
    ]


@pytest.mark.parametrize("folder", COMMITTED, ids=[p.name for p in COMMITTED])
def test_printers_render_the_committed_results(folder):
    domain = json.loads((folder / "settings.json").read_text())["domain"]
    assert "### " in print_tables(domain, folder)


def test_readme_and_docs_pages_show_what_the_printers_print_from_the_committed_results(monkeypatch):
    printers = {"hyper_lora_da": recipe_module("hyper_lora_results").results_tables}  # by results folder name
    detach_table = recipe_module("detach_results").results_table
    gen_hyprl_tables = recipe_module("gen_hyprl_tables").tables
    for folder in COMMITTED:
        domain = json.loads((folder / "settings.json").read_text())["domain"]
        printers[folder.name] = lambda path, domain=domain: gen_hyprl_tables(domain, path)
    monkeypatch.chdir(REPO_ROOT)  # the pages name their results folders relative to the repository
    checked = set()
    for page in [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs" / "results").glob("*.md"))]:
        text = page.read_text()
        for results in re.findall(r"<!-- table: (\S+) -->", text):
            (shown,) = [m.group(2) for m in page_table_block(results).finditer(text)]
            printer = printers.get(Path(results).name, detach_table)
            assert shown == printer(Path(results)), f"{page.name}: rerun the printer of {results} with --page"
            checked.add(Path(results).name)
    assert "hyper_lora_da" in checked and any(name.startswith("detach_") for name in checked)
    assert {folder.name for folder in COMMITTED} <= checked, "every committed Gen-HypRL result is on a page"


def test_page_option_replaces_only_its_block_and_names_a_bad_page(tmp_path):
    folder = FIXTURES / "gen_hyprl_metaworld_smoke"
    page = tmp_path / "page.md"
    page.write_text(f"intro\n<!-- table: {folder.as_posix()} -->\nold\n<!-- end table -->\noutro\n")
    run = [sys.executable, str(RECIPES / "gen_hyprl_tables.py"), "metaworld", str(folder), "--page"]
    subprocess.run([*run, str(page)], capture_output=True, check=True)
    printed = recipe_module("gen_hyprl_tables").tables("metaworld", folder)
    block = f"<!-- table: {folder.as_posix()} -->\n{printed}\n<!-- end table -->"
    assert page.read_text() == f"intro\n{block}\noutro\n"
    plain = tmp_path / "plain.md"
    plain.write_text("no block\n")
    for bad, message in ((tmp_path / "missing.md", "no such file"), (plain, "has no")):
        failed = subprocess.run([*run, str(bad)], capture_output=True, text=True)
        assert failed.returncode != 0
        assert failed.stderr.strip().splitlines()[-1].startswith(f"ValueError: --page={bad}")
        assert message in failed.stderr.strip().splitlines()[-1]


def test_hyper_lora_tables_leave_out_a_base_with_no_evaluation_yet(tmp_path):
    results_tables = recipe_module("hyper_lora_results").results_tables
    committed = REPO_ROOT / "docs" / "results" / "hyper_lora_da"
    folder = tmp_path / "hyper_lora_da"
    shutil.copytree(committed, folder, ignore=shutil.ignore_patterns("act"))
    # What the recipe has written for a base before its first evaluation.
    training = folder / "act" / "pretrained" / "seed1000"
    training.mkdir(parents=True)
    (training / "trainable_parameters.json").write_text(json.dumps({"trainable_parameters": 0}))
    (folder / "act" / "parameter_match.json").write_text("{}")
    printed = results_tables(folder)
    assert "## act base" not in printed and printed.startswith("## detach base")
    with pytest.raises(FileNotFoundError, match="No <base>/<method>"):
        results_tables(folder / "act")
