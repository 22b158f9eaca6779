"""Observation layouts of the SIMPLER-format LeRobotDatasets, and the end-effector state they describe.

- `bridge` (IPEC-COMMUNITY/bridge_orig_lerobot, WidowX): camera `observation.images.image_0` (256x256), an 8-d
  `observation.state` = end-effector x, y, z, roll, pitch, yaw, a zero pad, gripper; a 7-d `action`.
- `fractal` (IPEC-COMMUNITY/fractal20220817_data_lerobot, Google robot): camera `observation.images.image`
  (256x320), an 8-d `observation.state` = x, y, z, quaternion x, y, z, w, gripper; a 7-d `action`.

Here the end effector is the robot's TCP in its base frame and the gripper is its opening in [0, 1] (1 =
open). The action is ManiSkill's `pd_ee_delta_pose` (normalised to [-1, 1]: translation / 0.1 m, XYZ-Euler
rotation / 0.1 rad, gripper -1 closed .. 1 open), which is the Bridge/fractal layout of end-effector deltas +
gripper. Their units are not the real robots': a policy trained on the Hub's Bridge data needs SIMPLER's
action scaling to act here.
"""

from dataclasses import dataclass

import numpy as np
from lerobot.utils.constants import OBS_IMAGES

from lerobot_hyper.errors import ConfigError


@dataclass(frozen=True)
class ObservationFormat:
    camera: str  # key under `pixels`: the dataset key is observation.images.<camera>
    height: int
    width: int
    state_names: tuple[str, ...]
    orientation: str  # "euler" (roll, pitch, yaw + zero pad) or "quaternion" (x, y, z, w)

    @property
    def image_key(self) -> str:
        return f"{OBS_IMAGES}.{self.camera}"


FORMATS: dict[str, ObservationFormat] = {
    "bridge": ObservationFormat(
        "image_0", 256, 256, ("x", "y", "z", "roll", "pitch", "yaw", "pad", "gripper"), "euler"
    ),
    "fractal": ObservationFormat(
        "image", 256, 320, ("x", "y", "z", "rx", "ry", "rz", "rw", "gripper"), "quaternion"
    ),
}
STATE_DIM = 8
ACTION_DIM = 7
ACTION_NAMES = ("x", "y", "z", "roll", "pitch", "yaw", "gripper")


def get_format(name: str) -> ObservationFormat:
    if name not in FORMATS:
        raise ConfigError(f"--env.obs_format={name!r}: expected one of {', '.join(FORMATS)}.")
    return FORMATS[name]


def end_effector_state(agent, fmt: ObservationFormat) -> np.ndarray:
    """The 8-d state of `fmt` for a ManiSkill agent (one env): TCP pose in the robot's base frame + gripper
    opening."""
    from transforms3d.euler import quat2euler

    pose = agent.robot.pose.inv() * agent.tcp.pose
    position = pose.p[0].cpu().numpy()
    # ManiSkill quaternions are (w, x, y, z). float64: transforms3d 0.4.2 converts with np.array(...,
    # dtype=float64, copy=False), which NumPy 2 refuses ("Unable to avoid copy") for the float32 quaternions
    # ManiSkill returns.
    w, x, y, z = pose.q[0].cpu().numpy().astype(np.float64)
    if fmt.orientation == "euler":
        orientation = np.array([*quat2euler((w, x, y, z), "sxyz"), 0.0])
    else:
        orientation = np.array([x, y, z, w])
    return np.concatenate([position, orientation, [gripper_opening(agent)]]).astype(np.float32)


def gripper_opening(agent) -> float:
    """Mean finger opening in [0, 1] from the last two joints (the fingers of the Panda and the WidowX)."""
    qpos = agent.robot.get_qpos()[0, -2:].cpu().numpy()
    limits = agent.robot.get_qlimits()[0, -2:].cpu().numpy()
    return float(np.clip(((qpos - limits[:, 0]) / (limits[:, 1] - limits[:, 0])).mean(), 0.0, 1.0))
