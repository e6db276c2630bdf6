#!/usr/bin/env python3
"""Where the estimated C28x cycles of a step go.

    python tools/cycle_report.py [--config FILE]

Prints the manifest's per-operation histogram, then an ablation per law part:
the step is rebuilt with one part replaced by a trivial stand-in (the law
modules are not modified: the stand-ins are patched in for this process only)
and the cycle difference is that part's cost. Also the scaling with obstacle
slots and critical points, and what fusing CasADi's if_else patterns into
selects and dropping the NaN test of fmin / fmax of a constant saved
(``lce_ctrl/codegen/fuse.py``).
"""

from __future__ import annotations

import argparse
import contextlib
import pathlib
import sys
from unittest import mock

import casadi as ca

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.codegen import cost  # noqa: E402
from lce_ctrl.codegen.program import Program  # noqa: E402
from lce_ctrl.config import ConfigError, load_controller  # noqa: E402
from lce_ctrl.law.default import build_paper_law  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402


def cycles(cfg) -> tuple[int, int]:
    prog = Program.from_function(build_paper_law(cfg).function)
    return cost.estimate(prog)["cycles_per_step"], len(prog.instrs)


def ablations(cfg):
    """(label, factory of a context manager that swaps the part for a stand-in), labelled for ``cfg``."""
    import lce_ctrl.law.avoiders.arm_lce as arm
    import lce_ctrl.law.step as step

    def first(keys, payloads):
        return keys[0], payloads[0]

    out = []
    try:
        import lce_ctrl.law.limits.clearance_scale as cs

        @contextlib.contextmanager
        def no_clearance():
            with mock.patch.object(cs.ClearanceScale, "apply_split", lambda self, ctx, task, avoid: task + avoid), \
                    mock.patch.object(cs.ClearanceScale, "apply", lambda self, ctx, d: d):
                yield

        out.append(("safety: clearance limit (per obstacle x link: distance, S-function, divisions)",
                    no_clearance))
    except ImportError:
        pass
    return out + [
        ("non-finite guard: all_finite checks (inputs, state, results)",
         lambda: mock.patch.object(step, "all_finite", lambda v: ca.SX(1))),
        ("non-finite guard: hold_if selects on every output and state",
         lambda: mock.patch.object(step, "hold_if", lambda ok, v, fb: v)),
        ("arm avoidance: nearest critical point (per link the nearest of its points, then the nearest link; "
         f"x {cfg.max_obstacles} obstacle slot{'s' if cfg.max_obstacles != 1 else ''})",
         lambda: mock.patch.object(arm, "select_min", first)),
        ("arm avoidance: the whole null-space term (eq 25-35)",
         lambda: mock.patch.object(arm.LCEArmAvoider, "null_motion",
                                   lambda self, ctx, d: ca.SX.zeros(ctx.cfg.n_joints, 1))),
    ]


def if_else_patterns(prog: Program) -> int:
    """How many ADD(if_else_zero(c, a), if_else_zero(!c, b)) = CasADi's if_else(c, a, b) there are."""
    producer: dict[int, object] = {}
    n = 0
    for ins in prog.instrs:
        if ins.op == "add":
            a, b = (producer.get(r) for r in ins.args)
            if a is not None and b is not None and a.op == b.op == "if_else_zero":
                n += 1
        if ins.out >= 0:
            producer[ins.out] = ins
    return n


