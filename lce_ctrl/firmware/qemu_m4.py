"""The generated core's self-test on an emulated Cortex-M4F (QEMU ``mps2-an386``).

The host's bit-accuracy tests compare the C core built by the host's gcc on
x86-64 with the float32 reference. This runs the same generated sources, built
by ``arm-none-eabi-gcc`` for ``-mcpu=cortex-m4 -mfpu=fpv4-sp-d16
-mfloat-abi=hard`` (another instruction set, another compiler, the single-
precision FPU with its fused multiply-add that ``-ffp-contract=off`` must keep
out), and runs ``lce_core_selftest()`` on QEMU's Cortex-M4F board, whose FPU is
emulated bit-exactly. It reports the self-test's own verdict: how many of its
vectors give other bits than the host's reference.

The harness (``firmware/qemu/``) is bare metal: a vector table, the FPU enable,
and ARM semihosting for one line of output and the exit. ``fpscr_set`` ORs bits
into the FPU's control register before the self-test (round toward zero:
``FPSCR_ROUND_TOWARD_ZERO``, the C28x FPU's mode when its RND32 bit is clear),
which shows that the self-test catches such a target.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ..interrupts import DeferredInterrupts
from .build import FIRMWARE_DIR

HARNESS_DIR = FIRMWARE_DIR / "qemu"
#: the generated files the self-test program is built from
CORE_FILES = ("lce_core.c", "lce_math.c", "lce_core_selftest.c")
HARNESS_FILES = ("m4_start.c", "m4_selftest_main.c")
ARM_CC = "arm-none-eabi-gcc"
QEMU = "qemu-system-arm"
#: the strict flags of the firmware's Cortex-M4F build (firmware/Makefile, targets m4 and qemu-selftest:
#: GCC_STRICT and M4FLAGS), and what an image without a C library needs (-ffreestanding -nostdlib
#: -nostartfiles; -ffreestanding also keeps gcc from turning the zeroing loops into memset calls, which
#: the objects of ``make m4`` make: a board image links memset from its C library)
M4_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Werror=double-promotion",
            "-fsingle-precision-constant", "-Wconversion", "-Werror",
            "-ffp-contract=off", "-fno-fast-math", "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16",
            "-mfloat-abi=hard", "-ffreestanding", "-nostdlib", "-nostartfiles")
QEMU_ARGS = ("-M", "mps2-an386", "-nographic", "-monitor", "none", "-serial", "none",
             "-semihosting-config", "enable=on,target=native")
#: FPSCR RMode = 0b11 (bits 23:22)
FPSCR_ROUND_TOWARD_ZERO = 0x00C00000
#: FPSCR FZ (bit 24): subnormal operands and results are flushed to zero
FPSCR_FLUSH_TO_ZERO = 0x01000000
_LINE = re.compile(r"LCE_SELFTEST vectors=(\d+) failed=(\d+) worst_ulp=(\d+) worst_vector=(\d+) worst_word=(\d+)")


class M4ToolMissing(RuntimeError):
    """arm-none-eabi-gcc or qemu-system-arm is not installed (the message says which package)."""


class M4RunError(RuntimeError):
    """The self-test program did not build, or did not run to its result line."""


@dataclass(frozen=True)
class M4SelftestResult:
    """The fields of ``lce_core_selftest_result`` as the emulated M4F reported them."""

    vectors: int
    failed: int
    worst_ulp: int
    worst_vector: int
    worst_word: int


def missing_tools() -> str | None:
    """None when both tools are here, else one line saying what to install."""
    missing = [(tool, pkg) for tool, pkg in ((ARM_CC, "gcc-arm-none-eabi"), (QEMU, "qemu-system-arm"))
               if shutil.which(tool) is None]
    if not missing:
        return None
    return (" and ".join(t for t, _ in missing) + " not installed (Debian: apt-get install "
            + " ".join(p for _, p in missing) + "; .ci/run installs them)")


def check_core_folder(core: Path) -> None:
    """M4RunError unless ``core`` holds the generated files a self-test build needs (its C and headers)."""
    absent = [f for f in CORE_FILES + ("lce_core.h", "lce_math.h", "lce_core_selftest.h") if not (core / f).is_file()]
    if absent:
        raise M4RunError(f"{core}: no {', '.join(absent)} (a folder written by lce-codegen --out holds them)")


#: the optimisation flags the harness builds with
OPT_LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os")


def check_opt(opt: str) -> None:
    """ValueError unless ``opt`` is one of :data:`OPT_LEVELS`."""
    if opt not in OPT_LEVELS:
        raise ValueError(f"opt must be one of {' '.join(OPT_LEVELS)}, got {opt!r}")


def run_selftest_on_m4(core_dir: Path | str = FIRMWARE_DIR / "generated", *, opt: str = "-O2",
                       fpscr_set: int = 0, timeout_s: float = 120.0) -> M4SelftestResult:
    """Build the self-test of the core in ``core_dir`` for the Cortex-M4F and run it under QEMU.

    ``opt``: the optimisation flag (the bits must not depend on it); ``fpscr_set``:
    FPSCR bits set before the self-test (0: the reset state, round to nearest).
    """
    core = Path(core_dir)
    check_core_folder(core)
    why = missing_tools()
    if why:
        raise M4ToolMissing(why)
    check_opt(opt)
    if not 0 <= fpscr_set < 2 ** 32:
        raise ValueError(f"fpscr_set must be a 32-bit mask, got {fpscr_set!r}")
    rc, text = build_and_run([HARNESS_DIR / f for f in HARNESS_FILES] + [core / f for f in CORE_FILES], [core],
                              [f"M4_FPSCR_SET={fpscr_set:#x}u"] if fpscr_set else [], opt, timeout_s,
                              f"the self-test of {core}")
    m = _LINE.search(text)
    result = None if m is None else M4SelftestResult(*(int(g) for g in m.groups()))
    if result is None or rc != (1 if result.failed else 0):  # exit 1: the program saw failed vectors
        raise M4RunError(f"{QEMU} exited with {rc} without the self-test's line (output: {text.strip()[-300:]!r})")
    return result


def run_tool(cmd: list[str], timeout_s: float | None = None) -> subprocess.CompletedProcess:
    """``subprocess.run`` (output captured, no stdin) that, when interrupted, asks the tool to stop first.

    ``subprocess.run`` kills only its child, with SIGKILL, on Ctrl-C / SIGTERM: gcc's driver then
    left its temporary ``cc*.s`` / ``cc*.o`` files in $TMPDIR and its cc1 / as running. The tool
    runs in a process group of its own, which gets SIGTERM (gcc removes its files), then SIGKILL.
    An interrupt while the tool starts is raised once it has started (raised inside ``Popen``, it
    left the tool running on, unattended).
    """
    deferred = DeferredInterrupts()
    try:
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                             text=True, start_new_session=True)
    except BaseException:
        deferred.deliver()
        raise
    with p:
        try:
            deferred.deliver()  # the interrupt noted meanwhile, if any: raised here, where the tool is stopped
            out, err = p.communicate(timeout=timeout_s)
        except BaseException:
            _stop_group(p)
            raise
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def _stop_group(p: subprocess.Popen) -> None:
    """SIGTERM to ``p``'s process group, SIGKILL if it is still there 2 s later; back when it is gone."""
    import os
    import signal

    for sig in (signal.SIGTERM, signal.SIGKILL):
        deadline = time.monotonic() + 2.0
        try:
            os.killpg(p.pid, sig)
            while time.monotonic() < deadline:
                p.poll()  # reaps the leader: a zombie would keep the group alive
                os.killpg(p.pid, 0)
                time.sleep(0.01)
        except ProcessLookupError:  # the whole group has ended
            return


