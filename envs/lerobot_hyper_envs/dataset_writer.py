"""The skeleton every dataset writer of this package shares: the Meta-World and ManiSkill recorders, LIBERO
replay and LIBERO convert. Each turns a list of source episodes (a task's k-th expert episode, one demo of an
hdf5 file, one episode of a source dataset) into a LeRobotDataset at `--dataset.root`; this module does the
rest, the same for all of them:

- Flags: the dataset written is `--dataset.repo_id`, `--dataset.root` and `--dataset.video`
  (`OutputDatasetConfig`, LeRobot's `lerobot-record` names); the previous release's `--repo_id`, `--root` and
  `--video` are accepted for one more release (`DEPRECATED_DATASET_FLAGS`).

- Staging: the dataset is written into `<root>.partial/dataset`, in a folder this run creates, and moved to
  `<root>` only once every source episode is done, so `<root>` never holds a partial dataset.
  `<root>.partial/progress.json` names the writer and its settings and lists the finished source episodes.
- Completeness: a finished dataset holds `recording.json` (writer, settings, episodes, per-task counts).
- Interruption: the first SIGINT / SIGTERM stops the run after the episode being written; the dataset is
  closed (LeRobot's `finalize`), so the staging folder stays resumable, and the run exits with 128 + the
  signal number. An error does the same (the staging folder is kept).
- Resume: `--resume=true` reopens the staging folder (LeRobot's own resume path) and skips the finished
  source episodes; its settings must be the ones the interrupted run was started with. On a complete dataset
  with the same settings it does nothing.
- Nothing is deleted that this run did not create: an existing `<root>`, a `<root>.partial` of another origin
  or of an interrupted run (without `--resume=true`) is an error, not overwritten. A staging folder that this
  run created and that holds no finished work is removed.
- The summary table (per task or file: recorded, failed, frames) printed at the end of every run.
- Speed: LeRobot's `save_episode` skips `embed_images` for episodes without image columns
  (`skip_embedding_without_images`).
"""

import dataclasses
import functools
import json
import logging
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from datasets.features.features import require_storage_embed
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.video_utils import VideoEncodingManager
from lerobot.utils.constants import HF_LEROBOT_HOME

from lerobot_hyper.deprecated_flags import renamed_settings
from lerobot_hyper.errors import ConfigError
from lerobot_hyper.files import write_text_atomically
from lerobot_hyper.interrupts import Interrupted, signals_deferred, stop_after_current_step
from lerobot_hyper.lerobot_compat import episode_saving_module

STAGING_SUFFIX = ".partial"
PROGRESS_FILE = "progress.json"
RECORD_FILE = "recording.json"
DATASET_DIR = "dataset"
# Flags that change how a run goes, not what it writes: they may differ between a run and its resumption.
RUN_ONLY_FLAGS = ("resume", "num_workers", "dataset.root")
# The previous release's names of the `--dataset.*` flags, accepted until the next one (and read in the
# settings its runs recorded, so that they resume).
DEPRECATED_DATASET_FLAGS = {
    "--repo_id": "--dataset.repo_id",
    "--root": "--dataset.root",
    "--video": "--dataset.video",
}


@dataclass
class OutputDatasetConfig:
    """`--dataset.*` of a writer: the LeRobotDataset it writes (the names of LeRobot's `lerobot-record`)."""

    # Dataset id written to the metadata. Default: the writer's own (see its module).
    repo_id: str | None = None
    # Output directory; must not exist yet. Defaults to `$HF_LEROBOT_HOME/<repo_id>`.
    root: Path | None = None
    # Store the cameras as MP4 video features instead of PNG images inside the parquet files.
    video: bool = False

    def resolve(self, default_repo_id: str) -> None:
        """Fill in the defaults: `default_repo_id` when no repo id is given, then the root from the repo
        id."""
        if self.repo_id is None:
            self.repo_id = default_repo_id
        self.root = HF_LEROBOT_HOME / self.repo_id if self.root is None else Path(self.root)


@dataclass(frozen=True)
class SourceEpisode:
    group: str  # the summary row it counts in: a task or a file
    index: int  # its number within the group (a seed offset, a demo's position in its file)

    @property
    def key(self) -> str:
        """The same in every run with the same settings: finished keys are skipped on resume."""
        return f"{self.group}/{self.index}"


