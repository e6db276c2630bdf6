"""The output folder of a command: made up front, or one clear error.

Every command that writes a run folder calls :func:`prepare_out` before any
work, so a path that is a file or cannot be created is a one-line
``ConfigError`` (exit 2) instead of a traceback after the run.

A run folder given again (``--out`` of an earlier run) is reused: the files a
run writes (:data:`RUN_FILES`) are removed first, so the folder never mixes one
run's captures with another's results; any other file in it is left alone.
"""

from __future__ import annotations

from pathlib import Path

from ..config import ConfigError

#: every file ``lce-bench run`` writes into a run folder (direct and bench runs)
RUN_FILES = ("metrics.json", "states.csv", "report.md", "errors.png", "path.png", "joints.png",
             "bench.csv", "bench.png", "timing.png", "can.log", "rs485_rx.bin", "rs485_tx.bin", "sci_rx.bin",
             "plant.stderr", "vision.stderr", "plant_stats.json", "vision_stats.json")


def clear_run_files(path: Path, option: str = "--out") -> None:
    """Remove an earlier run's files (:data:`RUN_FILES`) from the run folder ``path``."""
    for name in RUN_FILES:
        try:
            (path / name).unlink()
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise ConfigError("(command line)", option, str(path),
                              f"a folder whose earlier run files can be replaced ({name}: {exc.strerror or exc})") from None


def refuse_blank(value: str | None, option: str, what: str) -> None:
    """ConfigError if a path option was given but is empty or blank (``--out "$OUT"`` with OUT unset).

    Left alone, ``Path("")`` is the current folder: ``lce-codegen --out ''`` wrote
    its seven files there, ``run`` / ``compare --out ''`` fell back to the default
    folder and ``compare all --results ''`` wrote no page, each with status 0.
    """
    if value is not None and not value.strip():
        raise ConfigError("(command line)", option, value, f"{what} (the path is empty: an unset variable?)")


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
