"""The Meta-World demo recorder, run in the real MuJoCo simulator (no mocks), against LeRobot's own Meta-World
env.

Step counts below are those of Meta-World's scripted experts for this recorder's default seeds (seed 0):
reach-v3 succeeds after 45 steps, push-v3 after 68 and coffee-button-v3 after 29.
"""

import json
import subprocess
import sys
from pathlib import Path

import datasets
import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.metaworld import DIFFICULTY_TO_TASKS, TASK_DESCRIPTIONS, TASK_POLICY_MAPPING, MetaworldEnv
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE

from lerobot_hyper.errors import ConfigError
from lerobot_hyper.images import resize_uint8_hwc
from lerobot_hyper.lerobot_compat import episode_saving_module
from lerobot_hyper_envs import dataset_writer
from lerobot_hyper_envs.dataset_writer import OutputDatasetConfig, embed_images_where_needed
from lerobot_hyper_envs.metaworld import splits
from lerobot_hyper_envs.metaworld.env import NEW_ROLLOUT_OPTION, MetaworldTaskEnv
from lerobot_hyper_envs.metaworld.record import (
    FPS,
    MetaworldRecordConfig,
    MetaworldTasksConfig,
    episode_seed,
    main,
    record,
)
from lerobot_hyper_envs.metaworld.splits import SPLITS, resolve_tasks

IMAGE_SIZE = 64
TWO_TASKS = ["reach-v3", "push-v3"]


def cli_args(tasks: str, root, *flags: str) -> list[str]:
    return [
        f"--env.task={tasks}",
        f"--dataset.root={root}",
        f"--image_size={IMAGE_SIZE}",
        "--episodes_per_task=1",
        *flags,
    ]


def column(dataset: LeRobotDataset, key: str) -> torch.Tensor:
    return torch.stack([dataset[i][key] for i in range(len(dataset))])


