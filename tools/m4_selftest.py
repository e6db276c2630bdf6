#!/usr/bin/env python3
"""The generated core's self-test on an emulated Cortex-M4F (QEMU mps2-an386).

    python tools/m4_selftest.py [--dir firmware/generated] [--levels O2 Os ...] [--round-toward-zero]
                                [--fuzz STREAMS [--seed N]] [--app [--app-seconds S] [--app-faults P ...]]

Builds lce_core_selftest() with arm-none-eabi-gcc (-mcpu=cortex-m4 -mfpu=fpv4-sp-d16
-mfloat-abi=hard, the firmware's strict flags) and runs it under qemu-system-arm:
one line per optimisation level with the self-test's verdict (vectors whose bits
differ from the host's float32 reference). Exit 0 when every level passes, 1 when
one fails, 2 when a tool is missing or the folder is not an lce-codegen output.
``--round-toward-zero`` sets the FPU to round toward zero first (what a C28x whose
start-up code leaves RND32 clear does): the self-test (and ``--app``) must then fail.
``--fuzz STREAMS`` also runs the firmware's parser fuzz (firmware/host/fw_fuzz.c)
on the M4F and in the host library and compares their 13 counters: the CAN,
Modbus and vision codecs must take the same octets the same way on both.
``--app`` records the firmware's inputs during ``lce-bench run fig12 --core firmware``
(S seconds, fault-free and under ``all`` by default), plays them through the whole
application layer (firmware/src + the host HAL) on the M4F (firmware/qemu/m4_app_main.c)
and in the host library, and compares their digests (CRC-32 over every task's flags,
RS485 octets and core input/output words; counts; decoder statistics). It runs the
core the bench generates from the default law, not the one in --dir.
Use it on a folder written by ``lce-codegen --out DIR`` before flashing a board.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.firmware.qemu_m4 import (FPSCR_ROUND_TOWARD_ZERO, M4RunError, M4ToolMissing,  # noqa: E402
                                       run_fuzz_on_m4, run_selftest_on_m4)
from lce_ctrl.interrupts import run_tool  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", default=str(pathlib.Path(__file__).resolve().parents[1] / "firmware" / "generated"),
                    help="an lce-codegen output folder (default: firmware/generated)")
    ap.add_argument("--levels", nargs="+", default=["O2", "Os"], choices=["O0", "O1", "O2", "O3", "Os"],
                    help="optimisation levels to build with (default: O2 Os)")
    ap.add_argument("--round-toward-zero", action="store_true", help="set FPSCR RMode = RZ before the self-test")
    ap.add_argument("--fuzz", type=int, default=0, metavar="STREAMS",
                    help="also compare the parser fuzz's counters on the M4F and the host (e.g. 20000)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the fuzz streams (default 1)")
    ap.add_argument("--app", action="store_true",
                    help="also play a bench run's firmware inputs through fw_app on the M4F and the host")
    ap.add_argument("--app-seconds", type=float, default=3.0, metavar="S",
                    help="length of the recorded fig12 runs (default 3 s = 150 ticks)")
    ap.add_argument("--app-faults", nargs="+", default=["none", "all"], metavar="PROFILE",
                    help="fault profiles of the recorded runs (default: none all; 'all' with its outages "
                         "moved into the first 3 s)")
    args = ap.parse_args(argv)
    for flag, value in (("--fuzz", args.fuzz), ("--seed", args.seed)):
        if not 0 <= value < 2 ** 32:
            ap.error(f"{flag} must be 0 .. 4294967295 (got {value})")
    if not 0.1 <= args.app_seconds <= 60.0:
        ap.error(f"--app-seconds must be 0.1 .. 60 (got {args.app_seconds:g})")
    from lce_ctrl.bench.faults import load_profile
    from lce_ctrl.config.errors import ConfigError

    for name in args.app_faults:
        try:
            load_profile(name)
        except ConfigError as exc:
            ap.error(f"--app-faults: {exc}")
    fpscr = FPSCR_ROUND_TOWARD_ZERO if args.round_toward_zero else 0
    ok = True
    for opt in (f"-{level}" for level in args.levels):
        try:
            r = run_selftest_on_m4(args.dir, opt=opt, fpscr_set=fpscr)
        except (M4ToolMissing, M4RunError) as exc:
            print(f"m4_selftest: {exc}", file=sys.stderr)
            return 2
        verdict = "same bits as the host" if r.failed == 0 else "DIFFERENT BITS"
        print(f"Cortex-M4F {opt}: {r.vectors} vectors, {r.failed} failed, worst {r.worst_ulp} ULP "
              f"(vector {r.worst_vector}, word {r.worst_word}): {verdict}")
        ok = ok and r.failed == 0
    if args.fuzz:
        from lce_ctrl.core.cbuild import CoreBuildError
        from lce_ctrl.firmware import FirmwareLib

        try:
            m4 = run_fuzz_on_m4(args.fuzz, args.seed)
            host = FirmwareLib().fuzz(args.fuzz, seed=args.seed)
        except (M4ToolMissing, M4RunError, CoreBuildError) as exc:
            print(f"m4_selftest: {exc}", file=sys.stderr)
            return 2
        differ = [k for k in m4 if m4[k] != host[k]]
        print(f"parser fuzz, {args.fuzz} streams (seed {args.seed}): "
              + ("the same 13 counters on the M4F and the host" if not differ else
                 "DIFFERENT COUNTERS: " + ", ".join(f"{k} M4F {m4[k]} host {host[k]}" for k in differ)))
        bad = m4["vision_violations"] + m4["modbus_violations"] + m4["can_violations"] + m4["resync_lost"]
        if bad:
            print(f"parser fuzz on the M4F: {bad} violations or lost packets ({m4})")
        ok = ok and not differ and not bad
    if args.app:
        code = _app(args.app_faults, args.app_seconds, [f"-{level}" for level in args.levels], fpscr)
        if code == 2:
            return 2
        ok = ok and code == 0
    return 0 if ok else 1


def _differing(m4, host, bench) -> str:  # type: ignore[no-untyped-def]
    """The digest fields (task traces aside) that differ: M4F, host replay, bench run."""
    names = [f.name for f in dataclasses.fields(m4) if f.compare]
    return "; ".join(f"{n} M4F {getattr(m4, n)} host {getattr(host, n)} bench {getattr(bench, n)}" for n in names
                     if len({repr(getattr(x, n)) for x in (m4, host, bench)}) > 1)


def _app(profiles: list[str], seconds: float, opts: list[str], fpscr: int) -> int:
    """The application-layer comparison: 0 when every digest is equal, 1 when one differs, 2 on errors.

    ``fpscr``: FPSCR bits the M4F sets first (--round-toward-zero); the host stays round to nearest."""
    from lce_ctrl.config.errors import ConfigError
    from lce_ctrl.core.cbuild import CoreBuildError
    from lce_ctrl.firmware.app_replay import record_bench_run, replay_on_host, run_apps_on_m4, task_differences

    try:
        recs = [record_bench_run("fig12", None if p == "none" else p, duration_s=seconds) for p in profiles]
        host = [replay_on_host(r) for r in recs]
        played = [r.with_fpscr_set(fpscr, "round toward zero") if fpscr else r for r in recs]
        m4 = {opt: run_apps_on_m4(played, opt=opt) for opt in opts}
    except (M4ToolMissing, M4RunError, CoreBuildError, ConfigError) as exc:
        print(f"m4_selftest: {exc}", file=sys.stderr)
        return 2
    ok = True
    for k, (rec, h) in enumerate(zip(recs, host)):
        for opt in opts:
            d = m4[opt][k]
            same = d == h and h == rec.digest
            print(f"application, {rec.label}, Cortex-M4F {opt}: {d.ran} core steps, {d.holds} holds, "
                  f"{d.tx_octets} RS485 octets, crc32 {d.crc32:08x}: "
                  + ("the same digest on the M4F and the host" if same else
                     "DIFFERENT DIGEST: " + _differing(d, h, rec.digest)))
            if not same:  # where do they part? once more with a line per task
                try:
                    traced = run_apps_on_m4([dataclasses.replace(played[k], trace=True)], opt=opt)[0]
                    print(f"  tasks that differ from the host replay: {task_differences(traced, h)}")
                except (M4RunError, ValueError) as exc:
                    print(f"  (no per-task trace: {exc})")
            ok = ok and same
    return 0 if ok else 1


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C / SIGTERM (during a QEMU run too): one line and 130; | head: quiet 141
