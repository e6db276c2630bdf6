"""The generated step's cost, measured: instructions per step on the emulated Cortex-M4F.

SPEC 5 asks for a fixed cost per step, and the generator is built for one:
straight-line code, no loops on data, every select between values already
computed. ``tools/cycle_report.py`` prices that code for the C28x from the
source. This counts what a real compiler made of it: the instructions
``arm-none-eabi-gcc`` emitted for ``lce_core_step`` execute under QEMU's
``-icount`` mode, where virtual time advances by a fixed amount per guest
instruction, and ``firmware/qemu/m4_cost_main.c`` reads SysTick before and
after each step of a self-test's vectors (NaN, inf, denormal and singular
edge cases included), and ``m4_paths`` bounds it for every input: the step's
code has no loop, and its longest path is the most it can execute. Three calibration blocks of nops give the ticks per
instruction and what the reads add, and are checked against each other, so a
QEMU whose counting were not exact is an error, not a figure.

What is left as spread is the compiler's: gcc turns some selects (``c ? a :
b``) into branches, which skip a few instructions one way or the other. A loop
on data (a range reduction that iterates, a search) would show as a spread
that grows with the inputs' magnitudes.
"""

from __future__ import annotations

import re
import statistics
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .build import FIRMWARE_DIR
from .m4_paths import OBJDUMP, disassemble, longest_path
from .qemu_m4 import (HARNESS_DIR, M4RunError, M4ToolMissing, build_and_run, check_core_folder, check_opt,
                      many_vector_sources, missing_tools)

#: QEMU's deterministic instruction counting: 2**10 ns of virtual time per guest instruction
#: (SysTick, 24 bits on the board's 25 MHz clock, then moves 25.6 ticks per instruction and
#: holds a step of up to about 650,000 instructions)
ICOUNT_ARGS = ("-icount", "shift=10")
COST_FILES = ("m4_start.c", "m4_cost_main.c")
#: the core's files the cost program links (the self-test's source is included by m4_cost_main.c)
CORE_FILES = ("lce_core.c", "lce_math.c")
_CAL = re.compile(r"LCE_COST_CAL nop100=(\d+) nop5100=(\d+) nop10100=(\d+)")
#: how far, in instructions, the calibration blocks may stray from a straight line
CAL_TOLERANCE = 2.0
_ROW = re.compile(r"LCE_COST v=(\d+) ticks=(\d+)")
_END = re.compile(r"LCE_COST_END vectors=(\d+)")


class NoFixedCost(M4RunError):
    """gcc's code of the step has a loop, or a jump the analysis cannot follow: no bound for all inputs."""


#: what the measurement adds to the step's own instructions: the call (arguments, ``bl``) between the reads
CALL_OVERHEAD = 8
#: SysTick's 24 bits: a step of more ticks would be measured modulo this
SYSTICK_RANGE = 2 ** 24


@dataclass(frozen=True)
class M4StepCost:
    """Instructions per ``lce_core_step`` on each vector, as the emulated M4F executed them."""

    instructions: tuple[int, ...]
    labels: tuple[str, ...]
    opt: str
    ticks_per_instruction: float
    #: the most instructions any input can make the step execute: the longest path through gcc's code
    #: (``m4_paths.longest_path``; the measurements add the call's few, at most :data:`CALL_OVERHEAD`)
    longest_path: int

    @property
    def least(self) -> int:
        return min(self.instructions)

    @property
    def most(self) -> int:
        return max(self.instructions)

    @property
    def median(self) -> float:
        return statistics.median(self.instructions)

    @property
    def spread(self) -> float:
        """(most - least) / least: 0 for a cost that does not depend on the inputs."""
        return (self.most - self.least) / self.least

    def label_of(self, instructions: int) -> str:
        """The first vector's label whose step took ``instructions``."""
        return self.labels[self.instructions.index(instructions)]


def instructions_from_ticks(ticks: list[int], nop100: int, nop5100: int, nop10100: int) -> tuple[list[int], float]:
    """(instructions per measurement, ticks per instruction) from SysTick readings.

    ``nop100`` / ``nop5100`` / ``nop10100``: the ticks across blocks of 100, 5,100
    and 10,100 nops, read in one asm statement each. The ticks per instruction
    come from the outer two (10,000 instructions apart, so a tick's rounding moves
    a step's count by less than 0.01); the middle one must then count as 5,000
    more than the first, to :data:`CAL_TOLERANCE` instructions, or the counting is
    not exact (QEMU run without ``-icount``, where SysTick follows the host's
    clock) and this raises M4RunError. What the reads add to a block (an
    instruction or two under QEMU 7.2, which times an I/O access to about one
    instruction) is taken off every measurement.
    """
    per = (nop10100 - nop100) / 10_000
    if per <= 0 or abs((nop5100 - nop100) / per - 5_000) > CAL_TOLERANCE:
        raise M4RunError(f"QEMU's instruction counting is not exact (SysTick ticks across 100, 5,100 and 10,100 "
                         f"nops: {nop100}, {nop5100}, {nop10100}): run it with {' '.join(ICOUNT_ARGS)}")
    reads = nop100 / per - 100
    return [round(t / per - reads) for t in ticks], per