def as_uint8_hwc(image: torch.Tensor) -> np.ndarray:
    """Undo LeRobot's uint8 HWC -> float CHW in [0, 1] conversion (exact for PNG-stored frames)."""
    return (image * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()


@pytest.fixture(scope="module")
def two_task_dataset(tmp_path_factory) -> LeRobotDataset:
    root = tmp_path_factory.mktemp("metaworld") / "two_tasks"
    # main() sets its process to one torch thread; give the other tests in this process theirs back.
    num_threads = torch.get_num_threads()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", ["lerobot-hyper-record", *cli_args(",".join(TWO_TASKS), root)])
        main()
    torch.set_num_threads(num_threads)
    return LeRobotDataset("local/metaworld_reach-v3_push-v3", root=root)


@pytest.mark.slow
def test_recorded_dataset_has_lerobot_metaworld_features(two_task_dataset):
    dataset = two_task_dataset
    assert dataset.fps == FPS == 80
    assert dataset.meta.robot_type == "sawyer"
    assert dataset.num_episodes == len(TWO_TASKS)
    features = dataset.meta.features
    assert features[OBS_IMAGE]["dtype"] == "image"
    assert tuple(features[OBS_IMAGE]["shape"]) == (IMAGE_SIZE, IMAGE_SIZE, 3)
    assert features[OBS_IMAGE]["names"] == ["height", "width", "channels"]
    for key in (OBS_STATE, ACTION):
        assert features[key]["dtype"] == "float32" and tuple(features[key]["shape"]) == (4,)
    assert OBS_ENV_STATE not in features

    item = dataset[0]
    assert item[OBS_IMAGE].shape == (3, IMAGE_SIZE, IMAGE_SIZE) and item[OBS_IMAGE].dtype == torch.float32
    assert item[OBS_STATE].shape == (4,) and item[OBS_STATE].dtype == torch.float32
    actions = column(dataset, ACTION)
    assert actions.dtype == torch.float32 and actions.abs().max() <= 1.0

    expected_tasks = {TASK_DESCRIPTIONS[task] for task in TWO_TASKS}
    assert set(dataset.meta.tasks.index) == expected_tasks
    episode_of_frame = column(dataset, "episode_index").tolist()
    for i in range(len(dataset)):
        assert dataset[i]["task"] == TASK_DESCRIPTIONS[TWO_TASKS[episode_of_frame[i]]]


@pytest.mark.slow
def test_first_frame_is_what_the_eval_env_resets_to(two_task_dataset):
    """Same seed, same env as --env.type=mw_multitask at the same resolution: the frames match exactly."""
    dataset = two_task_dataset
    episode_of_frame = column(dataset, "episode_index").tolist()
    for episode_index, task in enumerate(TWO_TASKS):
        first = dataset[episode_of_frame.index(episode_index)]
        env = MetaworldTaskEnv(task=task, observation_size=IMAGE_SIZE)
        observation, _ = env.reset(seed=episode_seed(0, task, 0), options={NEW_ROLLOUT_OPTION: True})
        env.close()
        np.testing.assert_array_equal(as_uint8_hwc(first[OBS_IMAGE]), observation["pixels"])
        np.testing.assert_array_equal(first[OBS_STATE].numpy(), observation["agent_pos"].astype(np.float32))


@pytest.mark.slow
def test_saved_frames_are_close_to_lerobots_resized_frames(two_task_dataset):
    """The frames LeRobot's own Meta-World env renders (480x480, 4x multisampling, 4096 shadow map), resized
    as the policies resize them, within the tolerance the eval env is held to
    (tests/envs/metaworld/test_metaworld_env.py).
    """
    dataset = two_task_dataset
    episode_of_frame = column(dataset, "episode_index").tolist()
    for episode_index, task in enumerate(TWO_TASKS):
        first = as_uint8_hwc(dataset[episode_of_frame.index(episode_index)][OBS_IMAGE]).astype(float)
        ours = MetaworldTaskEnv(task=task, observation_size=IMAGE_SIZE)
        ours.reset(seed=episode_seed(0, task, 0), options={NEW_ROLLOUT_OPTION: True})
        theirs = MetaworldEnv(task=task, obs_type="pixels_agent_pos")
        theirs.reset(seed=0)
        theirs._env._last_rand_vec = ours._env._last_rand_vec.copy()
        theirs._env._freeze_rand_vec = True
        observation, _ = theirs.reset(seed=0)
        reference = resize_uint8_hwc(observation["pixels"], IMAGE_SIZE).astype(float)
        ours.close()
        theirs.close()
        mean_abs_diff = np.abs(first - reference).mean()
        psnr = 10 * np.log10(255**2 / np.mean((first - reference) ** 2))
        assert mean_abs_diff < 1.0 and psnr > 35, (task, mean_abs_diff, psnr)  # here about 0.5 and 47 dB


def record_reach_state_only(root):
    """Two reach-v3 episodes, state only (no camera, the 39-d state too), into `root`."""
    return record(
        MetaworldRecordConfig(
            env=MetaworldTasksConfig(task="reach-v3"),
            dataset=OutputDatasetConfig(root=root),
            episodes_per_task=2,
            obs_type="agent_pos",
            full_state=True,
        )
    )


def test_state_only_recording_has_no_camera_and_never_renders(tmp_path, monkeypatch):
    def no_render(self):
        raise AssertionError("a state-only recording rendered a frame")

    monkeypatch.setattr(MetaworldTaskEnv, "_camera_frame", no_render)
    root = tmp_path / "state"
    (summary,) = record_reach_state_only(root)
    assert summary.recorded == 2
    dataset = LeRobotDataset("local/metaworld_reach-v3", root=root)
    assert set(dataset.meta.features) >= {OBS_STATE, OBS_ENV_STATE, ACTION}
    assert not any(key.startswith(OBS_IMAGE) for key in dataset.meta.features)
    env_state = column(dataset, OBS_ENV_STATE)
    torch.testing.assert_close(env_state[:, :4], column(dataset, OBS_STATE))


def test_embedding_is_skipped_only_for_tables_without_images():
    embedded = []

    def embed_images(dataset):
        embedded.append(list(dataset.features))
        return dataset

    embed = embed_images_where_needed(embed_images)
    state = datasets.Dataset.from_dict({"observation.state": [[0.0, 1.0]]})
    assert embed(state) is state and embedded == []
    features = datasets.Features({"observation.image": datasets.Image(), "index": datasets.Value("int64")})
    image = np.zeros((4, 4, 3), dtype=np.uint8)
    with_image = datasets.Dataset.from_dict({"observation.image": [image], "index": [0]}, features=features)
    embed(with_image)
    assert embedded == [["observation.image", "index"]]


def test_state_only_episodes_are_saved_as_lerobots_own_save_episode_saves_them(tmp_path, monkeypatch):
    def recorded_table(root):
        record_reach_state_only(root)
        return pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")

    module = episode_saving_module()
    skipping = recorded_table(tmp_path / "skipping")
    assert module.embed_images.skips_tables_without_images
    # LeRobot's own embed_images, as save_episode calls it without this package.
    monkeypatch.setattr(module, "embed_images", module.embed_images.__wrapped__)
    monkeypatch.setattr(dataset_writer, "skip_embedding_without_images", lambda: None)
    embedding = recorded_table(tmp_path / "embedding")
    assert set(skipping["episode_index"].to_pylist()) == {0, 1}
    assert skipping.equals(embedding)


@pytest.mark.slow
def test_worker_processes_record_the_same_dataset(tmp_path):
    def recorded(num_workers):
        cfg = MetaworldRecordConfig(
            env=MetaworldTasksConfig(task="reach-v3,coffee-button-v3"),
            dataset=OutputDatasetConfig(root=tmp_path / str(num_workers)),
            episodes_per_task=2,
            image_size=32,
            num_workers=num_workers,
        )
        record(cfg)
        return LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root)

    one, two = recorded(0), recorded(2)
    assert len(one) == len(two)
    for key in (OBS_IMAGE, OBS_STATE, ACTION, "episode_index"):
        torch.testing.assert_close(column(one, key), column(two, key), rtol=0, atol=0)