def build_and_run(sources: list[Path], include_dirs: list[Path], defines: list[str], opt: str, timeout_s: float,
                   what: str, qemu_args: tuple[str, ...] = (), elf_copy: Path | None = None) -> tuple[int, str]:
    """Link ``sources`` with the bare-metal start-up for mps2-an386 and run them: (exit status, output).

    ``qemu_args``: more options for QEMU (the step cost's ``-icount``); ``elf_copy``: where to keep
    the program (the step cost disassembles it).
    """
    with tempfile.TemporaryDirectory(prefix="lce-m4-") as tmp:
        elf = Path(tmp) / "program.elf"
        cmd = [ARM_CC, *M4_FLAGS, opt, "-T", str(HARNESS_DIR / "m4_qemu.ld"),
               *(f"-I{d}" for d in include_dirs), f"-I{HARNESS_DIR}", *(f"-D{d}" for d in defines),
               *(str(f) for f in sources), "-lgcc", "-o", str(elf)]
        r = run_tool(cmd)
        if r.returncode != 0 or r.stderr.strip():
            raise M4RunError(f"the Cortex-M4F build of {what} failed:\n{r.stderr.strip()}")
        if elf_copy is not None:
            shutil.copyfile(elf, elf_copy)
        try:
            r = run_tool([QEMU, *QEMU_ARGS, *qemu_args, "-kernel", str(elf)], timeout_s)
        except subprocess.TimeoutExpired:
            raise M4RunError(f"{QEMU} did not finish {what} in {timeout_s:g} s") from None
    return r.returncode, r.stdout + "\n" + r.stderr  # semihosting writes to QEMU's stderr