@dataclass
class GroupSummary:
    name: str  # a task or a file
    recorded: int = 0  # episodes saved to the dataset
    failed: int = 0  # source episodes that did not succeed (dropped unless --keep_failed)
    frames: int = 0  # frames saved to the dataset
    maxima: dict[str, float] = field(default_factory=dict)  # per-episode statistics, largest over the group


@dataclass
class DatasetSpec:
    """What a writer writes: the arguments of `LeRobotDataset.create`."""

    repo_id: str
    root: Path
    fps: int
    features: dict[str, dict]
    robot_type: str
    use_videos: bool


def flag_settings(cfg) -> dict:
    """A writer config as flat `--flag: value` settings (nested configs dotted), less the run-only flags."""

    def flatten(value, prefix: str) -> dict:
        if not dataclasses.is_dataclass(value):
            return {prefix[:-1]: value}
        flat = {}
        for f in dataclasses.fields(value):
            flat.update(flatten(getattr(value, f.name), f"{prefix}{f.name}."))
        return flat

    settings = json.loads(json.dumps(flatten(cfg, ""), default=str))
    return {key: value for key, value in settings.items() if key not in RUN_ONLY_FLAGS}


def _reopen(repo_id: str, root: Path) -> LeRobotDataset:
    """A dataset with finished episodes, open for appending (LeRobot >= 0.6 has a constructor for it)."""
    if hasattr(LeRobotDataset, "resume"):
        return LeRobotDataset.resume(repo_id, root=root)
    return LeRobotDataset(repo_id, root=root)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text()) if path.is_file() else None
    except json.JSONDecodeError:
        return None


def _write_json(path: Path, data: dict) -> None:
    write_text_atomically(path, json.dumps(data, indent=2))


def embed_images_where_needed(embed_images):
    """`embed_images` (LeRobot's), skipped for a table with no column to embed (images, audio).

    LeRobot's is a row-by-row `datasets.map` of `embed_table_storage`, which returns every column that does
    not `require_storage_embed` as it is: on a state-only episode it changes nothing and takes half the
    recording's time (bench/profile_recording.py).
    """

    @functools.wraps(embed_images)
    def embed(dataset):
        if not any(require_storage_embed(feature) for feature in dataset.features.values()):
            return dataset
        return embed_images(dataset)

    embed.skips_tables_without_images = True
    return embed


def skip_embedding_without_images() -> None:
    """Make LeRobot's `save_episode` call `embed_images_where_needed`; idempotent."""
    module = episode_saving_module()
    if not getattr(module.embed_images, "skips_tables_without_images", False):
        module.embed_images = embed_images_where_needed(module.embed_images)


