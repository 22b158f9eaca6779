"""`lerobot-hyper-zoo` (lerobot_hyper_envs.zoo): SAC on Meta-World's state, each policy's own rollouts,
resuming an interrupted build, non-finite input, in the real simulators and LeRobotDatasets."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import (
    RECORDED_TASKS,
    REPO_ROOT,
    SAC_ZOO_EPISODE_LENGTH,
    SAC_ZOO_STEPS,
    SAC_ZOO_TASKS,
    run_zoo_builder,
)
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs import metaworld

from lerobot_hyper.target_mlp import MLPShape, kaiming_rows
from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig
from lerobot_hyper_envs.zoo import writer as zoo_writer
from lerobot_hyper_envs.zoo.rollouts import ZooEvaluator, rollout
from lerobot_hyper_envs.zoo.tasks import make_task_env
from lerobot_hyper_envs.zoo.writer import ZooResumeError
from lerobot_policy_hyper.gen_hyprl.zoo import PolicyZoo, ZooArchitecture, ZooFeaturizer, act

ZOO_DIMS = (52, 16, 16, 4)  # 4 x 4 x 3 image + 4-d state -> 16 -> 16 -> 4 actions


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_sac_zoo_learns_on_the_metaworld_state_and_records_each_policys_own_rollout(metaworld_sac_zoo):
    zoo = PolicyZoo(metaworld_sac_zoo)
    assert zoo.architecture.dims == (39, 16, 16, 4)
    assert (
        zoo.architecture.state_keys == ("observation.environment_state",)
        and zoo.architecture.image_key is None
    )
    assert torch.equal(zoo.input_mean, torch.zeros(39)) and torch.equal(zoo.input_std, torch.ones(39))
    entries = zoo.manifest.entries
    assert [(e.task, e.step) for e in entries] == [(t, s) for t in SAC_ZOO_TASKS for s in SAC_ZOO_STEPS]
    assert all(e.source == "sac" and e.success in (0.0, 1.0) and np.isfinite(e.mean_return) for e in entries)
    assert zoo.manifest.complete and zoo.manifest.post_success_steps == 3
    assert [e.rollout_episodes for e in entries] == [[k] for k in range(len(entries))]

    rollouts = LeRobotDataset(zoo.manifest.rollouts_repo_id, root=zoo.rollouts_root)
    assert rollouts.meta.total_episodes == len(entries)
    assert rollouts.meta.features["observation.environment_state"]["shape"] == (39,)
    assert rollouts.meta.features["observation.state"]["shape"] == (4,)
    columns = rollouts.hf_dataset.select_columns(
        ["episode_index", "observation.environment_state", "action"]
    ).with_format("torch")[:]
    featurizer = ZooFeaturizer(zoo.architecture, zoo.input_mean, zoo.input_std)
    tasks = {row["episode_index"]: row["tasks"] for row in rollouts.meta.episodes}
    for entry in entries:
        (episode,) = entry.rollout_episodes
        assert tasks[episode] == [entry.instruction]
        frames = columns["episode_index"] == episode
        assert frames.sum() <= SAC_ZOO_EPISODE_LENGTH
        # Every recorded action is what this policy does on the recorded state: the episode is its own
        # rollout.
        states = columns["observation.environment_state"][frames]
        actions = act(
            featurizer({"observation.environment_state": states}), zoo.load_weights(entry), zoo.architecture
        )
        torch.testing.assert_close(actions, columns["action"][frames], atol=1e-5, rtol=0)


class ScriptedExpert:
    """Meta-World's scripted expert acting on the batch's 39-d state (the env's full observation)."""

    def __init__(self, task: str):
        self.policy = metaworld.TASK_POLICY_MAPPING[task]()

    def __call__(self, batch):
        state = batch["observation.environment_state"][0].numpy()
        return torch.from_numpy(np.clip(self.policy.get_action(state), -1, 1)).float()[None]


def test_rollouts_run_past_success_for_the_post_success_states():
    """A recorded rollout continues `post_success_steps` steps after its success step; until then it is the
    episode lerobot-eval runs (which ends at success)."""
    env_cfg = MetaworldMultitaskEnvConfig(task="reach-v3", obs_type="agent_pos", full_state=True)
    recorded = {}
    for name, env_fn, post_success in (
        (
            "ends at success",
            lambda: gym.make("lerobot_hyper/MetaworldTask-v0", **env_cfg.env_kwargs("reach-v3")),
            None,
        ),
        ("runs on", lambda: make_task_env(env_cfg, "reach-v3"), 3),
    ):
        frames = []
        vector_env = gym.vector.SyncVectorEnv([env_fn])
        success, returns = rollout(
            vector_env,
            ScriptedExpert("reach-v3"),
            seed=7,
            post_success_steps=post_success,
            on_step=lambda batch, action, frames=frames: frames.append(batch),
        )
        vector_env.close()
        recorded[name] = (success[0], returns[0], frames)
    (success, returns, ends), (success_on, returns_on, runs_on) = recorded.values()
    assert (
        success and success_on and returns == pytest.approx(returns_on)
    )  # return counted up to success alike
    assert len(runs_on) == len(ends) + 3 and len(ends) < 100
    for a, b in zip(ends, runs_on, strict=False):
        torch.testing.assert_close(a["observation.environment_state"], b["observation.environment_state"])


def test_demos_end_with_the_same_post_success_states(tmp_path):
    """`lerobot-hyper-record --post_success_steps=3` records the states after success as the zoo records
    them."""
    from lerobot_hyper_envs.dataset_writer import OutputDatasetConfig
    from lerobot_hyper_envs.metaworld.record import MetaworldRecordConfig, MetaworldTasksConfig, record

    lengths = {}
    for steps in (0, 3):
        root = tmp_path / f"post{steps}"
        record(
            MetaworldRecordConfig(
                env=MetaworldTasksConfig(task="reach-v3"),
                episodes_per_task=1,
                dataset=OutputDatasetConfig(repo_id="local/post", root=root),
                obs_type="agent_pos",
                full_state=True,
                post_success_steps=steps,
            )
        )
        lengths[steps] = LeRobotDataset("local/post", root=root).meta.total_frames
    assert lengths[3] == lengths[0] + 3


def bc_zoo_flags(demos, out, **extra) -> list[str]:
    """A state-only behaviour-cloning zoo of the recorded demos, measured and recorded in mw_multitask."""
    flags = {
        "source": "bc",
        "dataset.repo_id": "local/metaworld_test",
        "dataset.root": demos,
        "output_dir": out,
        "image_size": 0,
        "hidden_dim": 8,
        "steps": 30,
        "save_from_step": 10,
        "save_every": 10,
        "seeds_per_task": 2,
        "env.type": "mw_multitask",
        "env.obs_type": "agent_pos",
        "env.episode_length": 15,
        "eval_episodes": 1,
        "rollout_episodes": 1,
        **extra,
    }
    return [f"--{key}={value}" for key, value in flags.items()]


def test_an_interrupted_build_resumes_to_the_uninterrupted_zoo(
    recorded_metaworld_root, tmp_path, monkeypatch
):
    reference, resumed = tmp_path / "reference", tmp_path / "resumed"
    run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, reference))

    # Interrupted (as by Ctrl-C) after the first policy of the second task was written.
    per_task = 2 * 3  # seeds x checkpoints
    calls = []
    original_add = zoo_writer.ZooWriter.add

    def add_then_interrupt(self, *args, **kwargs):
        entry = original_add(self, *args, **kwargs)
        calls.append(entry)
        if len(calls) == per_task + 1:
            raise KeyboardInterrupt
        return entry

    with monkeypatch.context() as patch:
        patch.setattr(zoo_writer.ZooWriter, "add", add_then_interrupt)
        with pytest.raises(KeyboardInterrupt):
            run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, resumed))
    manifest = json.loads((resumed / "manifest.json").read_text())
    assert manifest["completed_tasks"] == [RECORDED_TASKS[0]] and len(manifest["entries"]) == per_task
    orphan = resumed / calls[-1].file
    assert orphan.is_file() and (resumed / "rollouts_by_task" / f"001_{RECORDED_TASKS[1]}.partial").is_dir()
    finished = resumed / manifest["entries"][0]["file"]
    finished_bytes, finished_mtime = finished.read_bytes(), finished.stat().st_mtime_ns
    # Files the build did not write, in and beside its folders, are never touched.
    (resumed / "notes.txt").write_text("mine")
    (resumed / "policies" / f"001_{RECORDED_TASKS[1]}" / "mine.safetensors").write_text("mine")

    with pytest.raises(FileExistsError, match="--resume=true"):
        run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, resumed))
    run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, resumed), "--resume=true")

    zoo, expected = PolicyZoo(resumed), PolicyZoo(reference)
    assert zoo.manifest.complete and zoo.manifest.rollouts_repo_id == "local/resumed_rollouts"
    zoo.manifest.rollouts_repo_id = expected.manifest.rollouts_repo_id  # named after the folder
    assert (
        zoo.manifest.to_dict() == expected.manifest.to_dict()
    )  # same policies, measurements and rollout indices
    for entry in expected.manifest.entries:
        assert (resumed / entry.file).read_bytes() == (reference / entry.file).read_bytes()
    assert finished.read_bytes() == finished_bytes and finished.stat().st_mtime_ns == finished_mtime  # kept
    assert (resumed / "notes.txt").read_text() == "mine"
    assert (resumed / "policies" / f"001_{RECORDED_TASKS[1]}" / "mine.safetensors").read_text() == "mine"
    assert not list(resumed.rglob("*.partial")) and not (resumed / "rollouts_by_task").exists()
    ours = LeRobotDataset("local/resumed", root=zoo.rollouts_root).hf_dataset.with_format("numpy")[:]
    theirs = LeRobotDataset("local/reference", root=expected.rollouts_root).hf_dataset.with_format("numpy")[:]
    for key in ("episode_index", "observation.state", "action", "task_index"):
        np.testing.assert_array_equal(ours[key], theirs[key])

    # A complete zoo resumes to itself.
    run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, resumed), "--resume=true")
    assert PolicyZoo(resumed).manifest.entries == expected.manifest.entries


