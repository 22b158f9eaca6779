"""LIBERO: the set-up's config and assets, the demo replay and the converter into the `lerobot/libero` schema,
and detach trained by `lerobot-train` on a replayed dataset and evaluated by `lerobot-eval --env.type=libero`
in the LIBERO simulator."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import (
    LIBERO_DEMO_STEPS,
    LIBERO_DEMOS,
    SMALL_DETACH_OVERRIDES,
    SMALL_GEN_HYPRL_OVERRIDES,
    run_cli as run,
)

pytestmark = pytest.mark.libero
BIN = Path(sys.executable).parent
NUM_DEMOS, STEPS = LIBERO_DEMOS, LIBERO_DEMO_STEPS
SCHEMA = {
    "observation.images.image": ("video", [256, 256, 3]),
    "observation.images.image2": ("video", [256, 256, 3]),
    "observation.state": ("float32", [8]),
    "action": ("float32", [7]),
}


def test_setup_points_hf_libero_at_the_asset_wheels():
    # The plugin before hf-libero, as in LeRobot's CLIs: it activates the set-up's LIBERO config; hf-libero
    # imported first, with no config active, would write and read ~/.libero instead.
    import lerobot_policy_hyper  # noqa: F401
    from lerobot_hyper_envs.libero.config import DEFAULT_CONFIG_DIR, asset_dir

    assets = asset_dir()
    from libero.libero import get_assets_path, get_libero_path

    assert Path(get_libero_path("assets")) == assets
    assert Path(get_assets_path()) == asset_dir()
    assert (asset_dir() / "scenes" / "libero_kitchen_tabletop_base_style.xml").is_file()
    assert Path(get_libero_path("init_states")).is_dir() and (DEFAULT_CONFIG_DIR / "config.yaml").is_file()


def test_replay_writes_the_lerobot_libero_schema(libero_replayed):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, instruction, printed = libero_replayed
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    features = {k: (v["dtype"], v["shape"]) for k, v in info["features"].items() if k in SCHEMA or "." in k}
    assert features == SCHEMA
    assert (info["total_episodes"], info["total_frames"]) == (NUM_DEMOS, NUM_DEMOS * STEPS)
    # The simulator is deterministic: replaying the actions from the first state retraces the recorded states.
    assert "demo.hdf5" in printed and " 0.00e+00" in printed
    dataset = LeRobotDataset("local/libero_test", root=root)
    item = dataset[0]
    assert item["task"] == instruction
    assert tuple(item["observation.images.image2"].shape) == (3, 256, 256)


def test_replayed_frames_are_what_lerobot_eval_shows_a_policy(libero_replayed, tmp_path):
    """Frame 0 equals LeRobot's LIBERO eval observation (env + LiberoProcessorStep) in the demo's first
    state."""
    import h5py
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.envs.libero import LiberoEnv
    from lerobot.envs.utils import preprocess_observation
    from lerobot.processor.env_processor import LiberoProcessorStep
    from libero.libero import benchmark

    root, _, _ = libero_replayed
    with h5py.File(root.parent / "demo.hdf5", "r") as f:
        first_state = np.asarray(f["data/demo_0/states"][0])
    env = LiberoEnv(
        benchmark.get_benchmark_dict()["libero_90"](),
        0,
        "libero_90",
        init_states=False,
        num_steps_wait=0,
        obs_type="pixels_agent_pos",
    )
    try:
        env.reset(seed=0)
        raw = env._format_raw_obs(env._env.set_init_state(first_state))
    finally:
        env.close()
    batched = {
        "pixels": {k: v[None] for k, v in raw["pixels"].items()},
        "robot_state": {
            g: {k: np.asarray(v)[None] for k, v in d.items()} for g, d in raw["robot_state"].items()
        },
    }
    expected = LiberoProcessorStep().observation(preprocess_observation(batched))
    item = LeRobotDataset("local/libero_test", root=root)[0]
    np.testing.assert_allclose(
        item["observation.state"].numpy(), expected["observation.state"][0].numpy(), atol=1e-6
    )
    # MP4 is lossy: compare the decoded frame with the simulator's up to compression noise.
    diff = (item["observation.images.image"] - expected["observation.images.image"][0]).abs().mean().item()
    assert diff < 0.03, diff


def make_wrist_image_source(replayed_root: Path, root: Path, size: int = 128):
    """The replayed frames under IPEC-COMMUNITY's key `observation.images.wrist_image`, at another size, as
    PNGs."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_hyper.images import resize_uint8_hwc
    from lerobot_hyper_envs.libero.schema import libero_features

    features = libero_features(video=False, image_size=size)
    features["observation.images.wrist_image"] = features.pop("observation.images.image2")
    source = LeRobotDataset("local/libero_test", root=replayed_root)
    target = LeRobotDataset.create("local/wrist", fps=10, features=features, root=root, use_videos=False)
    for index in range(len(source)):
        item = source[index]
        if index and item["frame_index"] == 0:
            target.save_episode()
        frame = {
            "observation.state": item["observation.state"].numpy(),
            "action": item["action"].numpy(),
            "task": item["task"],
        }
        for src, dst in (("image", "image"), ("image2", "wrist_image")):
            image = (item[f"observation.images.{src}"].permute(1, 2, 0) * 255).round().byte().numpy()
            frame[f"observation.images.{dst}"] = resize_uint8_hwc(image, size)
        target.add_frame(frame)
    target.save_episode()
    target.finalize()


