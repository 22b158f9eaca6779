"""`--env.type=mw_multitask` against LeRobot's own Meta-World env, in the real simulator and through the real
CLIs.

With the same start state and the same expert actions, both envs reach success at the same step and report it
the same way (`info["final_info"]["is_success"]` of the vector env, what LeRobot's rollout reads): reach-v3
after 37 steps and button-press-topdown-v3 after 62 for seed 7.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import SMALL_DETACH_OVERRIDES, make_tiny_dataset
from lerobot.envs import factory
from lerobot.envs.configs import MetaworldEnv as LeRobotMetaworldConfig
from lerobot.envs.metaworld import TASK_DESCRIPTIONS
from lerobot.envs.utils import add_envs_task, env_to_policy_features, preprocess_observation
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE

import lerobot_policy_hyper  # noqa: F401  (registers --env.type=mw_multitask as LeRobot's CLIs do)
from lerobot_hyper.images import resize_uint8_hwc
from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig
from lerobot_hyper_envs.metaworld.env import MetaworldTaskEnv, make_vector_env
from lerobot_hyper_envs.metaworld.record import MetaworldRecordConfig, MetaworldTasksConfig, dataset_features
from lerobot_hyper_envs.metaworld.splits import ML10_TEST

BIN = Path(sys.executable).parent
TASKS = ("reach-v3", "button-press-topdown-v3")
SEED = 7
IMAGE_SIZE = 32


def make_env(cfg, n_envs: int) -> dict:
    """LeRobot's make_env, looked up when called: importing the plugin reroutes it on LeRobot 0.4 (as in the
    CLIs)."""
    return factory.make_env(cfg, n_envs=n_envs)


def only_vector_env(envs: dict):
    (task_envs,) = envs.values()
    (vec_env,) = task_envs.values()
    return vec_env


def expert_action(vec_env) -> np.ndarray:
    """Meta-World's scripted expert on each sub-env's simulator state (both envs keep it in `_env`)."""
    actions = [env.expert_policy.get_action(env._env._get_obs()) for env in vec_env.envs]
    return np.clip(np.stack(actions), -1, 1).astype(np.float32)


def success_step(info: dict) -> bool:
    return "final_info" in info and bool(info["final_info"]["is_success"][0])


@pytest.mark.parametrize("task", TASKS)
def test_expert_succeeds_at_the_same_step_as_in_lerobots_env(task):
    ours = only_vector_env(make_env(MetaworldMultitaskEnvConfig(task=task, obs_type="agent_pos"), n_envs=1))
    theirs = only_vector_env(make_env(LeRobotMetaworldConfig(task=task), n_envs=1))
    ours_obs, _ = ours.reset(seed=[SEED])
    # LeRobot 0.4.4 draws positions from NumPy's global RNG: give its env the start state ours drew from the
    # seed.
    theirs.envs[0]._env._last_rand_vec = ours.envs[0]._env._last_rand_vec.copy()
    theirs.envs[0]._env._freeze_rand_vec = True
    theirs_obs, _ = theirs.reset(seed=[SEED])
    steps = {}
    for step in range(1, 501):
        np.testing.assert_array_equal(ours_obs["agent_pos"], theirs_obs["agent_pos"])
        action = expert_action(ours)
        ours_obs, ours_reward, ours_terminated, _, ours_info = ours.step(action)
        theirs_obs, theirs_reward, theirs_terminated, _, theirs_info = theirs.step(action)
        np.testing.assert_array_equal(ours_reward, theirs_reward)
        assert ours_terminated == theirs_terminated
        for name, info in (("ours", ours_info), ("theirs", theirs_info)):
            if success_step(info):
                steps.setdefault(name, step)
        if ours_terminated[0]:
            break
    ours.close()
    theirs.close()
    assert steps.get("ours") is not None and steps["ours"] == steps.get("theirs") == step, steps
    assert step == {"reach-v3": 37, "button-press-topdown-v3": 62}[task]


def test_episode_replays_its_end_until_the_next_rollout():
    vec_env = only_vector_env(
        make_env(MetaworldMultitaskEnvConfig(task="reach-v3", obs_type="agent_pos"), n_envs=2)
    )
    vec_env.reset(seed=[SEED, SEED + 1])
    ended = None
    for _ in range(500):
        observation, reward, terminated, truncated, info = vec_env.step(expert_action(vec_env))
        if terminated[0]:
            ended = observation["agent_pos"][0].copy()
            break
    # LeRobot keeps stepping finished sub-envs until all are done; they stand still and report their end
    # again.
    for _ in range(3):
        observation, reward, *_ = vec_env.step(np.ones((2, 4), np.float32))
        np.testing.assert_array_equal(observation["agent_pos"][0], ended)
        assert reward[0] == 0.0
    observation, _ = vec_env.reset(seed=[SEED, SEED + 1])
    assert not np.array_equal(observation["agent_pos"][0], ended)  # a new rollout starts from the seed again
    vec_env.close()


def test_observations_match_the_recorders_dataset_features():
    cfg = MetaworldMultitaskEnvConfig(task="reach-v3", observation_size=IMAGE_SIZE, full_state=True)
    vec_env = only_vector_env(make_env(cfg, n_envs=2))
    raw, _ = vec_env.reset(seed=[SEED, SEED + 1])
    assert raw["pixels"].shape == (2, IMAGE_SIZE, IMAGE_SIZE, 3) and raw["pixels"].dtype == np.uint8
    observation = preprocess_observation(raw)
    recorded = dataset_features(
        MetaworldRecordConfig(
            env=MetaworldTasksConfig(task="reach-v3"), image_size=IMAGE_SIZE, full_state=True
        )
    )
    assert set(observation) == {OBS_IMAGE, OBS_STATE, OBS_ENV_STATE} == set(recorded) - {ACTION}
    for key, value in observation.items():
        assert value.dtype == torch.float32
        shape = recorded[key]["shape"]
        assert tuple(value.shape[1:]) == (
            (shape[2], shape[0], shape[1]) if key == OBS_IMAGE else tuple(shape)
        )
    assert 0.0 <= observation[OBS_IMAGE].min() and observation[OBS_IMAGE].max() <= 1.0
    torch.testing.assert_close(observation[OBS_STATE], observation[OBS_ENV_STATE][:, :4])
    features = env_to_policy_features(cfg)
    assert {key: tuple(f.shape) for key, f in features.items()} == {
        ACTION: (4,),
        OBS_IMAGE: (3, IMAGE_SIZE, IMAGE_SIZE),
        OBS_STATE: (4,),
        OBS_ENV_STATE: (39,),
    }
    vec_env.close()


def test_frames_are_close_to_lerobots_resized_frames():
    ours = only_vector_env(make_env(MetaworldMultitaskEnvConfig(task="push-v3"), n_envs=1))
    ours_frame = ours.reset(seed=[SEED])[0]["pixels"][0].astype(float)
    theirs = only_vector_env(make_env(LeRobotMetaworldConfig(task="push-v3"), n_envs=1))
    theirs.envs[0]._env._last_rand_vec = ours.envs[0]._env._last_rand_vec.copy()
    theirs.envs[0]._env._freeze_rand_vec = True
    # What lerobot-hyper-record stores: LeRobot's 480x480 frame resized to the policy's resolution.
    recorded = resize_uint8_hwc(theirs.reset(seed=[SEED])[0]["pixels"][0], 128).astype(float)
    mean_abs_diff = np.abs(ours_frame - recorded).mean()
    psnr = 10 * np.log10(255**2 / np.mean((ours_frame - recorded) ** 2))
    assert mean_abs_diff < 1.0 and psnr > 35, (mean_abs_diff, psnr)  # of 255; here about 0.9 and 37 dB
    ours.close()
    theirs.close()


def test_groups_task_ids_and_task_strings():
    envs = make_env(MetaworldMultitaskEnvConfig(task="ML10_test,reach-v3", obs_type="agent_pos"), n_envs=2)
    assert list(envs) == ["ML10_test", "reach-v3"]
    assert [vec.call("task")[0] for vec in envs["ML10_test"].values()] == ML10_TEST
    assert list(envs["ML10_test"]) == list(range(len(ML10_TEST)))
    for task_envs in envs.values():
        for vec_env in task_envs.values():
            observation, _ = vec_env.reset(seed=[SEED, SEED + 1])
            task = vec_env.call("task")[0]
            # What LeRobot's rollout hands the policy as `task`: LeRobot's own instruction for the task.
            assert (
                add_envs_task(vec_env, preprocess_observation(observation))["task"]
                == [TASK_DESCRIPTIONS[task]] * 2
            )
            vec_env.close()


def test_worker_processes_run_the_same_episodes_as_one_process():
    kwargs = {"task": "reach-v3", "n_envs": 2, "obs_type": "agent_pos", "full_state": True}
    in_process, in_workers = make_vector_env(**kwargs), make_vector_env(**kwargs, use_async=True)
    observations = [vec_env.reset(seed=[SEED, SEED + 1])[0] for vec_env in (in_process, in_workers)]
    for _ in range(5):  # positions come from the seeds, so the workers start where this process does
        np.testing.assert_array_equal(
            observations[0]["environment_state"], observations[1]["environment_state"]
        )
        action = expert_action(in_process)
        observations = [vec_env.step(action)[0] for vec_env in (in_process, in_workers)]
    assert in_workers.call("task_description") == (TASK_DESCRIPTIONS["reach-v3"],) * 2
    in_process.close()
    in_workers.close()


def test_only_the_task_being_evaluated_holds_worker_processes():
    # LeRobot closes its envs only after the last task: ML45's 50 tasks x 2 workers would exhaust the memory.
    envs = MetaworldMultitaskEnvConfig(task="reach-v3,push-v3", obs_type="agent_pos").build_vector_envs(
        n_envs=2, use_async_envs=True
    )
    (first,), (second,) = (group.values() for group in envs.values())
    first.reset(seed=[SEED, SEED + 1])
    first_workers = first._workers.processes
    second.reset(seed=[SEED, SEED + 1])
    assert first._workers is None and not any(process.is_alive() for process in first_workers)
    assert second._workers is not None
    # A later evaluation round (lerobot-train's --eval_freq) restarts a task's workers.
    observation, _ = first.reset(seed=[SEED, SEED + 1])
    assert observation["agent_pos"].shape == (2, 4) and second._workers is None
    first.close()
    second.close()


def test_one_task_builds_through_the_gym_registry():
    cfg = MetaworldMultitaskEnvConfig(task="reach-v3", obs_type="agent_pos")
    env = gym.make(cfg.gym_id, **cfg.gym_kwargs)  # LeRobot 0.4's make_env path for plugin envs
    assert isinstance(env, MetaworldTaskEnv) and env.task_description == TASK_DESCRIPTIONS["reach-v3"]
    env.close()
    with pytest.raises(ValueError, match="names 5 tasks"):
        MetaworldMultitaskEnvConfig(task="ML10_test").gym_kwargs  # noqa: B018  (the property raises)


def test_episodes_can_run_on_past_success():
    """success_ends_episode=False: the episode goes on after the expert's success, which info reports at each
    step and final_info at the step limit."""
    env = MetaworldTaskEnv("reach-v3", obs_type="agent_pos", episode_length=60, success_ends_episode=False)
    env.reset(seed=SEED)
    successes = []
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(
            np.clip(env.expert_policy.get_action(env.raw_observation), -1, 1).astype(np.float32)
        )
        successes.append(info["is_success"])
        assert not terminated
    assert truncated and info["final_info"]["is_success"] and successes.index(True) == 36  # step 37, as above
    env.close()


def test_unknown_task_names_the_valid_ones():
    with pytest.raises(
        ValueError, match=r"unknown: \['pick-up-the-moon'\].*Valid splits: MT10, MT50.*reach-v3"
    ):
        MetaworldMultitaskEnvConfig(task="reach-v3,pick-up-the-moon")
    with pytest.raises(ValueError, match="obs_type"):
        MetaworldMultitaskEnvConfig(task="reach-v3", obs_type="depth")


def run(*args) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run([str(a) for a in args], capture_output=True, text=True, env=env)
    assert result.returncode == 0, f"{args[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
    return result.stdout + result.stderr


ENV_FLAGS = [
    "--env.type=mw_multitask",
    f"--env.observation_size={IMAGE_SIZE}",
    "--env.episode_length=8",
    "--eval.n_episodes=2",
    "--eval.batch_size=2",
]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A tiny detach trained by lerobot-train, which also evaluates it in mw_multitask (--eval_freq)."""
    out = tmp_path_factory.mktemp("mw_multitask")
    make_tiny_dataset(out / "data", image_size=IMAGE_SIZE)
    log = run(
        BIN / "lerobot-train",
        "--policy.type=detach",
        *[f"--policy.{k}={v}" for k, v in SMALL_DETACH_OVERRIDES.items()],
        "--policy.push_to_hub=false",
        "--dataset.repo_id=local/tiny",
        f"--dataset.root={out / 'data'}",
        "--batch_size=4",
        "--steps=2",
        "--save_freq=2",
        "--eval_freq=2",
        "--num_workers=0",
        "--wandb.enable=false",
        *ENV_FLAGS,
        "--env.task=reach-v3",
        f"--output_dir={out / 'train'}",
    )
    assert "Eval policy at step 2" in log and "'task_group': 'reach-v3'" in log
    return out / "train" / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_eval_reports_every_task_and_the_plot_shows_them(checkpoint, tmp_path):
    run(
        BIN / "lerobot-eval",
        f"--policy.path={checkpoint}",
        *ENV_FLAGS,
        f"--env.task={','.join(TASKS)}",
        f"--output_dir={tmp_path}",
    )
    eval_info = json.loads((tmp_path / "eval_info.json").read_text())
    assert [
        (t["task_group"], t["task_id"], len(t["metrics"]["successes"])) for t in eval_info["per_task"]
    ] == [(task, 0, 2) for task in TASKS]
    assert list(eval_info["per_group"]) == list(TASKS)
    assert eval_info["overall"]["n_episodes"] == 4

    plot = "lerobot_hyper_envs.metaworld.plot_success"
    out = run(sys.executable, "-m", plot, f"--eval_info={tmp_path / 'eval_info.json'}")
    assert (tmp_path / "success_per_task.png").stat().st_size > 0
    assert all(task in out for task in TASKS) and "overall: 0.0% of 4 episodes" in out


