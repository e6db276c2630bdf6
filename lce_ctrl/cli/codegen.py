"""``lce-codegen``: export the control step of a config as float32 C99.

    lce-codegen --config lce_ctrl/data/planar7.toml --out firmware/generated

writes lce_core.c, lce_core.h, lce_math.c, lce_math.h, lce_core_selftest.c,
lce_core_selftest.h (reference vectors and a check to run on the board) and
lce_core_manifest.json.
A bad config, a law that cannot be exported or an output file of one of these
names that lce-codegen did not write (no generator marker) prints one line and
exits with status 2; other files in the output folder are left alone.

The summary line gives the step's estimated C28x cycles and static memory
against the target's budgets (2% of the control period: 60,000 cycles at 20 ms;
8 KB; ``lce_ctrl/codegen/budget.py``). A
step over budget is still written, with a warning; ``--fail-over-budget`` makes
it an error (status 2, nothing written), for scripts and CI.

``--verify-m4`` then runs the written folder's self-test on QEMU's emulated
Cortex-M4F (``lce_ctrl/firmware/qemu_m4.py``; needs arm-none-eabi-gcc and
qemu-system-arm) and checks that gcc's code of the step has no loop
(``lce_ctrl/firmware/m4_cost.py``): status 1 when a vector gives other bits than
the host's reference or the step has a loop (or a jump the analysis cannot
follow), 2 when the tools are missing.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..codegen import CodegenError, generate, write_files
from ..codegen.budget import budget_items, over_budget_message
from ..config import ConfigError, load_controller
from ..config.fit import controller_warnings
from ..interrupts import check_interrupt, interrupts_raise, is_mangled_interrupt
from .outdir import refuse_unusable_path


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="lce-codegen", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=None, help="controller TOML (default: the shipped planar7.toml)")
    ap.add_argument("--out", required=True, help="output folder (created if missing)")
    ap.add_argument("--quiet", action="store_true", help="print nothing on success")
    ap.add_argument("--fail-over-budget", action="store_true",
                    help="exit with status 2 and write nothing when the step exceeds the target's cycle or memory budget")
    ap.add_argument("--verify-m4", action="store_true",
                    help="after writing, run the self-test on QEMU's emulated Cortex-M4F and check that the step's "
                         "code has no loop (status 1 on other bits or a loop)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point; output into a closed pipe (``lce-codegen ... | head -0``) stops quietly with 141."""
    try:
        # SIGTERM as Ctrl-C (it killed the command outright, leaving --verify-m4's build folder in $TMPDIR and
        # its compiler running, or the .NAME.tmpPID files in --out); a Ctrl-C CasADi swallows while building
        # is raised before the write
        with interrupts_raise():
            status = _main(argv)
        sys.stdout.flush()  # inside the try: a closed pipe shows here, not in the interpreter's last flush
        return status
    except BrokenPipeError:  # (the files are written by then: only the summary line is lost)
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):  # a stdout without a file descriptor (called in-process)
            pass
        return 141
    except (KeyboardInterrupt, SystemError) as exc:  # anywhere, --verify-m4's QEMU run too (write_files
        # replaces the files at once); a SystemError only when it is an interrupt CasADi mangled
        if not isinstance(exc, KeyboardInterrupt) and not is_mangled_interrupt(exc):
            raise
        print("lce-codegen: interrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        refuse_unusable_path(args.out, "--out", "the output folder")  # Path("") is the current folder
        from ..law.default import build_paper_law

        cfg = load_controller(args.config)  # a non-UTF-8 file is a ConfigError (config/schema.py)
        law = build_paper_law(cfg)
        gen = generate(law)
        over = over_budget_message(gen.manifest)
        if over is not None and args.fail_over_budget:
            raise CodegenError(f"{cfg.source}: {over} (nothing written: --fail-over-budget)")
        out = Path(args.out)
        check_interrupt()
        written = write_files(out, gen.files)
    except (ConfigError, CodegenError) as exc:
        print(f"lce-codegen: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"lce-codegen: error: {exc}", file=sys.stderr)
        return 2
    if over is not None:
        print(f"lce-codegen: warning: {cfg.source}: {over}", file=sys.stderr)
    from ..protocols.can_feedback import MAX_JOINTS

    if cfg.n_joints > MAX_JOINTS:  # (only make -C firmware said so, with an #error for each file it compiled)
        print(f"lce-codegen: warning: {cfg.source}: {cfg.n_joints} joints: firmware/ and the bench carry at most "
              f"{MAX_JOINTS} (the CAN feedback and the Modbus command), so this core builds only into firmware of "
              "your own; in lce-bench it runs with --link direct and --core c, ref32 or casadi64", file=sys.stderr)
    for line in controller_warnings(cfg):
        print(f"lce-codegen: warning: {line}", file=sys.stderr)
    if not args.quiet:
        m = gen.manifest
        kept = len(gen.files) - len(written)
        print(f"lce-codegen: {out}: {len(written)} of {len(gen.files)} files written"
              + (f", {kept} unchanged " if kept else " ")
              + f"({m['sizes']['instructions']} instructions; "
              + "; ".join(item.describe() for item in budget_items(m)) + ")")
    return verify_on_m4(out, quiet=args.quiet) if args.verify_m4 else 0


def verify_on_m4(out: Path, quiet: bool = False) -> int:
    """The folder's self-test on the emulated Cortex-M4F: 0 same bits, 1 other bits, 2 it could not run."""
    from ..firmware.qemu_m4 import M4RunError, M4ToolMissing, run_selftest_on_m4

    try:
        r = run_selftest_on_m4(out)
    except (M4ToolMissing, M4RunError) as exc:
        print(f"lce-codegen: error: --verify-m4: {exc}", file=sys.stderr)
        return 2
    if r.failed:
        print(f"lce-codegen: --verify-m4: {r.failed} of {r.vectors} self-test vectors give other bits on the "
              f"Cortex-M4F (worst {r.worst_ulp} ULP, vector {r.worst_vector}, word {r.worst_word})", file=sys.stderr)
        return 1
    if not quiet:
        print(f"lce-codegen: --verify-m4: the Cortex-M4F computes the host's bits ({r.vectors} vectors, 0 ULP)")
    return verify_fixed_cost_on_m4(out, quiet)


def verify_fixed_cost_on_m4(out: Path, quiet: bool = False) -> int:
    """The folder's step on the emulated Cortex-M4F has a bound for every input: 0 (printed), 1 it has a loop or a
    jump the analysis cannot follow, 2 it could not run."""
    from ..firmware import m4_cost
    from ..firmware.qemu_m4 import M4RunError, M4ToolMissing

    try:
        c = m4_cost.measure_step_cost_on_m4(out)
    except m4_cost.NoFixedCost as exc:
        print(f"lce-codegen: --verify-m4: {exc}", file=sys.stderr)
        return 1
    except (M4ToolMissing, M4RunError) as exc:
        print(f"lce-codegen: error: --verify-m4: {exc}", file=sys.stderr)
        return 2
    if not quiet:
        print(f"lce-codegen: --verify-m4: a fixed cost: no loop in the step's code, at most {c.longest_path:,} "
              f"Cortex-M4F instructions per step at {c.opt} ({c.least:,} .. {c.most:,} measured on the "
              f"{len(c.instructions)} vectors; tools/m4_step_cost.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
