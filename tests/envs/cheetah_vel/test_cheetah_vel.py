"""Cheetah-Vel in the real MuJoCo simulator: task protocol, reward semantics, LeRobot env config,
lerobot-eval."""

import json
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.envs import factory
from lerobot.envs.configs import EnvConfig

from lerobot_hyper_envs import register_env_types
from lerobot_hyper_envs.cheetah_vel import GYM_ID, CheetahVelEnvConfig, register_gym_env
from lerobot_hyper_envs.cheetah_vel.env import CTRL_COST_WEIGHT, EPISODE_LENGTH
from lerobot_hyper_envs.cheetah_vel.tasks import (
    SPLITS,
    TEST_TASKS,
    TRAIN_TASKS,
    VELOCITIES,
    instruction_for_velocity,
    resolve_task_indices,
    velocity_from_instruction,
)


@pytest.fixture(autouse=True, scope="module")
def registered():
    register_env_types()
    register_gym_env()


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """The networks here are tiny and the machine has 2 shared cores: more torch threads only contend."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_prompt_dt_velocities_and_splits():
    assert np.allclose(VELOCITIES, np.linspace(0.075, 3.0, 40))
    assert TEST_TASKS == (2, 7, 15, 23, 26)
    assert len(TRAIN_TASKS) == 35 and not set(TRAIN_TASKS) & set(TEST_TASKS)
    assert set(TRAIN_TASKS) | set(TEST_TASKS) == set(range(40))
    subsets = [set(SPLITS[f"train_{k}"]) for k in (10, 20, 25)]
    assert [len(s) for s in subsets] == [10, 20, 25]
    assert (
        subsets[0] < subsets[1] < subsets[2] < set(TRAIN_TASKS)
    )  # nested ablations, test velocities excluded
    assert resolve_task_indices("test,3,2") == [2, 7, 15, 23, 26, 3]
    for bad in ("40", "velocity_3", ""):
        with pytest.raises(ValueError, match="--env.task"):
            resolve_task_indices(bad)


def test_instruction_carries_the_velocity_exactly():
    for velocity in VELOCITIES:
        assert velocity_from_instruction(instruction_for_velocity(velocity)) == pytest.approx(
            velocity, abs=1e-9
        )
    with pytest.raises(ValueError, match="no target velocity"):
        velocity_from_instruction("open the drawer")


def test_reward_tracks_the_target_velocity():
    target = VELOCITIES[20]
    env = gym.make(GYM_ID, disable_env_checker=True, target_velocity=target, task="20", render_mode=None)
    try:
        observation, info = env.reset(seed=0)
        assert observation["agent_pos"].shape == (17,) and info["is_success"] is False
        assert (
            env.unwrapped is env
        )  # no wrappers: LeRobot reads task_description / _max_episode_steps directly
        assert (
            env.task_description == instruction_for_velocity(target)
            and env._max_episode_steps == EPISODE_LENGTH
        )
        rng = np.random.default_rng(0)
        x_before, dt = info["x_position"], env.dt
        for step in range(1, EPISODE_LENGTH + 1):
            action = rng.uniform(-1, 1, 6).astype(np.float32)
            observation, reward, terminated, truncated, info = env.step(action)
            velocity = (info["x_position"] - x_before) / dt
            x_before = info["x_position"]
            assert velocity == pytest.approx(info["x_velocity"])
            assert reward == pytest.approx(
                -abs(velocity - target) - CTRL_COST_WEIGHT * np.sum(action**2), rel=1e-5
            )
            assert not terminated and truncated == (step == EPISODE_LENGTH)
    finally:
        env.close()


def test_env_config_builds_lerobot_envs():
    assert EnvConfig.get_choice_class("cheetah_vel") is CheetahVelEnvConfig
    cfg = CheetahVelEnvConfig(task="2")
    assert cfg.gym_id == GYM_ID and GYM_ID in gym.registry
    assert cfg.gym_kwargs["target_velocity"] == VELOCITIES[2]
    with pytest.raises(ValueError, match="names 5 velocities"):
        CheetahVelEnvConfig(task="test").gym_kwargs  # noqa: B018  (the property raises)
    with pytest.raises(ValueError, match="--env.task"):
        CheetahVelEnvConfig(task="train_11")

    # LeRobot's own make_env (LeRobot 0.7: from sim_settings(); 0.4.4: routed to build_vector_envs): one group
    # per item of --env.task, one vector env per velocity.
    envs = factory.make_env(
        CheetahVelEnvConfig(task="test,1", render_mode=None), n_envs=2
    )  # looked up when called
    assert {group: sorted(tasks) for group, tasks in envs.items()} == {"test": list(TEST_TASKS), "1": [1]}
    for index, vector_env in [*envs["test"].items(), *envs["1"].items()]:
        observation, _ = vector_env.reset(seed=0)
        # The state; on LeRobot 0.7 also the video frame (`lerobot_hyper_envs.envhub`), an image.
        assert [value.shape for value in observation.values() if value.dtype != np.uint8] == [(2, 17)]
        assert vector_env.call("task_description") == (instruction_for_velocity(VELOCITIES[index]),) * 2
        assert vector_env.call("_max_episode_steps") == (EPISODE_LENGTH,) * 2
        vector_env.close()
    # Observations already have LeRobot's keys: LeRobot adds no env processing step, beyond dropping LeRobot
    # 0.7's video frame.
    from lerobot_hyper_envs.envhub import DropVideoFrameStep
    from lerobot_policy_hyper.detach.configuration_detach import DetachConfig

    pre, post = factory.make_env_pre_post_processors(
        env_cfg=cfg, policy_cfg=DetachConfig(text_encoder="minilm")
    )
    assert all(isinstance(step, DropVideoFrameStep) for step in pre.steps) and len(post.steps) == 0


def test_video_frames_have_the_configured_size_and_effects():
    frames = {}
    for effects in (False, True):
        env = gym.make(
            GYM_ID, **CheetahVelEnvConfig(task="2", render_size=96, render_effects=effects).gym_kwargs
        )
        env.reset(seed=0)
        frames[effects] = env.render()
        env.close()
    assert frames[False].shape == frames[True].shape == (96, 96, 3)
    # The floor's reflection of the cheetah (and the shadow) are only in the frame with effects.
    assert np.abs(frames[True].astype(int) - frames[False].astype(int)).mean() > 1


@pytest.mark.slow
def test_lerobot_eval_reports_average_return(tmp_path):
    """A SAC zoo on one training velocity -> a gen_hyprl generator -> one `lerobot-eval` on two unseen test
    velocities, reported per velocity and averaged."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.scripts.lerobot_eval import main as eval_main

    from lerobot_hyper_envs.zoo.build import main as zoo_main
    from lerobot_policy_hyper.gen_hyprl import GenHypRLConfig
    from lerobot_policy_hyper.gen_hyprl.zoo.format import PolicyZoo

    zoo_root = tmp_path / "zoo"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(
            sys,
            "argv",
            [
                "lerobot-hyper-zoo",
                "--source=sac",
                "--env.type=cheetah_vel",
                "--env.task=1",
                f"--output_dir={zoo_root}",
                "--steps=300",
                "--save_from_step=200",
                "--save_every=100",
                "--sac_learning_starts=100",
                "--sac_batch_size=64",
                "--hidden_dim=16",
                "--eval_episodes=1",
                "--rollout_episodes=1",
            ],
        )
        zoo_main()
    zoo = PolicyZoo(zoo_root)
    assert [(e.task, e.step, e.task_parameter) for e in zoo.manifest.entries] == [
        ("1", 200, VELOCITIES[1]),
        ("1", 300, VELOCITIES[1]),
    ]
    assert all(e.mean_return < 0 and e.success is None for e in zoo.manifest.entries)

    # Each checkpoint's own rollout, a whole 200-step episode (no success to stop at).
    assert [e.rollout_episodes for e in zoo.manifest.entries] == [[0], [1]]
    meta = LeRobotDatasetMetadata(f"local/{zoo_root.name}_rollouts", root=zoo_root / "rollouts")
    assert meta.total_episodes == 2 and meta.total_frames == 2 * EPISODE_LENGTH
    config = GenHypRLConfig(
        stage="hyplatent",
        zoo_path=str(zoo_root),
        condition="task_parameter",
        noise_dim=4,
        device="cpu",
        push_to_hub=False,
        autoencoder_latent_dim=16,
        generator_hidden_dims=[16, 8],
        discriminator_hidden_dims=[16],
    )
    policy = make_policy(config, ds_meta=meta)
    batch = {
        "episode_index": torch.zeros(4, dtype=torch.long),
        "task": [instruction_for_velocity(VELOCITIES[1])] * 4,
    }
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    checkpoint = tmp_path / "policy"
    policy.save_pretrained(checkpoint)
    for processor in make_pre_post_processors(policy.config, dataset_stats=meta.stats):
        processor.save_pretrained(checkpoint)

    out = tmp_path / "eval"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(
            sys,
            "argv",
            [
                "lerobot-eval",
                f"--policy.path={checkpoint}",
                "--policy.use_hypformer=false",
                "--env.type=cheetah_vel",
                "--env.task=2,7",
                "--eval.n_episodes=1",
                "--eval.batch_size=1",
                f"--output_dir={out}",
            ],
        )
        eval_main()
    info = json.loads((out / "eval_info.json").read_text())
    assert [(t["task_group"], t["task_id"]) for t in info["per_task"]] == [("2", 2), ("7", 7)]
    returns = [t["metrics"]["sum_rewards"][0] for t in info["per_task"]]
    # Every step costs at least |v - target| + ctrl >= 0, so a return is negative and bounded by the episode
    # length.
    assert all(-50 * EPISODE_LENGTH < r < 0 for r in returns)
    assert info["overall"]["avg_sum_reward"] == pytest.approx(np.mean(returns))
    assert len(list((out / "videos").rglob("*.mp4"))) == 2
