"""The shared SAC warm start of Cheetah-Vel zoos: relabelled replay, exact folding of the velocity input,
storage without pickle and reuse, the teacher as a zoo policy at any velocity."""

import logging

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.wrappers import FlattenObservation

pytest.importorskip("stable_baselines3")
import stable_baselines3 as sb3  # noqa: E402

from lerobot_hyper_envs.cheetah_vel import GYM_ID, VELOCITIES, register_gym_env  # noqa: E402
from lerobot_hyper_envs.cheetah_vel.env import cheetah_vel_reward  # noqa: E402
from lerobot_hyper_envs.zoo.sac import sac_policy_kwargs  # noqa: E402
from lerobot_hyper_envs.zoo.warm_start import (  # noqa: E402
    NETWORKS_FILE,
    LogProgress,
    specialise,
    teacher_policy_at,
    train_teacher,
)
from lerobot_policy_hyper.gen_hyprl.zoo.featurizer import act  # noqa: E402
from lerobot_policy_hyper.gen_hyprl.zoo.format import ZooArchitecture  # noqa: E402

ARCHITECTURE = ZooArchitecture(dims=(17, 16, 16, 6), state_keys=("observation.state",))
TRAIN_VELOCITIES = [VELOCITIES[1], VELOCITIES[30]]
SAC_KWARGS = {"learning_starts": 50, "batch_size": 32, "learning_rate": 3e-4}
register_gym_env()


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    env = gym.make(GYM_ID, target_velocity=VELOCITIES[1], render_mode=None)
    cache = tmp_path_factory.mktemp("zoo") / "warm_start"
    staging = cache.with_name("warm_start.partial")
    return train_teacher(
        env, TRAIN_VELOCITIES, 200, 0, sac_policy_kwargs(ARCHITECTURE), SAC_KWARGS, cache, staging
    ), cache


def test_replay_is_relabelled_with_training_velocities(teacher):
    model, _ = teacher
    buffer = model.replay_buffer
    assert buffer.pos == 200 and model.observation_space.shape == (18,)
    stored_targets = buffer.observations[:200, 0, -1]
    assert set(stored_targets) <= set(np.float32(TRAIN_VELOCITIES))
    rows = np.arange(200).repeat(3)
    samples = buffer._get_samples(rows)  # what buffer.sample returns for these rows
    targets = samples.observations[:, -1].numpy()
    assert set(targets) == set(np.float32(TRAIN_VELOCITIES))  # both velocities drawn
    torch.testing.assert_close(samples.next_observations[:, -1], samples.observations[:, -1])
    torch.testing.assert_close(
        samples.observations[:, :-1], torch.from_numpy(buffer.observations[rows, 0, :-1])
    )
    # The reward is recomputed for the drawn target from the stored forward velocity and action.
    expected = cheetah_vel_reward(buffer.x_velocities[rows, 0], buffer.actions[rows, 0], targets)
    np.testing.assert_allclose(samples.rewards[:, 0].numpy(), expected, rtol=1e-5, atol=1e-5)


