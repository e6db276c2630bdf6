"""The output folder of a command: made up front, or one clear error.

Every command that writes a run folder calls :func:`prepare_out` before any
work, so a path that is a file or cannot be created is a one-line
``ConfigError`` (exit 2) instead of a traceback after the run.
"""

from __future__ import annotations

from pathlib import Path

from ..config import ConfigError


def prepare_out(path: Path, option: str = "--out") -> Path:
    """Create ``path`` (and its parents) as a folder; ConfigError naming ``option`` if it cannot be one."""
    if path.exists() and not path.is_dir():
        raise ConfigError("(command line)", option, str(path), "a folder (this path is a file: choose another)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("(command line)", option, str(path),
                          f"a folder that can be created ({exc.strerror or exc})") from None
    return path
