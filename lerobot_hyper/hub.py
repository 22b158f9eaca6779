"""Local folder or Hub repo: where the files of a pretrained artefact (a base policy, a text encoder) are.

A Hub download is pinned: the files come from one commit, whose hash is returned so that the config that
asked for them can record it (a later load of the checkpoint then reads the same files, whatever the repo's
branch has become). Only the file patterns asked for are fetched, so pickle checkpoints (`*.bin`, `*.pt`) are
never downloaded along with the safetensors.
"""

from dataclasses import dataclass
from pathlib import Path

from huggingface_hub import snapshot_download
from huggingface_hub.utils import HFValidationError, validate_repo_id

from .errors import ConfigPathError


def is_hub_repo_id(path: str) -> bool:
    """`owner/name` and not a local path (a local folder of that name wins; see `local_snapshot`)."""
    try:
        validate_repo_id(path)
    except HFValidationError:
        return False
    return path.count("/") == 1 and not path.startswith((".", "~"))


@dataclass(frozen=True)
class Snapshot:
    folder: Path
    revision: str | None  # the commit hash of a Hub download; None for a local folder


def local_snapshot(
    path: str,
    revision: str | None,
    allow_patterns: list[str] | None,
    field_name: str,
    hint: str,
    repo_type: str = "model",
) -> Snapshot:
    """The local folder holding `path`'s files: `path` itself if it is a folder, else a download of the Hub
    repo `path` (of `repo_type`) at `revision` (a branch, tag or commit; None: the default branch) restricted
    to `allow_patterns` (None: every file)."""
    local = Path(path).expanduser()
    if local.is_dir():
        return Snapshot(local, None)
    if local.exists():
        raise ConfigPathError(f"{field_name}='{path}' is a file, not a folder: {hint}.")
    if not is_hub_repo_id(path):
        raise ConfigPathError(f"{field_name}='{path}' does not exist: {hint}.")
    try:
        folder = Path(
            snapshot_download(
                repo_id=path, repo_type=repo_type, revision=revision, allow_patterns=allow_patterns
            )
        )
    except Exception as err:  # offline, unknown repo or revision: all mean "no such artefact here"
        at = f" at revision '{revision}'" if revision else ""
        raise ConfigPathError(
            f"{field_name}='{path}' is not a local directory and the Hub repo '{path}'{at} could not be "
            f"fetched ({type(err).__name__}: {err}): {hint}."
        ) from err
    # The Hub cache keeps every download under snapshots/<commit hash>/.
    return Snapshot(folder, folder.name)