def test_resume_refuses_another_build(recorded_metaworld_root, tmp_path):
    out = tmp_path / "zoo"
    with pytest.raises(ZooResumeError, match="holds no zoo build to resume"):
        run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, out), "--resume=true")
    run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, out, steps=20))
    with pytest.raises(ZooResumeError, match=r"other settings \(steps: 20 -> 30\)"):
        run_zoo_builder(*bc_zoo_flags(recorded_metaworld_root, out), "--resume=true")


def test_an_interrupted_cheetah_build_reuses_its_warm_start(tmp_path, monkeypatch, capfd):
    from lerobot_hyper_envs.zoo.warm_start import BUFFER_FILE

    out = tmp_path / "zoo"
    flags = [
        "--source=sac",
        "--env.type=cheetah_vel",
        "--env.task=1,3",
        f"--output_dir={out}",
        "--steps=30",
        "--save_from_step=20",
        "--save_every=10",
        "--sac_learning_starts=20",
        "--sac_batch_size=16",
        "--sac_warm_start_steps=60",
        "--hidden_dim=8",
        "--eval_episodes=0",
        "--rollout_episodes=1",
        "--env.episode_length=20",
    ]

    def interrupt(self, *args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(zoo_writer.ZooWriter, "add", interrupt)  # at the first policy, after the warm start
        with pytest.raises(KeyboardInterrupt):
            run_zoo_builder(*flags)
    warm_start = out / "warm_start"
    saved = {path.name: path.read_bytes() for path in warm_start.iterdir()}
    # Nothing pickled: safetensors, NumPy arrays readable without pickle, JSON.
    assert sorted(saved) == ["replay_buffer.npz", "teacher.safetensors", "warm_start.json"]
    assert len(np.load(warm_start / BUFFER_FILE, allow_pickle=False)["actions"]) == 60

    capfd.readouterr()
    run_zoo_builder(*flags, "--resume=true")
    assert "Reusing the SAC warm start" in "".join(capfd.readouterr())
    assert {path.name: path.read_bytes() for path in warm_start.iterdir()} == saved
    zoo = PolicyZoo(out)
    assert zoo.manifest.complete and [(e.task, e.step) for e in zoo.manifest.entries] == [
        (t, s) for t in ("1", "3") for s in (20, 30)
    ]


def test_non_finite_demos_stop_the_build_with_the_key(tmp_path):
    root = tmp_path / "demos"
    features = {
        key: {"dtype": "float32", "shape": (4,), "names": None} for key in ("observation.state", "action")
    }
    dataset = LeRobotDataset.create(
        repo_id="local/nan", fps=10, root=root, features=features, use_videos=False
    )
    for step in range(5):
        action = np.full(4, np.nan if step == 3 else 0.1, dtype=np.float32)
        dataset.add_frame({"observation.state": np.zeros(4, np.float32), "action": action, "task": "reach"})
    dataset.save_episode()
    dataset.finalize()
    with pytest.raises(ValueError, match="'action' contains NaN"):
        run_zoo_builder(
            "--source=bc",
            "--dataset.repo_id=local/nan",
            f"--dataset.root={root}",
            f"--output_dir={tmp_path / 'zoo'}",
            "--image_size=0",
            "--steps=10",
            "--save_from_step=10",
        )


def test_sac_checkpoints_are_zoo_mlps():
    """The zoo's SAC weights run through `run_target_mlp` exactly as stable-baselines3's deterministic
    actor."""
    from gymnasium.wrappers import FlattenObservation
    from stable_baselines3 import SAC

    from lerobot_hyper_envs.cheetah_vel import GYM_ID
    from lerobot_hyper_envs.zoo.sac import sac_actor_weights

    env = FlattenObservation(gym.make(GYM_ID, target_velocity=1.0, render_mode=None))
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [24, 24]}, seed=0, device="cpu")
    architecture = ZooArchitecture(dims=(17, 24, 24, 6), state_keys=("observation.state",))
    observations = torch.randn(7, 17)
    expected, _ = model.predict(observations.numpy(), deterministic=True)
    actions = act(observations, sac_actor_weights(model), architecture)
    torch.testing.assert_close(actions, torch.from_numpy(expected), atol=1e-5, rtol=1e-5)
    env.close()