def test_a_worker_imports_no_lerobot_config_env_or_dataset_module():
    """What a recording worker imports (the episode module, hence the env and the task tables) stays clear of
    LeRobot's config, env and dataset stacks, whose imports would add about 10 s to each worker's start."""
    probe = (
        "import sys; import lerobot_hyper_envs.metaworld.expert_episodes; "
        "print(sorted(m for m in sys.modules if m.split('.')[:2] in "
        "(['lerobot', 'envs'], ['lerobot', 'processor'], ['lerobot', 'datasets'], ['lerobot', 'configs'])))"
    )
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_task_tables_are_lerobots():
    assert splits.TASK_DESCRIPTIONS == TASK_DESCRIPTIONS
    assert splits.TASK_POLICY_MAPPING == TASK_POLICY_MAPPING
    assert splits.DIFFICULTY_TO_TASKS == DIFFICULTY_TO_TASKS


@pytest.mark.slow
def test_console_script_records_full_state(tmp_path):
    root = tmp_path / "reach"
    # The console script pip installed beside this interpreter (the venv's bin/ need not be on PATH).
    script = Path(sys.executable).with_name("lerobot-hyper-record")
    result = subprocess.run(
        [str(script), *cli_args("reach-v3", root, "--full_state=true", "--dataset.repo_id=local/reach")],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"output: {root}" in result.stdout
    assert "reach-v3" in result.stdout and "total" in result.stdout

    dataset = LeRobotDataset("local/reach", root=root)
    assert dataset.num_episodes == 1
    assert dataset.meta.features[OBS_ENV_STATE]["dtype"] == "float32"
    assert tuple(dataset.meta.features[OBS_ENV_STATE]["shape"]) == (39,)
    env_state = column(dataset, OBS_ENV_STATE)
    assert env_state.shape == (len(dataset), 39)
    # LeRobot's agent_pos is the first 4 entries of the raw observation; its second 18-d frame is the previous
    # step's.
    torch.testing.assert_close(env_state[:, :4], column(dataset, OBS_STATE))
    torch.testing.assert_close(env_state[1:, 18:36], env_state[:-1, :18])


def record_state_only(argv: list[str]) -> None:
    """`lerobot-hyper-record` in this process, one state-only reach-v3 episode (nothing rendered)."""
    num_threads = torch.get_num_threads()  # main() sets its process to one torch thread
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(
            sys,
            "argv",
            [
                "lerobot-hyper-record",
                "--env.task=reach-v3",
                "--episodes_per_task=1",
                "--obs_type=agent_pos",
                *argv,
            ],
        )
        main()
    torch.set_num_threads(num_threads)


def test_dataset_flags_name_the_written_dataset(tmp_path, capsys):
    root = tmp_path / "new"
    record_state_only([f"--dataset.root={root}", "--dataset.repo_id=local/new_flags"])
    assert "deprecated" not in capsys.readouterr().err
    settings = json.loads((root / "recording.json").read_text())["settings"]
    assert settings["dataset.repo_id"] == "local/new_flags" and "dataset.root" not in settings
    assert LeRobotDataset("local/new_flags", root=root).num_episodes == 1


def test_old_dataset_flags_still_work_with_a_deprecation_line(tmp_path, capsys):
    root = tmp_path / "old"
    record_state_only([f"--root={root}", "--repo_id", "local/old_flags"])
    err = capsys.readouterr().err
    for old, new in (("--root", "--dataset.root"), ("--repo_id", "--dataset.repo_id")):
        assert (
            f"lerobot-hyper-record: {old} is deprecated and will be removed in the next release; use {new}."
            in err.splitlines()
        )
    settings = json.loads((root / "recording.json").read_text())["settings"]
    assert settings["dataset.repo_id"] == "local/old_flags"

    # A dataset the previous release wrote records its settings under the old names; --resume=true still
    # checks it.
    record_file = root / "recording.json"
    record_data = json.loads(record_file.read_text())
    old_names = {"dataset.repo_id": "repo_id", "dataset.video": "video"}
    record_data["settings"] = {
        old_names.get(key, key): value for key, value in record_data["settings"].items()
    }
    record_file.write_text(json.dumps(record_data))
    record_state_only([f"--dataset.root={root}", "--dataset.repo_id=local/old_flags", "--resume=true"])
    assert f"output: {root}" in capsys.readouterr().out


def test_an_old_flag_beside_its_new_name_is_an_error(tmp_path):
    with pytest.raises(
        ConfigError, match="--root is the deprecated name of --dataset.root; pass --dataset.root only"
    ):
        record_state_only([f"--root={tmp_path / 'a'}", f"--dataset.root={tmp_path / 'b'}"])
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_failed_episodes_are_dropped_and_counted(tmp_path):
    # 45 steps are too few for push-v3 (68) but enough for coffee-button-v3 (29).
    root = tmp_path / "mixed"
    cfg = MetaworldRecordConfig(
        env=MetaworldTasksConfig(task="push-v3,coffee-button-v3"),
        dataset=OutputDatasetConfig(root=root),
        episodes_per_task=1,
        image_size=IMAGE_SIZE,
        max_episode_steps=45,
    )
    push, coffee = record(cfg)
    assert (push.name, push.recorded, push.failed, push.frames) == ("push-v3", 0, 1, 0)
    assert (coffee.recorded, coffee.failed) == (1, 0)

    dataset = LeRobotDataset(cfg.dataset.repo_id, root=root)
    assert dataset.num_episodes == 1 and len(dataset) == coffee.frames < 45
    assert set(column(dataset, "episode_index").tolist()) == {0}
    assert {dataset[i]["task"] for i in range(len(dataset))} == {TASK_DESCRIPTIONS["coffee-button-v3"]}


@pytest.mark.slow
def test_keep_failed_keeps_failed_episodes_as_video(tmp_path):
    root = tmp_path / "kept"
    cfg = MetaworldRecordConfig(
        env=MetaworldTasksConfig(task="reach-v3"),
        dataset=OutputDatasetConfig(root=root, video=True),
        episodes_per_task=2,
        image_size=IMAGE_SIZE,
        max_episode_steps=3,
        keep_failed=True,
    )
    (reach,) = record(cfg)
    assert (reach.recorded, reach.failed, reach.frames) == (2, 2, 6)

    dataset = LeRobotDataset(cfg.dataset.repo_id, root=root)
    assert dataset.meta.features[OBS_IMAGE]["dtype"] == "video"
    assert dataset.num_episodes == 2 and len(dataset) == 6
    assert dataset[5][OBS_IMAGE].shape == (3, IMAGE_SIZE, IMAGE_SIZE)


@pytest.mark.slow
def test_all_episodes_failing_is_an_error_and_leaves_nothing(tmp_path):
    root = tmp_path / "none"
    cfg = MetaworldRecordConfig(
        env=MetaworldTasksConfig(task="reach-v3"),
        dataset=OutputDatasetConfig(root=root),
        episodes_per_task=2,
        max_episode_steps=3,
    )
    with pytest.raises(RuntimeError, match="failed all 2 episode"):
        record(cfg)
    assert not root.exists()


def test_unknown_task_is_an_error_naming_the_flag(tmp_path):
    cfg = MetaworldRecordConfig(
        env=MetaworldTasksConfig(task="reach-v3,fly-v3"), dataset=OutputDatasetConfig(root=tmp_path / "out")
    )
    with pytest.raises(ValueError, match=r"--env\.task.*fly-v3") as error:
        record(cfg)
    assert "MT10" in str(error.value) and "push-v3" in str(error.value)
    assert not (tmp_path / "out").exists()


def test_existing_root_is_an_error_naming_the_flag(tmp_path):
    with pytest.raises(FileExistsError, match="--dataset.root"):
        record(
            MetaworldRecordConfig(
                env=MetaworldTasksConfig(task="reach-v3"), dataset=OutputDatasetConfig(root=tmp_path)
            )
        )


def test_named_splits():
    assert len(resolve_tasks("MT10")) == 10
    assert set(resolve_tasks("MT50")) == set(TASK_DESCRIPTIONS)
    for benchmark, num_train, num_test in (("ML10", 10, 5), ("ML45", 45, 5)):
        train, test = resolve_tasks(f"{benchmark}_train"), resolve_tasks(f"{benchmark}_test")
        assert (len(train), len(test)) == (num_train, num_test)
        assert not set(train) & set(test)
    for group, tasks in DIFFICULTY_TO_TASKS.items():
        assert resolve_tasks(group) == tasks
    assert all(set(tasks) <= set(TASK_DESCRIPTIONS) for tasks in SPLITS.values())
    # Comma lists mix splits and tasks, keep the first occurrence order and drop repeats.
    assert resolve_tasks("reach-v3, ML10_test,reach-v3") == ["reach-v3", *resolve_tasks("ML10_test")]
