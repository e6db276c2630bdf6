"""The output folder of a command: made up front, or one clear error.

Every command that writes a run folder calls :func:`prepare_out` before any
work, so a path that is a file or cannot be created is a one-line
``ConfigError`` (exit 2) instead of a traceback after the run.

A run folder given again (``--out`` of an earlier run) is reused: the files a
run writes (:data:`RUN_FILES`) are removed first, so the folder never mixes one
run's captures with another's results; any other file in it is left alone, and
files of those names that no run wrote are refused (:func:`refuse_foreign_run_files`).
A run writes into a staging folder inside it, locks the folder meanwhile
(:func:`lock_out`), and keeps what killed runs' staging folders hold in a
visible folder of its own (:func:`salvage_stale_stages`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator

from ..config import ConfigError
from ..interrupts import check_interrupt, interrupts_held, interrupts_raise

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


#: keys every ``lce-bench run`` metrics.json has (direct and bench runs): what marks the folder's files as a run's
RUN_METRICS_KEYS = ("scenario", "core", "steps")


def holds_run(path: Path) -> bool:
    """Whether ``path`` holds an lce-bench run's metrics.json (a JSON object with :data:`RUN_METRICS_KEYS`)."""
    try:
        data = json.loads((path / "metrics.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and all(k in data for k in RUN_METRICS_KEYS)


def refuse_foreign_run_files(path: Path, option: str = "--out") -> None:
    """ConfigError if ``path`` holds files named like a run's (:data:`RUN_FILES`) but no run's metrics.json.

    A run given an earlier run's folder replaces that run's files; it went by the names alone, so a
    folder of the user's own can.log, metrics.json or errors.png lost them without a word (errors.png
    even under ``--no-plots``, which writes none).
    """
    present = [n for n in RUN_FILES if os.path.lexists(path / n)]
    if present and not holds_run(path):
        are, them = ("is", "it") if len(present) == 1 else ("are", "them")
        raise ConfigError("(command line)", option, str(path),
                          f"a folder whose files named like a run's are an earlier lce-bench run's "
                          f"({', '.join(present)} {are} there, but no run's metrics.json beside {them}: a run "
                          f"would replace {them}; move {them}, or choose another folder)")


class FolderBusy(ConfigError):
    """Another run is writing into the folder (:func:`lock_out`): the folder is that run's, leave it alone."""


@contextlib.contextmanager
def lock_out(path: Path, option: str = "--out") -> Iterator[bool]:
    """Hold an exclusive lock on the folder ``path`` for the block; FolderBusy if another run holds it.

    Two runs into one ``--out`` at once replaced each other's files as they went: the folder
    ended with one run's captures beside the other's results, and both said they had written
    it. The lock is on the folder itself (``flock`` on its descriptor: nothing is left in it,
    and a run that dies releases it); where the file system cannot lock, the run goes on.
    Yields whether the lock is held: only then is every staging folder in ``path`` a dead run's
    (:func:`salvage_stale_stages`).
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:  # a folder that cannot be opened for reading (writing into it is checked next): no lock
        yield False
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            locked = True
        except BlockingIOError:
            raise FolderBusy("(command line)", option, str(path),
                             "a folder no other run is writing into (another lce-bench run is using this one: "
                             "wait for it to end, or choose another folder)") from None
        except OSError:  # no locks on this file system
            locked = False
        yield locked
    finally:
        os.close(fd)  # (releases the lock)


#: the prefix of a run's staging folder inside its run folder (moved in and removed at the end)
STAGE_PREFIX = ".partial-"
#: the file that marks a staging folder as lce-bench's own (never moved into the run folder)
STAGE_MARK = ".lce-bench-stage"
#: the prefix of the visible folder that keeps what a killed run's staging folder held
KILLED_PREFIX = "killed-run-"


def make_stage(path: Path, option: str = "--out") -> Path:
    """A fresh staging folder inside ``path`` to write results into before they are moved in;
    ConfigError naming ``option`` when ``path`` takes no new folder (read-only, or a full disk)."""
    try:
        stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=path))
        (stage / STAGE_MARK).write_text(f"staging folder of lce-bench (pid {os.getpid()})\n")
    except OSError as exc:
        raise ConfigError("(command line)", option, str(path),
                          f"a folder that can be written ({exc.strerror or exc})") from None
    return stage


#: the prefix of the folder an aborted run goes to when the run folder holds an earlier run's results
ABORTED_PREFIX = "aborted-run-"


def set_aside(stage: Path, path: Path, prefix: str) -> Path:
    """Rename the staging folder ``stage`` to a visible ``path/PREFIX-YYYYmmdd-HHMMSS`` (the stage's
    start; ``-2``, ``-3``, ... if taken), without its mark; the new folder's path."""
    try:
        started = (stage / STAGE_MARK).stat().st_mtime
    except OSError:
        started = time.time()
    target = unused_name(path / (prefix + time.strftime("%Y%m%d-%H%M%S", time.localtime(started))))
    os.rename(stage, target)
    with contextlib.suppress(FileNotFoundError):
        (target / STAGE_MARK).unlink()
    return target


def salvage_stale_stages(path: Path) -> tuple[list[str], list[str]]:
    """Deal with the staging folders killed runs left in ``path``: (removed, kept) folder names.

    Call it only with :func:`lock_out` held (it yielded True): a live run holds the lock for as
    long as its staging folder exists, so every one found then is a dead run's (kill -9, a power
    cut), whose files never reached the folder. One that holds files (a killed bench run's
    can.log and serial captures) is renamed to a visible ``killed-run-*`` folder: those captures
    are all there is of that run. An empty one is removed. Only folders with lce-bench's mark
    (:data:`STAGE_MARK`) are touched: a ``.partial-*`` folder of the user's own is left alone.
    """
    removed, kept = [], []
    for item in sorted(path.glob(STAGE_PREFIX + "*")):
        if not item.is_dir() or item.is_symlink() or not (item / STAGE_MARK).is_file():
            continue
        if not [p for p in item.iterdir() if p.name != STAGE_MARK]:
            shutil.rmtree(item, ignore_errors=True)
            if not os.path.lexists(item):  # (one that cannot be removed stays, and is not named)
                removed.append(item.name)
            continue
        try:
            kept.append(set_aside(item, path, KILLED_PREFIX).name)
        except OSError:
            continue
    return removed, kept


def locked_for_run(path: Path, stack: contextlib.ExitStack, option: str = "--out") -> None:
    """Lock the folder ``path`` for the rest of ``stack`` and deal with the staging folders of killed runs.

    The notice goes to stderr: a run folder that a killed run left is the user's to know about.
    """
    if stack.enter_context(lock_out(path, option)):
        removed, kept = salvage_stale_stages(path)
        if kept:
            print(f"lce-bench: kept what {len(kept)} earlier run(s) killed before they finished had written, in "
                  f"{path}: {', '.join(kept)} (never complete: no metrics.json; delete when done)", file=sys.stderr)
        if removed:
            print(f"lce-bench: removed {len(removed)} empty staging folder(s) of an earlier run that was killed "
                  f"before it finished, in {path}: {', '.join(removed)}", file=sys.stderr)


def check_replaceable(path: Path, option: str = "--out") -> None:
    """ConfigError unless every earlier run file in ``path`` (:data:`RUN_FILES`) could be replaced.

    For a run that replaces them only at its end (written aside first): a file it cannot remove (an
    immutable one, a sticky folder of another user) is found before the run, not after it. Each is
    renamed away and back (the same permission as removing it), with signals held in between.
    """
    for name in RUN_FILES:
        f = path / name
        if not os.path.lexists(f):
            continue
        if f.is_dir() and not f.is_symlink():
            raise ConfigError("(command line)", option, str(path),
                              f"a folder whose earlier run files can be replaced ({name}: a folder, not a file)")
        probe = path / f".{name}.replace-check"
        try:
            with interrupts_held():
                os.rename(f, probe)
                os.rename(probe, f)
        except OSError as exc:
            raise ConfigError("(command line)", option, str(path),
                              f"a folder whose earlier run files can be replaced ({name}: {exc.strerror or exc})") from None


#: longest name ``folder_name`` gives: room for the link, core, time stamp and ``-N`` a default run
#: folder adds, within the 255 bytes of a file name (the result is ASCII: a character is a byte)
FOLDER_NAME_MAX = 100
#: a file name's longest length on Linux file systems (NAME_MAX)
NAME_MAX = 255


def folder_name(name: str, limit: int = FOLDER_NAME_MAX) -> str:
    """``name`` as one plain folder name: anything but letters, digits, ``.``, ``_`` and ``-`` becomes ``_``,
    cut to ``limit`` characters.

    A direct run's default folder is named after the scenario's ``[scenario] name``, free text in the
    user's file: ``name = "../../x"`` wrote the run two folders above ``runs/``, ``"a/b"`` into a new
    ``runs/a/``, a leading dot hid the folder, ``""`` named it ``-casadi64-...``, and a name of 300
    characters failed with "File name too long" after leaving an empty ``runs/``.
    """
    plain = re.sub(r"[^A-Za-z0-9._-]", "_", name).lstrip(".")[:limit]
    return plain or "run"


#: what marks a folder as one kind's results: ``lce-bench run``'s, ``lce-bench compare``'s
_KIND_MARKS = {"run": ("metrics.json",), "compare": ("comparison.json", "comparison.md")}


def refuse_other_kind(path: Path, kind: str, option: str = "--out") -> None:
    """ConfigError if ``path`` holds the other command's results (``kind``: "run" or "compare").

    Both write errors.png and joints.png: ``compare fig8 --out RUN`` replaced a run's plots with the
    comparison's overlays (the run's report.md then showed them as its own), and ``run --out CMP``
    deleted a comparison's plots as "an earlier run's files". A random suite (no such plots) may share
    a folder with a run: ``compare random`` does not call this.
    """
    other = "compare" if kind == "run" else "run"
    if kind == "run" and not any((path / n).exists() for n in ("errors.png", "joints.png")):
        return  # (a random suite's folder: no plots of those names to lose)
    if kind == "run" and (path / "metrics.json").is_file():
        # the plots are a run's, this folder's own: compare refuses a folder with a run's metrics.json, so
        # beside a random suite's tables they cannot be its (a run given its own folder again was refused)
        return
    for mark in _KIND_MARKS[other]:
        if (path / mark).is_file():
            raise ConfigError("(command line)", option, str(path),
                              f"a folder that holds no lce-bench {other} results ({mark} is there, and both "
                              f"commands write errors.png and joints.png): choose another folder for the {kind}")


def default_run_folder(name: str, root: Path = Path("runs"), now: float | None = None) -> Path:
    """``root/name-YYYYmmdd-HHMMSS``: the folder of a run given no ``--out``, never an earlier run's.

    Two runs started in the same second got the same folder (the second was refused as busy,
    or replaced the first's files once it had ended): a name taken already gets ``-2``, ``-3``, ...
    """
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(time.time() if now is None else now))
    return unused_name(root / f"{folder_name(name, NAME_MAX - 24)}-{stamp}")  # (24: the stamp and a -NN)


def unused_name(base: Path) -> Path:
    """``base``, or ``base-2``, ``base-3``, ... : the first that names nothing yet."""
    folder, n = base, 1
    while os.path.lexists(folder):
        n += 1
        folder = base.with_name(f"{base.name}-{n}")
    return folder


def refuse_unusable_path(value: str | None, option: str, what: str) -> None:
    """ConfigError if a path option was given but is empty or blank (``--out "$OUT"`` with OUT unset), or has
    a name longer than a file name can be.

    Left alone, ``Path("")`` is the current folder: ``lce-codegen --out ''`` wrote
    its seven files there, ``run`` / ``compare --out ''`` fell back to the default
    folder and ``compare all --results ''`` wrote no page, each with status 0. A name over 255 bytes
    failed at the first file written (``run``: after the whole run) with the OS's "File name too long".
    """
    if value is None:
        return
    if not value.strip():
        raise ConfigError("(command line)", option, value, f"{what} (the path is empty: an unset variable?)")
    for part in Path(value).parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            raise ConfigError("(command line)", option, value,
                              f"{what} whose every name is at most {NAME_MAX} bytes ('{part[:20]}...' is {size})")


def prepare_out(path: Path, option: str = "--out") -> Path:
    """Create ``path`` (and its parents) as a folder; ConfigError naming ``option`` if it cannot be one."""
    if path.exists() and not path.is_dir():
        raise ConfigError("(command line)", option, str(path), "a folder (this path is a file: choose another)")
    if path.is_symlink() and not path.exists():  # mkdir said only "File exists"
        try:
            target = os.readlink(path)
        except OSError:
            target = "?"
        try:
            os.stat(path)
        except OSError as exc:
            if exc.errno == errno.ELOOP:  # "make that folder" cannot help: the link leads back to itself
                raise ConfigError("(command line)", option, str(path),
                                  f"a folder (this path is a symbolic link to {target}, which leads back to itself: "
                                  "remove the link, or choose another path)") from None
        raise ConfigError("(command line)", option, str(path),
                          f"a folder (this path is a symbolic link to {target}, which does not resolve to one: "
                          "make that folder, or choose another path)")
    blocked = file_above(path)
    if blocked is not None:
        raise ConfigError("(command line)", option, str(path), f"a folder that can be created ({blocked} is a file, "
                          "not a folder)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("(command line)", option, str(path),
                          f"a folder that can be created ({exc.strerror or exc})") from None
    return path


def check_writable(path: Path, option: str = "--out") -> None:
    """ConfigError naming ``option`` unless a file can be made in the folder ``path`` (made and removed).

    For a command that writes into ``path`` only at the end of its work (``compare random`` and
    ``compare all`` write their tables after the last scene): a folder it cannot write into (read-only,
    immutable, another user's) ran the whole suite, then failed with its results lost.
    """
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-check-", dir=path)
    except OSError as exc:
        raise ConfigError("(command line)", option, str(path),
                          f"a folder that can be written ({exc.strerror or exc})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def file_above(path: Path) -> Path | None:
    """The nearest existing path above ``path`` if it is a file, not a folder (else None).

    ``--out afile/run`` and ``--results afile/r.md`` were answered with mkdir's "File exists".
    """
    nearest = next((d for d in path.absolute().parents if os.path.lexists(d)), None)
    return nearest if nearest is not None and not nearest.is_dir() else None


def missing_above(path: Path) -> list[Path]:
    """The folders above ``path`` that do not exist yet (innermost first): what ``prepare_out`` will make."""
    return [p for p in path.absolute().parents if not p.exists()]


def remove_made(path: Path, made_above: list[Path]) -> None:
    """Remove the folder ``path`` a failed run made, and the folders above it it made (``missing_above``) if empty."""
    shutil.rmtree(path, ignore_errors=True)
    for parent in made_above:  # innermost first
        with contextlib.suppress(OSError):
            parent.rmdir()  # only if empty (nothing else was put there meanwhile)


@contextlib.contextmanager
def staged_out(path: Path, clear: Callable[[Path], None], option: str = "--out") -> Iterator[Path]:
    """Prepare the folder ``path`` and yield a fresh staging folder inside it to write the results into.

    Only when the body ends normally are the earlier run's files removed (``clear``)
    and the new ones moved in, with SIGINT / SIGTERM held back meanwhile. On Ctrl-C,
    SIGTERM or an error the staging folder goes, and so does ``path`` if this call made it:
    an interrupted run left an empty folder, or, interrupted while writing its
    plots, a folder of some new files whose earlier run's files were already deleted.
    """
    existed = path.is_dir()
    # the folders prepare_out will make above ``path`` (``--out runs/new/a``: runs/new), removed again
    # on failure if still empty
    made_above = missing_above(path)
    stage: Path | None = None
    # SIGTERM as Ctrl-C (it killed a direct run outright: its staging folder stayed), installed before the
    # first folder is made; and neither lost inside CasADi (interrupts.py): raised here before the move
    with interrupts_raise(), contextlib.ExitStack() as held:
        try:
            prepare_out(path, option)
            locked_for_run(path, held, option)  # (a second run into it meanwhile: FolderBusy)
            stage = make_stage(path, option)
            yield stage
            # held before the last check: a signal between the check and the hold raised outside
            # this handler and left the staging folder (and a folder this call made)
            held.enter_context(interrupts_held())
            check_interrupt()
        except BaseException:
            if not existed and path.is_dir():  # this call made it (prepare_out refuses a file)
                remove_made(path, made_above)
            elif stage is not None:
                shutil.rmtree(stage, ignore_errors=True)
            raise
        assert stage is not None
        try:
            clear(path)
            move_into(stage, path)
        finally:
            shutil.rmtree(stage, ignore_errors=True)


def move_into(src: Path, dst: Path) -> None:
    """Move everything in ``src`` into ``dst`` (same file system: renames), merging subfolders."""
    for item in src.iterdir():
        if item.name == STAGE_MARK:
            continue
        target = dst / item.name
        if item.is_dir() and target.is_dir():
            move_into(item, target)
        else:
            os.replace(item, target)