def fusion_line(law, fused: Program) -> str:
    """What ``codegen/fuse.py``'s rewrites saved, against CasADi's own list (one line per rewrite)."""
    raw = Program.from_function(law.function, fuse=False)
    counts, raw_counts = fused.op_counts(), raw.op_counts()

    def saving(pairs: dict[str, tuple[str, int]]) -> int:
        """Cycles saved by rewriting ``n`` instructions ``old`` -> ``new`` ({new: (old, n)})."""
        return sum(n * (cost.instruction_cycles(old) - cost.instruction_cycles(new)) for new, (old, n) in pairs.items())

    n_const = {op: counts.get(f"{op}_const", 0) for op in ("fmin", "fmax")}
    const_saved = saving({f"{op}_const": (op, n) for op, n in n_const.items()})
    floor_saved = saving({"floor_bounded": ("floor", counts.get("floor_bounded", 0))})
    n_pairs = counts.get("sincos", 0)
    sincos_saved = n_pairs * (cost.instruction_cycles("sin") + cost.instruction_cycles("cos")
                              - cost.instruction_cycles("sincos"))
    total = cost.estimate(raw)["cycles_per_step"] - cost.estimate(fused)["cycles_per_step"]
    n_minmax = raw_counts.get("fmin", 0) + raw_counts.get("fmax", 0)
    return (f"if_else(c, a, b): {counts.get('select', 0)} of CasADi's {if_else_patterns(raw)} "
            f"(not + 2 if_else_zero + add) fused into one select each, "
            f"{total - const_saved - floor_saved - sincos_saved} cycles fewer; if_else_zero sums left: "
            f"{if_else_patterns(fused)} (a part read elsewhere, or two different conditions)\n"
            f"fmin / fmax of a constant that is not NaN: {sum(n_const.values())} of {n_minmax} without the NaN "
            f"test, {const_saved} cycles fewer\n"
            f"floor of a value clipped into [0, 2^22]: {counts.get('floor_bounded', 0)} inline, {floor_saved} "
            f"cycles fewer\n"
            f"sin and cos of one angle: {n_pairs} pairs as one sincos call each, {sincos_saved} cycles fewer\n"
            f"all rewrites: {len(raw.instrs)} -> {len(fused.instrs)} instructions, {total} cycles fewer")


def scaling_grid(cfg) -> tuple[list[int], list[int]]:
    """The obstacle-slot and critical-point counts of the scaling table: 1, 2 and the config's own.

    Each once: a config of 1 or 2 slots (or 1 point per link) printed the same row twice.
    """
    return sorted({1, 2, cfg.max_obstacles}), sorted({1, cfg.critical_points_per_link})


def headline(prog: Program, dt_s: float) -> str:
    """The report's first line: size, estimated cycles, and their share of the config's period ``dt_s``."""
    est = cost.estimate(prog, dt_s)
    return (f"{len(prog.instrs)} instructions, {est['cycles_per_step']} estimated C28x cycles per step "
            f"({est['fraction_of_period'] * 100:.2f} % of {dt_s * 1000:g} ms at 150 MHz)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=None, help="controller TOML file (default: the shipped planar7.toml)")
    args = ap.parse_args(argv)
    try:
        cfg = load_controller(args.config)
    except ConfigError as exc:
        ap.error(f"--config: {exc}")
    law = build_paper_law(cfg)
    prog = Program.from_function(law.function)
    est = cost.estimate(prog, cfg.dt_s)
    total = est["cycles_per_step"]
    print(headline(prog, cfg.dt_s))
    print("\nby operation (count x cycles each):")
    for op, v in list(est["by_op"].items())[:12]:
        print(f"  {op:14s} {v['count']:6d} x {v['cycles_each']:4d} = {v['cycles']:7d}  ({v['cycles'] / total * 100:4.1f} %)")
    print("\nby primitive:", ", ".join(f"{p} {v['cycles']}" for p, v in est["by_primitive"].items()))
    print("\n" + fusion_line(law, prog))
    print("\nablation (cycles the part costs):")
    for label, patch in ablations(cfg):
        with contextlib.ExitStack() as st:
            st.enter_context(patch())
            try:
                c, _ = cycles(cfg)
            except Exception as exc:  # a stand-in the law does not accept
                print(f"  {label}: n/a ({exc})")
                continue
        print(f"  {total - c:7d}  ({(total - c) / total * 100:4.1f} %)  {label}")
    print("\nscaling (cycles):")
    slots, points = scaling_grid(cfg)
    for w in slots:
        row = []
        for p in points:
            sub = cfg.with_overrides(max_obstacles=w, critical_points_per_link=p,
                                     arm_gains=tuple(cfg.arm_gains[:1]) * w)
            row.append(f"P={p}: {cycles(sub)[0]}")
        print(f"  W={w} obstacle slots: " + ", ".join(row))
    return 0


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
