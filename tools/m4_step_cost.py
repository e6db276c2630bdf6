#!/usr/bin/env python3
"""The generated step's cost on an emulated Cortex-M4F: measured per input, and bounded for all.

    python tools/m4_step_cost.py [--dir firmware/generated] [--levels O2 Os ...] [--random N]

For each optimisation level, builds firmware/qemu/m4_cost_main.c with the core
(arm-none-eabi-gcc, the firmware's strict flags), runs it under qemu-system-arm
with -icount (a fixed virtual time per instruction, read through SysTick) and
prints the instructions one lce_core_step executed: least, median and most over
the vectors, and their spread; then the longest path through gcc's code of the
step (lce_ctrl/firmware/m4_paths.py: the code has no loop, so no input can
make it execute more). ``--random N`` measures N random vectors (a tenth with
magnitudes 1e-30 .. 1e30) and every edge case (NaN, inf, denormals, singular
arms, obstacles at the EE) of the default law's core instead of the folder's
shipped self-test vectors, and names the cheapest and dearest.
Exit 0; 1 when the step's code has a loop or a jump the analysis cannot follow
(no bound for every input); 2 when a tool is missing or the folder is not an
lce-codegen output.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.firmware.m4_cost import (M4StepCost, NoFixedCost, measure_many_vectors_cost_on_m4,  # noqa: E402
                                       measure_step_cost_on_m4)
from lce_ctrl.firmware.qemu_m4 import M4RunError, M4ToolMissing  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402

#: --random's cap: the vectors' tables must fit the emulated board's 4 MB of code memory
MAX_RANDOM = 1000


def describe(r: M4StepCost, what: str) -> list[str]:
    """The report's lines for one measurement."""
    lines = [f"Cortex-M4F {r.opt}, {what} ({len(r.instructions)} vectors): {r.least:,} .. {r.most:,} instructions "
             f"per step (median {r.median:,.0f}; spread {100 * r.spread:.1f} %)",
             f"  longest path through the step's code: {r.longest_path:,} instructions (no loop in lce_core_step "
             "or the math it calls: no input makes it execute more)"]
    if not all(label.startswith("vector ") for label in r.labels):
        lines.append(f"  cheapest: {r.label_of(r.least)}; dearest: {r.label_of(r.most)}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_dir = pathlib.Path(__file__).resolve().parents[1] / "firmware" / "generated"
    ap.add_argument("--dir", default=str(default_dir),
                    help="an lce-codegen output folder (default: firmware/generated)")
    ap.add_argument("--levels", nargs="+", default=["O2", "Os"], choices=["O0", "O1", "O2", "O3", "Os"],
                    help="optimisation levels to build with (default: O2 Os)")
    ap.add_argument("--random", type=int, default=0, metavar="N",
                    help="measure N random vectors and every edge case of the default law instead (e.g. 300)")
    args = ap.parse_args(argv)
    if not args.dir.strip():
        ap.error("--dir '': an empty path (an unset variable?); give an lce-codegen output folder")
    if not 0 <= args.random <= MAX_RANDOM:
        ap.error(f"--random must be 0 .. {MAX_RANDOM} (got {args.random})")
    if args.random and pathlib.Path(args.dir).resolve() != default_dir:
        ap.error("--random measures the default law's core: leave out --dir")
    law = None
    if args.random:
        from lce_ctrl.config import load_controller
        from lce_ctrl.law.default import build_paper_law

        law = build_paper_law(load_controller())
    manifest = pathlib.Path(args.dir) / "lce_core_manifest.json"
    for level in args.levels:
        try:
            if law is not None:
                r = measure_many_vectors_cost_on_m4(law, args.random, opt=f"-{level}")
                what = f"{args.random} random vectors and every edge case"
            else:
                r = measure_step_cost_on_m4(args.dir, opt=f"-{level}")
                what = f"the self-test vectors of {args.dir}"
        except NoFixedCost as exc:
            print(f"m4_step_cost: {exc}", file=sys.stderr)
            return 1
        except (M4ToolMissing, M4RunError) as exc:
            print(f"m4_step_cost: {exc}", file=sys.stderr)
            return 2
        print("\n".join(describe(r, what)), flush=True)
    if law is None and manifest.is_file():
        cycles = json.loads(manifest.read_text()).get("cycles", {}).get("cycles_per_step")
        if cycles is not None:
            print(f"(the manifest's C28x estimate of the same step: {cycles:,} cycles, tools/cycle_report.py)")
    return 0


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C / SIGTERM (during a QEMU run too): one line and 130; | head: quiet 141
