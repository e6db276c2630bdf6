#!/usr/bin/env python3
"""Float32 (the generated C, bit-identical to ref32) versus float64 (CasADi) per output.

    python tools/accuracy_report.py [-n 100000] [--seed 2026] [--out docs/accuracy.md]

1. Random batch: plausible inputs and states (``lce_ctrl.reference.cases.random_batch``
   without the mixed-magnitude rows); the float32 step and the CasADi double step on
   the same (float32) inputs, per output field: max and 99.9th percentile absolute
   error, max relative error (|err| / max(|ref|, 1)), and how many samples take a
   different discrete decision (the fault flags differ), which are left out of the
   error columns.
2. Closed loop fig8 and fig12: (a) one-step error along the float32 run (the double
   step evaluated on exactly the float32 run's inputs and states); (b) the float32
   run against the double run (trajectories drift apart by accumulated rounding).

The C core is not needed: ref32 is bit-identical to it (tests/test_bitexact.py).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lce_ctrl.config import ConfigError, load_controller, load_scenario  # noqa: E402
from lce_ctrl.core import make_core  # noqa: E402
from lce_ctrl.law.default import build_paper_law  # noqa: E402
from lce_ctrl.reference.cases import random_batch  # noqa: E402
from lce_ctrl.sim.runner import simulate  # noqa: E402
from lce_ctrl.sim.metrics import format_seconds  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402


class Recording:
    """A core wrapper that keeps every (inputs, state) it was called with."""

    def __init__(self, core) -> None:
        self.core, self.name, self.dtype = core, core.name, core.dtype
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def step(self, u, x):
        self.calls.append((np.array(u), np.array(x)))
        return self.core.step(u, x)


def casadi_batch(law, u: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = law.function.map(u.shape[0])
    y, xn = f(u.T.astype(float), x.T.astype(float))
    return np.array(y).T, np.array(xn).T


def field_errors(law, y32: np.ndarray, y64: np.ndarray, same: np.ndarray) -> list[tuple]:
    rows = []
    for f in law.outputs:
        if f.name == "fault_flags":
            continue
        s = law.outputs.slice(f.name)
        a, b = y32[same, s].astype(float), y64[same, s]
        err = np.abs(a - b)
        rel = err / np.maximum(np.abs(b), 1.0)
        finite = np.isfinite(err)
        e = err[finite]
        rows.append((f.name, f.unit, float(e.max()) if e.size else 0.0,
                     float(np.quantile(e, 0.999)) if e.size else 0.0,
                     float(rel[finite].max()) if e.size else 0.0, int((~finite).sum())))
    return rows


def table(rows: list[tuple]) -> list[str]:
    out = ["| output | unit | max abs error | 99.9 % abs error | max rel error | non-finite |",
           "|---|---|---|---|---|---|"]
    for name, unit, mx, q, rel, nf in rows:
        out.append(f"| {name} | {unit} | {mx:.3g} | {q:.3g} | {rel:.3g} | {nf} |")
    return out


#: the largest -n: about 6 GB (6 KB per sample)
MAX_N = 1_000_000


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-n", type=int, default=100_000,
                    help=f"samples of the random batch, 1 .. {MAX_N:,} (default 100,000; about 6 KB each)")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the random batch, 0 or more (default 2026)")
    ap.add_argument("--config", default=None, help="controller TOML file (default: the shipped planar7.toml)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "accuracy.md"),
                    help="the Markdown report to write (default docs/accuracy.md)")
    args = ap.parse_args(argv)
    if not 1 <= args.n <= MAX_N:  # a huge -n was a numpy MemoryError traceback
        ap.error(f"-n must be 1 .. {MAX_N:,} (got {args.n})")
    if args.seed < 0:  # numpy's "expected non-negative integer" traceback
        ap.error(f"--seed must be 0 or more (got {args.seed})")
    out = pathlib.Path(args.out)
    if out.is_dir() or not out.parent.is_dir():  # checked now: the report takes a while
        ap.error(f"--out {args.out}: " + ("is a folder; give a file name" if out.is_dir()
                                          else "its folder does not exist"))
    try:
        cfg = load_controller(args.config)
    except ConfigError as exc:
        ap.error(f"--config: {exc}")
    try:  # the report is written aside and moved in: an unwritable folder shows now, not after the runs
        fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    except OSError as exc:  # (was an OSError traceback once the report was done)
        ap.error(f"--out {args.out}: cannot write into its folder ({exc.strerror or exc})")
    os.close(fd)
    tmp = pathlib.Path(tmp_name)
    try:
        return _report(args, cfg, out, tmp)
    finally:
        tmp.unlink(missing_ok=True)  # a fault or Ctrl-C before the move: no stray temporary file


def _report(args: argparse.Namespace, cfg, out: pathlib.Path, tmp: pathlib.Path) -> int:
    law = build_paper_law(cfg)
    ref = make_core("ref32", law)
    fl = law.outputs.slice("fault_flags")
    from lce_ctrl.law.context import FAULT_BITS

    tie_bit = 1 << FAULT_BITS["ee_speed_limited"]

    def decisions(y32, y64):
        """(same decisions, ee-speed flag flips): the EE speed flag alone is a tie, not a decision."""
        a = y32[:, fl].ravel().astype(np.int64)
        b = y64[:, fl].ravel().round().astype(np.int64)
        return ((a ^ b) & ~tie_bit) == 0, int((((a ^ b) & tie_bit) != 0).sum())
    md = ["# Float32 versus float64 accuracy of the exported step", "",
          "Written by `tools/accuracy_report.py` (float32: the generated C, bit-identical to the `ref32` "
          "replay; float64: the CasADi function). Errors are |float32 - float64| per output element; "
          "relative errors are |err| / max(|float64|, 1).", ""]

    u, x = random_batch(law, args.n, seed=args.seed, wild_fraction=0.0)
    y32, x32 = ref.step_batch(u, x)
    y64, x64 = casadi_batch(law, u, x)
    same, ties = decisions(y32, y64)
    md += [f"## Random batch ({args.n} samples, seed {args.seed})", "",
           f"{int((~same).sum())} samples ({(~same).mean() * 100:.2f} %) take a different discrete decision "
           "(a fault flag other than ee_speed_limited differs: a limit or a guard switches on one side of a "
           "threshold only); they are left out. The ee_speed_limited flag alone differs in "
           f"{ties} samples ({ties / args.n * 100:.1f} %): the planner / avoider step often has exactly the "
           "limit's length, so `|dX| > v_max dT` is decided by the last bit (the step itself differs by "
           "rounding only); those samples are kept.", ""]
    md += table(field_errors(law, y32, y64, same))
    md += ["", "The 99.9 % column is the rounding error. The few large maxima (theta_cmd, theta_dot_cmd, "
           "speed_scale) come from samples where a discrete choice that no flag shows flips: the nearest "
           "critical point to an obstacle is an argmin, and random arms produce pairs of critical points whose "
           "distances differ by ~1e-6 mm (two links crossing); float32 and float64 then pick different points, "
           "so the arm-avoidance step differs by far more than rounding. Such ties do not occur in the "
           "closed-loop runs below."]
    ns = law.state
    st_err = np.abs(x32[same].astype(float) - x64[same])
    md += ["", "Next state, max abs error per field: " + ", ".join(
        f"{f.name} {np.nanmax(st_err[:, ns.slice(f.name)]):.3g}" for f in ns) + ".", ""]

    for name in ("fig8", "fig12"):
        sc = load_scenario(name)
        rec = Recording(ref)
        run32 = simulate(law, rec, sc, progress=False)
        uu = np.array([c[0] for c in rec.calls])
        xx = np.array([c[1] for c in rec.calls])
        yy32 = np.array(run32.recorder.outputs, dtype=np.float32)
        yy64, _ = casadi_batch(law, uu, xx)
        same, ties = decisions(yy32, yy64)
        md += [f"## Closed loop {name} ({len(uu)} steps)", "",
               f"(a) One step along the float32 run ({int((~same).sum())} steps with different decisions left "
               f"out; ee_speed_limited alone differs in {ties} steps):", ""]
        md += table(field_errors(law, yy32, yy64, same))
        run64 = simulate(law, make_core("casadi64", law), sc, progress=False)
        o32 = np.array(run32.recorder.outputs)
        o64 = np.array(run64.recorder.outputs)
        md += ["", "(b) Float32 run against the float64 run (each in its own closed loop):", "",
               "| output | max abs difference over the run | at the end |", "|---|---|---|"]
        for f in ("theta_cmd", "ee_pose", "pose_error", "dx"):
            s = law.outputs.slice(f)
            d = np.abs(o32[:, s] - o64[:, s])
            md.append(f"| {f} | {d.max():.3g} | {d[-1].max():.3g} |")
        m32, m64 = run32.metrics, run64.metrics
        md += ["", f"Convergence time: float32 {format_seconds(m32.get('t_converge_s'))}, "
               f"float64 {format_seconds(m64.get('t_converge_s'))}; "
               f"final position error: float32 {m32.get('final_position_error_mm'):.4g} mm, "
               f"float64 {m64.get('final_position_error_mm'):.4g} mm.", ""]
    text = "\n".join(md) + "\n"
    tmp.write_text(text)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600: the mode a plain write would give
    os.replace(tmp, out)  # whole or not at all (a fault or Ctrl-C while writing left half a report)
    print(text)
    return 0


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