def test_convert_maps_camera_keys_with_lerobots_rename_map(libero_replayed, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    make_wrist_image_source(libero_replayed[0], tmp_path / "wrist")
    args = [
        BIN / "lerobot-hyper-libero-convert",
        "--source.repo_id=local/wrist",
        f"--source.root={tmp_path / 'wrist'}",
        "--dataset.repo_id=local/converted",
        "--dataset.video=false",
    ]
    failed = subprocess.run(
        [str(a) for a in args + [f"--dataset.root={tmp_path / 'bad'}"]], capture_output=True, text=True
    )
    assert failed.returncode != 0
    assert "'observation.images.image2' is missing" in failed.stderr and "--rename_map" in failed.stderr
    assert (
        "has shape (128, 128, 3), expected (256, 256, 3)" not in failed.stderr
    )  # images are resized, not refused

    run(
        *args,
        f"--dataset.root={tmp_path / 'out'}",
        '--rename_map={"observation.images.wrist_image": "observation.images.image2"}',
    )
    converted = LeRobotDataset("local/converted", root=tmp_path / "out")
    assert set(SCHEMA) <= set(converted.meta.features)
    assert "observation.images.wrist_image" not in converted.meta.features
    assert converted.num_frames == NUM_DEMOS * STEPS and converted.num_episodes == NUM_DEMOS
    assert tuple(converted[0]["observation.images.image2"].shape) == (3, 256, 256)
    assert converted[0]["task"] == libero_replayed[1]


def lerobot_eval_libero(checkpoint: Path, out: Path) -> dict:
    """`lerobot-eval --env.type=libero --env.task=libero_90 --env.task_ids=[0]`, one 8-step episode."""
    run(
        BIN / "lerobot-eval",
        f"--policy.path={checkpoint}",
        "--env.type=libero",
        "--env.task=libero_90",
        "--env.task_ids=[0]",
        "--env.episode_length=8",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        f"--output_dir={out}",
    )
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert 0.0 <= info["overall"]["pc_success"] <= 100.0
    assert [(row["task_group"], row["task_id"]) for row in info["per_task"]] == [("libero_90", 0)]
    return info


def lerobot_train(root: Path, out: Path, *policy_args: str) -> Path:
    run(
        BIN / "lerobot-train",
        *policy_args,
        "--policy.push_to_hub=false",
        "--dataset.repo_id=local/libero_test",
        f"--dataset.root={root}",
        "--batch_size=4",
        "--steps=2",
        "--save_freq=2",
        "--log_freq=1",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--output_dir={out}",
    )
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def libero_detach(libero_replayed, tmp_path_factory) -> Path:
    """detach trained 2 steps by `lerobot-train` on the replayed (video) LIBERO dataset."""
    policy = [f"--policy.{k}={v}" for k, v in SMALL_DETACH_OVERRIDES.items()]
    out = tmp_path_factory.mktemp("libero_detach") / "train"
    return lerobot_train(libero_replayed[0], out, "--policy.type=detach", *policy)


@pytest.mark.slow
def test_detach_trains_on_replayed_demos_and_runs_in_lerobot_eval_libero(libero_detach, tmp_path):
    lerobot_eval_libero(libero_detach, tmp_path / "eval")


@pytest.mark.slow
@pytest.mark.parametrize("adapter", ["hyper_lora", "mt_lora"])
def test_adapters_on_the_libero_detach_train_and_run_in_lerobot_eval_libero(
    adapter, libero_replayed, libero_detach, tmp_path
):
    args = [f"--policy.type={adapter}", f"--policy.base_policy_path={libero_detach}", "--policy.device=cpu"]
    if adapter == "hyper_lora":
        args.append("--policy.text_encoder=minilm")
    checkpoint = lerobot_train(libero_replayed[0], tmp_path / "train", *args)
    assert json.loads((checkpoint / "config.json").read_text())["base_config"]["type"] == "detach"
    lerobot_eval_libero(checkpoint, tmp_path / "eval")


@pytest.mark.slow
def test_gen_hyprl_zoo_stages_and_lerobot_eval_libero(libero_replayed, tmp_path):
    """A behaviour-cloning zoo from the replayed demos (agent-view camera + 8-d state), the four lerobot-train
    stages, then the decoded policy in `lerobot-eval --env.type=libero`."""
    root, instruction, _ = libero_replayed
    zoo = tmp_path / "zoo"
    run(
        BIN / "lerobot-hyper-zoo",
        "--source=bc",
        "--dataset.repo_id=local/libero_test",
        f"--dataset.root={root}",
        f"--output_dir={zoo}",
        "--steps=20",
        "--save_from_step=10",
        "--save_every=5",
        "--seeds_per_task=2",
        "--hidden_dim=16",
        "--image_size=4",
        "--image_key=observation.images.image",
    )
    manifest = json.loads((zoo / "manifest.json").read_text())
    assert {entry["instruction"] for entry in manifest["entries"]} == {instruction}
    sizes = [
        f"--policy.{k}={json.dumps(v) if isinstance(v, list) else v}"
        for k, v in SMALL_GEN_HYPRL_OVERRIDES.items()
    ]
    previous = None
    for stage in ("autoencoder", "embedding", "hyplatent", "hypformer"):
        # No zoo rollouts in LIBERO (the builder records in mw_multitask and cheetah_vel): demos paired by
        # task.
        start = (
            [
                "--policy.type=gen_hyprl",
                f"--policy.zoo_path={zoo}",
                "--policy.device=cpu",
                "--policy.pairing=task",
                *sizes,
            ]
            if previous is None
            else [f"--policy.path={previous}"]
        )
        previous = lerobot_train(root, tmp_path / stage, *start, f"--policy.stage={stage}")
    lerobot_eval_libero(previous, tmp_path / "eval")
