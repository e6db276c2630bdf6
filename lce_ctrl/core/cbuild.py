"""Compiling generated C sources into a cached shared library for the host.

The library lands in ``$LCE_CACHE/cores/<hash>/liblce_core.so`` (default cache
``~/.cache/lce-ctrl``), where ``<hash>`` covers the sources, the flags, the
compiler's version and target and the machine's architecture: the same sources
are compiled once per compiler and machine. Warnings are errors
(the strict flags of SPEC 5/6), so a library in the cache is warning-free.
Next to the library, ``liblce_core.so.sha256`` holds the sha256 of its bytes:
a cached library that does not match it (truncated by a full disk or an
interrupted copy of the cache, edited) is rebuilt, never loaded; dlopen of a
truncated library killed the process with SIGBUS.
The compiler is ``$LCE_CC`` if set (a command name or path), else ``gcc``.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: host flags: strict C99, float only, no FMA contraction (SPEC 6).
#: ``-fno-semantic-interposition``: calls between the library's own exported
#: functions are direct and may be inlined (otherwise every lce_math call of the
#: unity build goes through the PLT; at -Os the compiler still keeps lce_sqrtf,
#: lce_sinf, ... as direct calls); it changes symbol binding only, never a float
#: operation, so the results stay bit-exact. ``-Os``: the step is about 90 KB of
#: straight-line code that runs once per call, so instruction fetch and decode
#: bound it; -Os gives the least code and is as fast as -O2 or faster
#: (``tools/bench_cores.py --flags``: 2.14 vs 2.29 us in one run), with the same
#: bits (no flag here changes float ops).
HOST_CFLAGS = ("-std=c99", "-Os", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Werror",
               "-ffp-contract=off", "-fno-fast-math", "-fno-semantic-interposition", "-fPIC", "-shared")

LIB_NAME = "liblce_core.so" if sys.platform != "darwin" else "liblce_core.dylib"
#: suffix of the file next to the library that holds the sha256 of its bytes
DIGEST_SUFFIX = ".sha256"


class CoreBuildError(RuntimeError):
    """The C core cannot be built or loaded; the message says why and what to do."""


def cache_root() -> Path:
    env = os.environ.get("LCE_CACHE")
    try:
        return Path(env).expanduser() if env else Path.home() / ".cache" / "lce-ctrl"
    except RuntimeError:  # no HOME and no passwd entry (a container's arbitrary uid, a bare service)
        raise CoreBuildError("no home folder for the core cache (~/.cache/lce-ctrl): set LCE_CACHE to a "
                             "writable folder") from None


def find_compiler() -> str:
    env = os.environ.get("LCE_CC")
    if env:
        if not shutil.which(env):
            raise CoreBuildError(f"LCE_CC={env!r}: no such compiler (a command on PATH or the path of an "
                                 "executable; unset LCE_CC to use gcc, or use --core casadi64, or --core ref32 for the "
                                 "same bits at about 2 ms per step)")
        return env
    cc = shutil.which("gcc")
    if not cc:
        raise CoreBuildError("compiling the generated C (the 'c' and 'firmware' cores) needs gcc (none found on PATH; "
                             "install gcc, e.g. `apt-get install gcc`, or use --core casadi64, or --core ref32 for "
                             "the same bits at about 2 ms per step)")
    return cc


def _compiler_id(cc: str) -> str:
    """The compiler's version line and target (``-dumpmachine``), and this machine's architecture.

    The version line alone is the same for a distribution's gcc on every architecture
    ("gcc (Debian 12.2.0-14) 12.2.0"): a cache shared between an x86-64 and an arm64 host
    (a network home) would hand one the other's library.
    """
    try:
        r = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60)
        t = subprocess.run([cc, "-dumpmachine"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CoreBuildError(f"cannot run the C compiler {cc}: {exc}") from exc
    version = r.stdout.splitlines()[0] if r.stdout else cc
    target = t.stdout.strip() if t.returncode == 0 else ""
    return f"{version}\0{target}\0{platform.machine()}"


def _umask() -> int:
    """The process's umask, read without changing it (``os.umask`` would, for every thread)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


def _digest_path(lib: Path) -> Path:
    return lib.with_name(lib.name + DIGEST_SUFFIX)


