"""The Hub's `lerobot/libero` schema, the frame format LeRobot's `--env.type=libero` feeds a policy, and
checks.

`lerobot/libero` (LeRobotDataset v3.0): `observation.images.image` (agent view) and
`observation.images.image2` (wrist), 256x256x3; an 8-d `observation.state` (end-effector position, its
orientation as an axis-angle, the two gripper finger positions); a 7-d `action` (LIBERO's relative
end-effector control, in [-1, 1]); a task string per episode. Its images are the simulator's frames rotated by
180 degrees, which is what LeRobot's `LiberoProcessorStep` does to evaluation frames, so
`observation_to_frame` builds dataset frames with exactly that step.
"""

from dataclasses import dataclass

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation
from lerobot.processor.env_processor import LiberoProcessorStep
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from ..dataset_writer import OutputDatasetConfig

IMAGE_KEY = f"{OBS_IMAGES}.image"
WRIST_IMAGE_KEY = f"{OBS_IMAGES}.image2"
IMAGE_KEYS = (IMAGE_KEY, WRIST_IMAGE_KEY)
IMAGE_SIZE = 256
STATE_DIM = 8
ACTION_DIM = 7
FPS = 10  # what lerobot/libero's meta/info.json declares
ROBOT_TYPE = "panda"
STATE_NAMES = [
    "eef_x",
    "eef_y",
    "eef_z",
    "eef_axis_angle_x",
    "eef_axis_angle_y",
    "eef_axis_angle_z",
    "gripper_finger_left",
    "gripper_finger_right",
]
ACTION_NAMES = ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"]


@dataclass
class LiberoDatasetConfig(OutputDatasetConfig):
    """`--dataset.*` of the LIBERO writers."""

    # Store the two cameras as MP4 video, as `lerobot/libero` does (false: PNG images inside the parquet
    # files).
    video: bool = True


def libero_features(video: bool = True, image_size: int = IMAGE_SIZE) -> dict[str, dict]:
    """LeRobotDataset features of `lerobot/libero` (MP4 video images when `video`, as on the Hub)."""
    image = {
        "dtype": "video" if video else "image",
        "shape": (image_size, image_size, 3),
        "names": ["height", "width", "channels"],
    }
    return {
        IMAGE_KEY: dict(image),
        WRIST_IMAGE_KEY: dict(image),
        OBS_STATE: {"dtype": "float32", "shape": (STATE_DIM,), "names": STATE_NAMES},
        ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": ACTION_NAMES},
    }


def check_libero_features(features: dict[str, dict], where: str) -> None:
    """Raise a ValueError naming each field of `features` that does not match the `lerobot/libero` schema."""
    expected = {
        IMAGE_KEY: (IMAGE_SIZE, IMAGE_SIZE, 3),
        WRIST_IMAGE_KEY: (IMAGE_SIZE, IMAGE_SIZE, 3),
        OBS_STATE: (STATE_DIM,),
        ACTION: (ACTION_DIM,),
    }
    problems = []
    for key, shape in expected.items():
        if key not in features:
            problems.append(f"{key!r} is missing (expected shape {shape})")
        elif tuple(features[key]["shape"]) != shape:
            problems.append(f"{key!r} has shape {tuple(features[key]['shape'])}, expected {shape}")
    if problems:
        raise ValueError(
            f"{where} does not have the lerobot/libero schema: {'; '.join(problems)}. Map camera keys with "
            f'--rename_map=\'{{"<source key>": "{WRIST_IMAGE_KEY}"}}\' (LeRobot\'s rename map format).'
        )


def _batched(tree):
    if isinstance(tree, dict):
        return {key: _batched(value) for key, value in tree.items()}
    return np.asarray(tree)[None]


def _to_uint8_hwc(image: torch.Tensor) -> np.ndarray:
    # preprocess_observation divided uint8 by 255; multiplying back and rounding restores the exact bytes.
    return image.permute(1, 2, 0).mul(255.0).round().clamp(0, 255).to(torch.uint8).numpy()


def observation_to_frame(observation: dict) -> dict[str, np.ndarray]:
    """One observation of LeRobot's `LiberoEnv` (unbatched) -> the images and state of a `lerobot/libero`
    frame.

    Runs LeRobot's own evaluation path (`preprocess_observation`, then `LiberoProcessorStep`: the 180-degree
    rotation and the 8-d state), so a recorded frame equals what a policy receives from `lerobot-eval
    --env.type=libero`.
    """
    processed = LiberoProcessorStep().observation(preprocess_observation(_batched(observation)))
    frame = {key: _to_uint8_hwc(processed[key][0]) for key in IMAGE_KEYS}
    frame[OBS_STATE] = processed[OBS_STATE][0].numpy().astype(np.float32)
    return frame