def parse_cost_output(text: str) -> tuple[list[int], float]:
    """The instructions per vector and the ticks per instruction from the cost program's output."""
    cal, end = _CAL.search(text), _END.search(text)
    rows = [(int(v), int(t)) for v, t in _ROW.findall(text)]
    if cal is None or end is None or [v for v, _ in rows] != list(range(int(end.group(1)))):
        raise M4RunError(f"the step cost program did not report every vector (output: {text.strip()[-300:]!r})")
    return instructions_from_ticks([t for _, t in rows], *(int(g) for g in cal.groups()))


def measure_step_cost_on_m4(core_dir: Path | str = FIRMWARE_DIR / "generated", labels: list[str] | None = None, *,
                            opt: str = "-O2", timeout_s: float = 300.0) -> M4StepCost:
    """Instructions per step of the core in ``core_dir`` on each vector of its self-test.

    ``labels``: one per self-test vector (``selftest_vectors``'s), for naming the
    cheapest and dearest; default ``vector N``.
    """
    check_opt(opt)
    core = Path(core_dir)
    check_core_folder(core)  # the self-test's files: m4_cost_main.c includes lce_core_selftest.c
    why = missing_tools()
    if why:
        raise M4ToolMissing(why)
    with tempfile.TemporaryDirectory(prefix="lce-m4-cost-elf-") as tmp:
        elf = Path(tmp) / "cost.elf"
        rc, text = build_and_run([HARNESS_DIR / f for f in COST_FILES] + [core / f for f in CORE_FILES], [core], [],
                                  opt, timeout_s, f"the step cost of {core}", ICOUNT_ARGS, elf)
        if rc != 0:
            raise M4RunError(f"the step cost program exited with {rc} (output: {text.strip()[-300:]!r})")
        try:
            functions = disassemble([elf])
        except FileNotFoundError:
            raise M4ToolMissing(f"{OBJDUMP} not installed (Debian: apt-get install binutils-arm-none-eabi, "
                                "which gcc-arm-none-eabi brings)") from None
        if "lce_core_step" not in functions:
            raise M4RunError(f"no lce_core_step in the disassembly of the step cost program built from {core}")
        try:
            bound = longest_path(functions, "lce_core_step")
        except ValueError as exc:  # a loop, or UnknownControlFlow
            raise NoFixedCost(f"the M4F code of lce_core_step has no bound for every input: {exc}") from exc
    counts, per = parse_cost_output(text)
    if (bound + CALL_OVERHEAD) * per >= SYSTICK_RANGE:
        raise M4RunError(f"a step of up to {bound:,} instructions is more than SysTick's 24 bits hold at "
                         f"{per:.2f} ticks per instruction: the measurement would wrap")
    if max(counts) > bound + CALL_OVERHEAD:
        raise M4RunError(f"a step measured {max(counts):,} instructions, more than the longest path through its "
                         f"code ({bound:,}) and the call ({CALL_OVERHEAD}): the analysis (m4_paths) is wrong here")
    names = labels if labels is not None else [f"vector {i}" for i in range(len(counts))]
    if len(names) != len(counts):
        raise ValueError(f"{len(names)} labels for {len(counts)} vectors")
    return M4StepCost(tuple(counts), tuple(names), opt, per, bound)


def measure_many_vectors_cost_on_m4(law, n_random: int = 300, *, opt: str = "-O2",
                                    timeout_s: float = 300.0) -> M4StepCost:
    """:func:`measure_step_cost_on_m4` on ``n_random`` random vectors (a tenth with magnitudes
    1e-30 .. 1e30) and every edge case of ``lce_ctrl.reference.cases.edge_cases``."""
    from ..codegen.selftest import selftest_labels
    from ..reference.cases import edge_cases

    why = missing_tools()
    if why:
        raise M4ToolMissing(why)
    labels = selftest_labels(n_random, edge_cases(law)[2], None)
    with tempfile.TemporaryDirectory(prefix="lce-m4-cost-") as tmp:
        for name, text in many_vector_sources(law, n_random).items():
            (Path(tmp) / name).write_text(text)
        return measure_step_cost_on_m4(tmp, labels, opt=opt, timeout_s=timeout_s)