def run_fuzz_on_m4(n_streams: int, seed: int = 1, *, opt: str = "-O2", timeout_s: float = 300.0) -> dict[str, int]:
    """The firmware's parser fuzz (``firmware/host/fw_fuzz.c``) on the emulated M4F: its 13 counters.

    The same seed gives the same streams on every platform, so the counters must
    equal the host library's (``FirmwareLib.fuzz``): the CAN, Modbus and vision
    codecs accept, reject and decode the same octets on both.
    """
    from .binding import FUZZ_KEYS

    if not (0 <= n_streams < 2 ** 32 and 0 <= seed < 2 ** 32):
        raise ValueError(f"n_streams and seed must be 0 .. 2**32 - 1, got {n_streams}, {seed}")
    check_opt(opt)
    why = missing_tools()
    if why:
        raise M4ToolMissing(why)
    src, host = FIRMWARE_DIR / "src", FIRMWARE_DIR / "host"
    sources = [HARNESS_DIR / "m4_start.c", HARNESS_DIR / "m4_fuzz_main.c", host / "fw_fuzz.c",
               *(src / f for f in ("fw_bytes.c", "fw_can.c", "fw_modbus.c", "fw_vision.c"))]
    rc, text = build_and_run(sources, [src, host], [f"M4_FUZZ_STREAMS={n_streams}uL", f"M4_FUZZ_SEED={seed}uL"],
                              opt, timeout_s, "the parser fuzz")
    m = re.search(r"LCE_FUZZ((?: \d+){%d})" % len(FUZZ_KEYS), text)
    if m is None or rc not in (0, 1):
        raise M4RunError(f"{QEMU} exited with {rc} without the fuzz counters (output: {text.strip()[-300:]!r})")
    return dict(zip(FUZZ_KEYS, (int(v) for v in m.group(1).split())))


def many_vector_sources(law, n_random: int, wild_fraction: float = 0.1) -> dict[str, str]:
    """The generated C of ``law`` with a self-test of ``n_random`` random vectors and every edge case.

    The shipped self-test has 20 vectors to fit a board; on the emulated M4F
    there is room for thousands, drawn as the bit-exactness tests draw theirs
    (``wild_fraction`` of them with magnitudes 1e-30 .. 1e30), plus each edge
    case of ``lce_ctrl.reference.cases.edge_cases`` (NaN and inf in every
    element, denormals, singular arms, an obstacle exactly at the EE).
    """
    from ..codegen.generate import generate
    from ..codegen.selftest import emit_selftest

    gen = generate(law)
    files = dict(gen.sources)
    files.update(emit_selftest(law, gen.program, n_random=n_random, edge_labels=None, wild_fraction=wild_fraction))
    return files


def run_many_vectors_on_m4(law, n_random: int = 2000, *, opt: str = "-O2", fpscr_set: int = 0,
                           timeout_s: float = 300.0) -> M4SelftestResult:
    """:func:`run_selftest_on_m4` on :func:`many_vector_sources` of ``law`` (built in a temporary folder)."""
    why = missing_tools()
    if why:
        raise M4ToolMissing(why)
    with tempfile.TemporaryDirectory(prefix="lce-m4-core-") as tmp:
        for name, text in many_vector_sources(law, n_random).items():
            (Path(tmp) / name).write_text(text)
        return run_selftest_on_m4(tmp, opt=opt, fpscr_set=fpscr_set, timeout_s=timeout_s)