def test_specialised_student_is_the_teacher_at_one_velocity(teacher):
    model, _ = teacher
    velocity = TRAIN_VELOCITIES[1]
    env = FlattenObservation(gym.make(GYM_ID, target_velocity=velocity, render_mode=None))
    student = sb3.SAC(
        "MlpPolicy",
        env,
        seed=1,
        device="cpu",
        policy_kwargs=sac_policy_kwargs(ARCHITECTURE),
        **{**SAC_KWARGS, "learning_starts": 0},
    )
    specialise(model, velocity, student)
    states, actions = torch.randn(9, 17), torch.rand(9, 6) * 2 - 1
    with_target = torch.cat([states, torch.full((9, 1), velocity)], dim=1)
    with torch.no_grad():
        actions_taken = student.actor(states, deterministic=True)
        torch.testing.assert_close(actions_taken, model.actor(with_target, deterministic=True))
        for mine, theirs in ((student.critic, model.critic), (student.critic_target, model.critic_target)):
            for q_student, q_teacher in zip(mine(states, actions), theirs(with_target, actions), strict=True):
                torch.testing.assert_close(q_student, q_teacher)
    assert student.log_ent_coef.item() == pytest.approx(model.log_ent_coef.item())
    # Its replay buffer holds the teacher's transitions, rewarded for this velocity, without the velocity
    # entry.
    buffer = student.replay_buffer
    assert buffer.pos == 200 and buffer.observations.shape[-1] == 17
    np.testing.assert_array_equal(buffer.observations[:200], model.replay_buffer.observations[:200, :, :-1])
    # Episode ends are time limits, not terminal states, in the student's buffer as in the teacher's.
    assert buffer.dones[:200].sum() == buffer.timeouts[:200].sum() == 1
    np.testing.assert_allclose(
        buffer.rewards[:200, 0],
        cheetah_vel_reward(model.replay_buffer.x_velocities[:200, 0], buffer.actions[:200, 0], velocity),
        rtol=1e-6,
    )
    student.learn(total_timesteps=20)  # trains from the first step on the filled buffer
    assert student.num_timesteps == 20
    env.close()


def test_a_saved_teacher_is_reused_only_for_the_same_run(teacher):
    model, cache = teacher
    assert (cache / NETWORKS_FILE).exists() and not cache.with_name("warm_start.partial").exists()
    env = gym.make(GYM_ID, target_velocity=VELOCITIES[1], render_mode=None)
    reused = train_teacher(
        env,
        TRAIN_VELOCITIES,
        200,
        0,
        sac_policy_kwargs(ARCHITECTURE),
        SAC_KWARGS,
        cache,
        cache.with_name("warm_start.partial"),
    )
    assert reused.num_timesteps == 200
    for name in ("actor", "critic", "critic_target"):
        for a, b in zip(getattr(reused, name).parameters(), getattr(model, name).parameters(), strict=True):
            torch.testing.assert_close(a, b)
    assert reused.log_ent_coef.item() == pytest.approx(model.log_ent_coef.item())
    for name in ("observations", "actions", "rewards", "dones", "timeouts", "x_velocities"):
        mine, theirs = getattr(reused.replay_buffer, name), getattr(model.replay_buffer, name)
        np.testing.assert_array_equal(mine[:200], theirs[:200])
    assert reused.replay_buffer.pos == 200
    with pytest.raises(ValueError, match=r"other settings \(\['steps', 'velocities'\]\)"):
        train_teacher(
            env,
            TRAIN_VELOCITIES[:1],
            100,
            0,
            sac_policy_kwargs(ARCHITECTURE),
            SAC_KWARGS,
            cache,
            cache.with_name("warm_start.partial"),
        )


def test_the_teacher_runs_as_a_zoo_policy_at_any_velocity(teacher):
    """The warm start's actor with its velocity input set to an unseen velocity: the Cheetah-Vel reference."""
    model, cache = teacher
    velocity = VELOCITIES[2]  # a test velocity: never trained on
    states = torch.randn(5, 17)
    with torch.no_grad():
        expected = model.actor(torch.cat([states, torch.full((5, 1), velocity)], dim=1), deterministic=True)
    torch.testing.assert_close(
        act(states, teacher_policy_at(cache, velocity), ARCHITECTURE), expected, atol=1e-5, rtol=1e-5
    )


def test_training_logs_its_progress(caplog):
    env = FlattenObservation(gym.make(GYM_ID, target_velocity=VELOCITIES[1], render_mode=None))
    model = sb3.SAC("MlpPolicy", env, seed=0, device="cpu", learning_starts=100)
    with caplog.at_level(logging.INFO):
        model.learn(total_timesteps=30, callback=LogProgress(30, every=10))
    messages = [record.getMessage() for record in caplog.records]
    steps = [message.split(",")[0] for message in messages if message.startswith("SAC warm start")]
    assert steps == [f"SAC warm start: step {n}/30" for n in (10, 20, 30)]