class DatasetWriter:
    """Use as a context manager; per source episode of `pending(...)` (iterated through `until_stopped`):
    frames go to `add_frame`, then `finish_episode` saves or drops them and records the episode as
    finished."""

    def __init__(
        self,
        tool: str,
        spec: DatasetSpec,
        settings: dict,
        resume: bool,
        keep_failed: bool,
        title: str,
        nothing_recorded: str,
        group_header: str = "task",
        failed_what: str = "failed episodes",
    ):
        """`nothing_recorded`: the error when no episode is saved, formatted with `failed` (how many
        failed)."""
        self.tool, self.spec, self.settings = tool, spec, settings
        self.resume, self.keep_failed = resume, keep_failed
        self.title, self.nothing_recorded = title, nothing_recorded
        self.group_header, self.failed_what = group_header, failed_what
        self.root = Path(spec.root)
        self.staging = self.root.with_name(self.root.name + STAGING_SUFFIX)
        self.dataset: LeRobotDataset | None = None
        self.finished: set[str] = set()
        self.groups: dict[str, GroupSummary] = {}
        self.created_staging = False
        self.already_complete = False
        self._keys: list[str] = []
        self._frames = 0

    # ---- opening ---------------------------------------------------------------------------------------
    def __enter__(self) -> "DatasetWriter":
        if self.root.exists():
            self._open_complete()
            return self
        if self.staging.exists():
            self._open_staging()
        else:
            if self.resume:
                logging.info(f"--resume=true: there is no interrupted run at {self.staging}; starting one.")
            self.staging.mkdir(parents=True)
            self.created_staging = True
            _write_json(self.staging / PROGRESS_FILE, self._progress(complete=False))
        skip_embedding_without_images()
        if self.dataset is None:
            self.dataset = LeRobotDataset.create(
                repo_id=self.spec.repo_id,
                fps=self.spec.fps,
                features=self.spec.features,
                root=self.staging / DATASET_DIR,
                robot_type=self.spec.robot_type,
                use_videos=self.spec.use_videos,
            )
        self._videos = VideoEncodingManager(self.dataset)
        self._stop_context = stop_after_current_step("the episode being written")
        self._stop = self._stop_context.__enter__()
        return self

    def _open_complete(self) -> None:
        record = _read_json(self.root / RECORD_FILE)
        if not (self.resume and record and record.get("complete")):
            known = " (a complete dataset of this writer; --resume=true checks it)" if record else ""
            raise FileExistsError(
                f"--dataset.root={self.root} already exists{known}; pass a directory that does not exist yet."
            )
        self._check_settings(record, self.root)
        self._load_progress(record)
        self.already_complete = True
        logging.info(f"{self.root} is complete; nothing to resume.")

    def _open_staging(self) -> None:
        record = _read_json(self.staging / PROGRESS_FILE)
        if record is None:
            raise FileExistsError(
                f"{self.staging} exists and was not created by {self.tool}; move it away "
                "or choose another --dataset.root."
            )
        if not self.resume:
            raise FileExistsError(
                f"{self.staging} holds an interrupted {self.tool} run ({len(record.get('finished', []))} "
                "source episode(s) finished): pass --resume=true to continue it, or delete it to start over."
            )
        self._check_settings(record, self.staging)
        self._load_progress(record)
        saved = sum(g.recorded for g in self.groups.values())
        logging.info(
            f"Resuming {self.staging}: {len(self.finished)} source episode(s) finished, {saved} saved."
        )
        dataset_dir = self.staging / DATASET_DIR
        if saved == 0:
            # No episode was saved: the folder holds no work, at most the metadata of an empty dataset.
            shutil.rmtree(dataset_dir, ignore_errors=True)
            return
        try:
            self.dataset = _reopen(self.spec.repo_id, dataset_dir)
            found = self.dataset.meta.total_episodes
        except Exception as err:
            raise RuntimeError(
                f"Cannot resume {self.staging}: its dataset does not open ({type(err).__name__}: {err}); the "
                "run was probably killed (SIGKILL, power loss) while writing. Delete it to start over."
            ) from err
        if found != saved:
            raise RuntimeError(
                f"Cannot resume {self.staging}: its dataset holds {found} episode(s) but its progress file "
                f"{saved}; the run was killed while writing. Delete it to start over."
            )

    def _check_settings(self, record: dict, where: Path) -> None:
        if record.get("tool") != self.tool:
            raise FileExistsError(
                f"{where} was written by {record.get('tool')!r}, not {self.tool}; choose another "
                "--dataset.root."
            )
        theirs = renamed_settings(record.get("settings", {}), DEPRECATED_DATASET_FLAGS)
        for key in sorted(set(theirs) | set(self.settings)):
            if theirs.get(key) != self.settings.get(key):
                raise ConfigError(
                    f"--resume=true: {where} was started with --{key}={json.dumps(theirs.get(key))}, this "
                    f"run has --{key}={json.dumps(self.settings.get(key))}; pass the flags of the "
                    f"interrupted run, or delete {where} to start over."
                )

    def _load_progress(self, record: dict) -> None:
        self.finished = set(record.get("finished", []))
        self.groups = {g["name"]: GroupSummary(**g) for g in record.get("groups", [])}

    def _progress(self, complete: bool) -> dict:
        return {
            "tool": self.tool,
            "complete": complete,
            "settings": self.settings,
            "finished": sorted(self.finished),
            "groups": [dataclasses.asdict(g) for g in self.groups.values()],
        }

    # ---- writing ---------------------------------------------------------------------------------------
    def pending(self, episodes: Iterable[SourceEpisode]) -> list[SourceEpisode]:
        """The source episodes not finished yet (all of them in a fresh run), in order."""
        episodes = list(episodes)
        self._keys = [e.key for e in episodes]
        if len(set(self._keys)) != len(episodes):
            raise ValueError("Source episode keys must be unique.")
        for episode in episodes:
            self.groups.setdefault(episode.group, GroupSummary(episode.group))
        return [] if self.already_complete else [e for e in episodes if e.key not in self.finished]

    @property
    def stop_requested(self) -> bool:
        """True once SIGINT / SIGTERM asked the run to stop (after the episode being written)."""
        return bool(self._stop)

    def until_stopped(self, episodes: Iterable[SourceEpisode]) -> Iterator[SourceEpisode]:
        """`episodes`, until a stop is requested."""
        for episode in episodes:
            if self.stop_requested:
                return
            yield episode

    def add_frame(self, frame: dict) -> None:
        self.dataset.add_frame(frame)
        self._frames += 1

    def finish_episode(self, episode: SourceEpisode, success: bool, **maxima: float) -> None:
        """Save the frames added since the last episode (or drop them: a failure without --keep_failed),
        record per-episode statistics (their largest value per group is reported) and the source episode as
        finished."""
        group = self.groups[episode.group]
        group.failed += not success
        if (success or self.keep_failed) and self._frames:
            self.dataset.save_episode()
            group.recorded += 1
            group.frames += self._frames
        elif self._frames:
            self.dataset.clear_episode_buffer()
        self._frames = 0
        for name, value in maxima.items():
            group.maxima[name] = max(group.maxima.get(name, value), value)
        self.finished.add(episode.key)
        _write_json(self.staging / PROGRESS_FILE, self._progress(complete=False))

    # ---- closing ---------------------------------------------------------------------------------------
    @property
    def summaries(self) -> list[GroupSummary]:
        return list(self.groups.values())

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.already_complete:
            self.print_summary()
            return
        complete = exc_type is None and self.finished.issuperset(self._keys)
        recorded = any(g.recorded for g in self.groups.values())
        try:
            with signals_deferred():
                self._videos.__exit__(exc_type, exc, tb)  # encodes pending videos, closes the files
                if complete and recorded:
                    _write_json(self.staging / DATASET_DIR / RECORD_FILE, self._progress(complete=True))
                    (self.staging / DATASET_DIR).rename(self.root)
                    (self.staging / PROGRESS_FILE).unlink()
                    self.staging.rmdir()
        finally:
            self._stop_context.__exit__(None, None, None)
        # A staging folder this run created and that holds no finished work goes: a new run starts cleanly.
        if self.created_staging and self.staging.exists() and (not self.finished or not recorded):
            shutil.rmtree(self.staging)
        kept = (
            f"the {len(self.finished)} finished source episode(s) are in {self.staging}"
            if self.staging.exists()
            else f"nothing was written ({self.root} does not exist)"
        )
        if exc_type is not None:
            again = ": run the same command with --resume=true to continue" if self.staging.exists() else ""
            logging.error(f"{self.tool} failed; {kept}{again}.")
            return
        self.print_summary()
        if not complete and not self._stop:
            raise RuntimeError(
                f"{self.tool} ended with {len(self.finished)} of {len(self._keys)} source "
                "episodes finished and no stop request."
            )
        if not complete:
            again = "with --resume=true to continue" if self.staging.exists() else "again to start over"
            raise Interrupted(
                f"{self.tool} stopped after {len(self.finished)} of {len(self._keys)} source "
                f"episodes; {kept}. Run the same command {again}.",
                self._stop.signum,
            )
        if not recorded:
            failed = sum(g.failed for g in self.groups.values())
            earlier = "" if self.created_staging else f"; {self.staging} of the earlier runs stays"
            raise RuntimeError(
                f"{self.nothing_recorded.format(failed=failed)}: no dataset was "
                f"written{earlier}. Pass --keep_failed=true to keep failed episodes."
            )

    def print_summary(self) -> None:
        extra = next((list(g.maxima) for g in self.groups.values() if g.maxima), [])
        rows = [
            (
                g.name,
                g.recorded,
                g.failed,
                g.frames,
                *(f"{g.maxima[k]:.2e}" if k in g.maxima else "-" for k in extra),
            )
            for g in self.groups.values()
        ]
        if not extra:
            rows.append(("total", *(sum(row[i] for row in rows) for i in (1, 2, 3))))
        width = max(len(self.group_header), *(len(str(row[0])) for row in rows))
        print(f"\n{self.title}, repo_id={self.spec.repo_id}")
        print(f"{self.group_header:<{width}}  recorded  failed  frames" + "".join(f"  {k}" for k in extra))
        for name, recorded, failed, frames, *cells in rows:
            cells = "".join(f"  {cell}" for cell in cells)
            print(f"{name:<{width}}  {recorded:>8}  {failed:>6}  {frames:>6}{cells}")
        kept = "kept" if self.keep_failed else "dropped"
        print(f"{self.failed_what} were {kept} (--keep_failed={str(self.keep_failed).lower()})")
        if self.root.exists():
            print(f"output: {self.root}")
        else:
            print(f"output so far: {self.staging} (incomplete)" if self.staging.exists() else "output: none")
