"""Flags renamed to LeRobot's spelling (`--dataset.root`, `--policy.device`, `--optimizer.lr`) stay accepted
under their old names for one release.

Each CLI keeps a table {old flag: new flag} and calls `accept_deprecated_flags` before its parser reads
`sys.argv` (draccus or argparse alike): an old flag is renamed in place, in both the `--old=value` and the
`--old value` form, and one line per old flag on stderr names the new flag. Only whole flag names are renamed:
`--root` is, while `--source.root` or `--rooted` are not. Stored settings compared on resume (a writer's
`progress.json`, a zoo's `build.json`) may come from the previous release: `renamed_settings` reads their keys
under the new names.
"""

import sys
from collections.abc import Mapping

from lerobot_hyper.errors import ConfigError


def rename_deprecated_flags(argv: list[str], renamed: Mapping[str, str], tool: str) -> list[str]:
    """`argv` with every old flag of `renamed` ({"--root": "--dataset.root"}) under its new name.

    Prints one deprecation line per old flag to stderr. Passing both an old flag and its new name is an error
    (which of the two would win depends on the parser).
    """
    given = {arg.partition("=")[0] for arg in argv}
    for old, new in renamed.items():
        if old in given and new in given:
            raise ConfigError(f"{tool}: {old} is the deprecated name of {new}; pass {new} only.")
    rewritten = []
    for arg in argv:
        name, equals, value = arg.partition("=")
        if name in renamed:
            arg = f"{renamed[name]}{equals}{value}"
        rewritten.append(arg)
    for old, new in renamed.items():
        if old in given:
            print(
                f"{tool}: {old} is deprecated and will be removed in the next release; use {new}.",
                file=sys.stderr,
            )
    return rewritten


def accept_deprecated_flags(renamed: Mapping[str, str], tool: str) -> None:
    """Rename the old flags of `renamed` in this process's `sys.argv` (see `rename_deprecated_flags`)."""
    sys.argv[1:] = rename_deprecated_flags(sys.argv[1:], renamed, tool)


def renamed_settings(settings: Mapping, renamed: Mapping[str, str]) -> dict:
    """Flat settings {"root": ...} (dotted for nested configs) with the keys of old flags under the new
    names."""
    keys = {old.removeprefix("--"): new.removeprefix("--") for old, new in renamed.items()}
    return {keys.get(key, key): value for key, value in settings.items()}