@pytest.mark.parametrize("env_type", ["metaworld", "mw_multitask"])
def test_zoo_policies_are_measured_in_either_metaworld_env(env_type, monkeypatch):
    """The zoo builder's evaluator runs one sub-env per policy in the real simulator and reports each one's
    success and return (episodes cut short: success semantics, not skill, are under test)."""
    from lerobot.envs.configs import MetaworldEnv

    import lerobot_policy_hyper  # noqa: F401  registers --env.type=mw_multitask

    if env_type == "metaworld":
        original_init = metaworld.MetaworldEnv.__init__

        def short_episodes(self, *args, **kwargs):  # LeRobot's env takes its step limit from Meta-World only
            original_init(self, *args, **kwargs)
            self._max_episode_steps = 5

        monkeypatch.setattr(metaworld.MetaworldEnv, "__init__", short_episodes)
        env_cfg = MetaworldEnv(task="reach-v3")
    else:
        env_cfg = MetaworldMultitaskEnvConfig(task="reach-v3", observation_size=32, episode_length=5)
    architecture = ZooArchitecture(
        dims=ZOO_DIMS, state_keys=("observation.state",), image_key="observation.image", image_size=4
    )
    evaluator = ZooEvaluator(env_cfg, ZooFeaturizer(architecture), episodes=1, seed=0)
    try:
        weights = kaiming_rows(MLPShape(ZOO_DIMS), count=2, generator=torch.Generator().manual_seed(0))
        measured = evaluator.measure(metaworld.TASK_DESCRIPTIONS["reach-v3"], weights)
    finally:
        evaluator.close()
    assert len(measured) == 2
    for measurement in measured:
        assert measurement.success in (0.0, 1.0) and measurement.mean_return is not None
    assert measured[0].mean_return != measured[1].mean_return  # two policies, two different rollouts


def test_policy_package_imports_no_simulator_or_rl_library():
    """What acting needs (format, featurizer, the policy) imports neither stable-baselines3 nor an env
    plugin."""
    import ast

    package = REPO_ROOT / "policies" / "lerobot_policy_hyper" / "gen_hyprl"
    for path in package.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else ([node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            )
            for name in names:
                assert not name.startswith(
                    ("stable_baselines3", "lerobot_hyper_envs", "metaworld", "gymnasium")
                ), f"{path.relative_to(package)} imports {name}"