def _file_sha256(path: Path | str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def library_intact(lib: Path) -> bool:
    """True when ``lib`` is a file whose bytes have the sha256 recorded next to it when it was built.

    A cached library is loaded only then: a truncated one (a full disk, an interrupted copy of
    the cache) made dlopen kill the process with SIGBUS, with no message.
    """
    try:
        return lib.is_file() and _file_sha256(lib) == _digest_path(lib).read_text().strip()
    except (OSError, UnicodeDecodeError):
        return False


def build_library(sources: dict[str, str], extra_flags: tuple[str, ...] = (),
                  units: tuple[str, ...] | None = None) -> Path:
    """Compile ``sources`` (file name -> text) into the cache; its path.

    ``units``: the ``.c`` files given to the compiler (default: every ``.c``);
    a unity build passes only the file that includes the others.
    """
    cc = find_compiler()
    flags = HOST_CFLAGS + tuple(extra_flags)
    cfiles = sorted(units) if units is not None else sorted(n for n in sources if n.endswith(".c"))
    missing = [n for n in cfiles if n not in sources]
    if missing:
        raise CoreBuildError(f"compilation units {missing} are not among the sources")
    h = hashlib.sha256()
    for part in (_compiler_id(cc), " ".join(flags), " ".join(cfiles),
                 *[f"{k}\0{v}" for k, v in sorted(sources.items())]):
        h.update(part.encode())
        h.update(b"\0\0")
    folder = cache_root() / "cores" / h.hexdigest()[:24]
    lib = folder / LIB_NAME
    if library_intact(lib):
        return lib
    try:
        folder.mkdir(parents=True, exist_ok=True)
        # mkstemp makes owner-only files (0600); a cache filled by one user (a CI image, a shared
        # LCE_CACHE) must stay loadable by others, so the files get the modes the umask allows
        umask = _umask()
        for name, text in sources.items():
            p = folder / name
            if not p.exists() or p.read_text() != text:
                # a unique temporary per writer (threads of one process too), then an atomic rename
                fd, tmp = tempfile.mkstemp(prefix=f".{name}.", dir=folder)
                with os.fdopen(fd, "w", newline="\n") as f:
                    f.write(text)
                os.chmod(tmp, 0o666 & ~umask)
                os.replace(tmp, p)
        fd, tmp_lib = tempfile.mkstemp(prefix=".lib", suffix=".so", dir=folder)
        os.close(fd)
    except OSError as exc:
        raise CoreBuildError(f"cannot write the core build folder {folder}: {exc} (set LCE_CACHE to a writable folder)") from exc
    cmd = [cc, *flags, "-o", tmp_lib, *cfiles]
    r = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if r.returncode != 0:
        Path(tmp_lib).unlink(missing_ok=True)
        msg = (r.stderr or r.stdout).strip().splitlines()
        head = "\n".join(msg[:20])
        said = f":\n{head}" if head else f": it exited with status {r.returncode} and printed nothing"
        raise CoreBuildError(f"compiling the generated C failed ({' '.join(cmd[:1] + list(flags))}) in {folder}{said}")
    if os.path.getsize(tmp_lib) == 0:  # (LCE_CC=true): cached, it failed to load on every later run too
        Path(tmp_lib).unlink(missing_ok=True)
        raise CoreBuildError(f"the C compiler {cc} exited with status 0 but wrote no library: is it a C compiler? "
                             "(set LCE_CC to gcc or another C99 compiler, or unset it)")
    try:
        os.chmod(tmp_lib, 0o777 & ~umask)  # the linker may keep the temporary's 0600 (+x)
    except OSError:
        pass
    tmp_digest = None
    try:
        # the digest first, then the library: a reader finds either the old library (with the
        # new digest: rebuilt once more) or the new one with its digest, never a library it trusts
        # without cause
        fd, tmp_digest = tempfile.mkstemp(prefix=".lib", suffix=DIGEST_SUFFIX, dir=folder)
        with os.fdopen(fd, "w") as f:
            f.write(_file_sha256(tmp_lib) + "\n")
        os.chmod(tmp_digest, 0o666 & ~umask)
        os.replace(tmp_digest, _digest_path(lib))
        os.replace(tmp_lib, lib)
    except OSError as exc:  # e.g. a folder where the library or its digest belongs
        for tmp in (tmp_lib, tmp_digest):
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
        raise CoreBuildError(f"cannot store the built C core in the cache folder {folder}: {exc} (delete that "
                             "folder to have it rebuilt, or set LCE_CACHE to another folder)") from None
    return lib
