"""Convert a LIBERO LeRobotDataset with other camera names or image sizes into the `lerobot/libero` schema.

The Hub's LIBERO-90 variants name the wrist camera `observation.images.wrist_image` (IPEC-COMMUNITY,
yzembodied, ...) where `lerobot/libero` and `lerobot-eval --env.type=libero` say `observation.images.image2`.
Keys are mapped with LeRobot's own rename step and `--rename_map` format (the flag `lerobot-train` and
`lerobot-eval` take); images of another size are resized with `lerobot_hyper.images.resize_uint8_hwc`. Nothing
is re-simulated: such datasets carry no simulator states, so this copies frames, actions and task strings.
LeRobot v2.1 datasets must first go through LeRobot's own `python -m
lerobot.datasets.v30.convert_dataset_v21_to_v30`.

The dataset is written to `<root>.partial` and moved to `--dataset.root` when complete; an interrupted run
(SIGINT, SIGTERM) keeps its finished episodes there and `--resume=true` continues it
(`lerobot_hyper_envs.dataset_writer`). The source is read from `--source.repo_id` / `--source.root`.

(Alternative without a copy: train on the source as it is and evaluate with
`lerobot-eval --rename_map='{"observation.images.image2": "observation.images.wrist_image"}'`.)

Example:
    lerobot-hyper-libero-convert --source.repo_id=IPEC-COMMUNITY/libero_90_no_noops_lerobot \
        --source.root=/data/l90 --dataset.root=data/libero90 \
        --rename_map='{"observation.images.wrist_image": "observation.images.image2"}'
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.processor.rename_processor import RenameObservationsProcessorStep
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.utils import init_logging
from tqdm import tqdm

from lerobot_hyper.deprecated_flags import accept_deprecated_flags
from lerobot_hyper.images import resize_uint8_hwc
from lerobot_hyper.interrupts import exit_on_interrupt

from ..dataset_writer import (
    DEPRECATED_DATASET_FLAGS,
    DatasetSpec,
    DatasetWriter,
    GroupSummary,
    SourceEpisode,
    flag_settings,
)
from .schema import (
    FPS,
    IMAGE_KEYS,
    IMAGE_SIZE,
    ROBOT_TYPE,
    LiberoDatasetConfig,
    check_libero_features,
    libero_features,
)


@dataclass
class SourceDatasetConfig:
    repo_id: str
    root: Path | None = None
    # Episode indices to convert (default: all).
    episodes: list[int] | None = None


@dataclass
class LiberoConvertConfig:
    source: SourceDatasetConfig
    # Source key -> lerobot/libero key, as LeRobot's --rename_map.
    rename_map: dict[str, str] = field(default_factory=dict)
    # The dataset written; its repo id defaults to `local/libero_converted`.
    dataset: LiberoDatasetConfig = field(default_factory=LiberoDatasetConfig)
    # Continue the interrupted run of these flags from `<root>.partial`, skipping its finished episodes.
    resume: bool = False

    def __post_init__(self):
        self.dataset.resolve("local/libero_converted")


def renamed_features(source: LeRobotDataset, rename_map: dict[str, str]) -> dict[str, dict]:
    """The source's features under the renamed keys, images counted at the schema's size (they get
    resized)."""
    features = RenameObservationsProcessorStep(rename_map=rename_map).observation(dict(source.meta.features))
    for key in IMAGE_KEYS:
        if key in features and features[key]["dtype"] in ("image", "video"):
            features[key] = {**features[key], "shape": (IMAGE_SIZE, IMAGE_SIZE, 3)}
    return features


def to_frame(item: dict, rename: RenameObservationsProcessorStep) -> dict:
    item = rename.observation(item)
    frame = {}
    for key in IMAGE_KEYS:  # the dataset gives float CHW in [0, 1]
        image = item[key].permute(1, 2, 0).mul(255.0).round().clamp(0, 255).to(torch.uint8).numpy()
        frame[key] = resize_uint8_hwc(image, IMAGE_SIZE)
    frame[OBS_STATE] = item[OBS_STATE].numpy().astype(np.float32)
    frame[ACTION] = item[ACTION].numpy().astype(np.float32)
    frame["task"] = item["task"]
    return frame


@parser.wrap()
def convert(cfg: LiberoConvertConfig) -> list[GroupSummary]:
    source = LeRobotDataset(cfg.source.repo_id, root=cfg.source.root, episodes=cfg.source.episodes)
    check_libero_features(
        renamed_features(source, cfg.rename_map),
        f"--source.repo_id={cfg.source.repo_id} after --rename_map={cfg.rename_map}",
    )
    rename = RenameObservationsProcessorStep(rename_map=cfg.rename_map)
    spec = DatasetSpec(
        repo_id=cfg.dataset.repo_id,
        root=cfg.dataset.root,
        fps=FPS,
        features=libero_features(cfg.dataset.video),
        robot_type=source.meta.robot_type or ROBOT_TYPE,
        use_videos=cfg.dataset.video,
    )
    writer = DatasetWriter(
        "lerobot-hyper-libero-convert",
        spec,
        flag_settings(cfg),
        cfg.resume,
        keep_failed=False,
        title=f"LIBERO conversion of {cfg.source.repo_id}",
        nothing_recorded="The source has no frame ({failed})",
        group_header="source",
        failed_what="source episodes that failed",
    )
    # Source frames by episode (the selected episodes only, in dataset order).
    episode_of_frame = [int(e) for e in source.hf_dataset["episode_index"]]
    frames_of = {}
    for index, episode in enumerate(episode_of_frame):
        frames_of.setdefault(episode, []).append(index)
    episodes = [SourceEpisode(cfg.source.repo_id, episode) for episode in frames_of]
    with writer:
        pending = writer.pending(episodes)
        logging.info(f"Converting {len(pending)} of {len(episodes)} episode(s)")
        for episode in tqdm(
            writer.until_stopped(pending), total=len(pending), desc="episodes", unit="episode"
        ):
            for index in frames_of[episode.index]:
                writer.add_frame(to_frame(source[index], rename))
            writer.finish_episode(episode, success=True)
    return writer.summaries


def main():
    init_logging()
    torch.set_num_threads(1)
    accept_deprecated_flags(DEPRECATED_DATASET_FLAGS, "lerobot-hyper-libero-convert")
    exit_on_interrupt(convert)


if __name__ == "__main__":
    main()