@pytest.mark.slow
def test_worker_processes_give_lerobot_eval_the_same_episodes(checkpoint, tmp_path):
    # --eval.use_async_envs=true steps each sub-env in its own process (the two cores); the episodes, their
    # rewards and successes, and the videos lerobot-eval renders through call("render") must not change.
    infos = {}
    for mode in ("false", "true"):
        run(
            BIN / "lerobot-eval",
            f"--policy.path={checkpoint}",
            *ENV_FLAGS,
            "--env.task=reach-v3",
            f"--eval.use_async_envs={mode}",
            f"--output_dir={tmp_path / mode}",
        )
        infos[mode] = json.loads((tmp_path / mode / "eval_info.json").read_text())
        assert len(list((tmp_path / mode).rglob("*.mp4"))) == 2
    (sync_task,), (async_task,) = infos["false"]["per_task"], infos["true"]["per_task"]
    for metric in ("sum_rewards", "max_rewards", "successes"):
        assert async_task["metrics"][metric] == pytest.approx(sync_task["metrics"][metric]), metric


def test_a_state_only_env_never_renders_even_for_eval_videos(monkeypatch):
    def no_render(self):
        raise AssertionError("a state-only env rendered the camera")

    monkeypatch.setattr(MetaworldTaskEnv, "_camera_frame", no_render)
    cfg = MetaworldMultitaskEnvConfig(task="reach-v3", obs_type="agent_pos", full_state=True)
    vec_env = only_vector_env(make_env(cfg, n_envs=2))
    observation, _ = vec_env.reset(seed=[SEED, SEED + 1])
    assert set(observation) == {"agent_pos", "environment_state"}
    vec_env.step(expert_action(vec_env))
    frames = vec_env.call("render")  # what LeRobot's rollout records videos from
    assert all(frame.shape == (16, 16, 3) and not frame.any() for frame in frames)
    vec_env.close()
    with_videos = only_vector_env(
        make_env(
            MetaworldMultitaskEnvConfig(
                task="reach-v3", obs_type="agent_pos", render_videos=True, observation_size=32
            ),
            n_envs=1,
        )
    )
    monkeypatch.undo()
    with_videos.reset(seed=[SEED])
    assert with_videos.call("render")[0].shape == (32, 32, 3) and with_videos.call("render")[0].any()
    with_videos.close()
