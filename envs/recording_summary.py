"""The table every demo recorder of this package prints when it is done: per task (or file) the episodes recorded,
the episodes that failed and the frames written, then what happened to failed episodes and where the data went."""

from pathlib import Path


def print_recording_summary(title: str, name_header: str, rows: list[tuple], root: Path, keep_failed: bool,
                            failed_what: str = "failed episodes", extra_header: str | None = None,
                            with_total: bool = False) -> None:
    """`rows`: (name, recorded, failed, frames) tuples, plus one preformatted cell each when `extra_header` is set."""
    if with_total:
        rows = [*rows, ("total", *(sum(row[i] for row in rows) for i in (1, 2, 3)), *([""] if extra_header else []))]
    width = max(len(name_header), *(len(str(row[0])) for row in rows))
    extra = f"  {extra_header}" if extra_header else ""
    print(f"\n{title}")
    print(f"{name_header:<{width}}  recorded  failed  frames{extra}")
    for name, recorded, failed, frames, *cells in rows:
        print(f"{name:<{width}}  {recorded:>8}  {failed:>6}  {frames:>6}" + "".join(f"  {cell}" for cell in cells))
    kept = "kept" if keep_failed else "dropped"
    print(f"{failed_what} were {kept} (--keep_failed={str(keep_failed).lower()})")
    print(f"output: {root}")
