#!/usr/bin/env python3
"""Hold ticks of fault-free realtime runs over udp, without and with the late-feedback grace.

    .venv/bin/python tools/bench_late_feedback.py               # 3 pairs of 20 s fig12 runs
    .venv/bin/python tools/bench_late_feedback.py --pairs 1 --duration 5

With the emulators in their own processes on the wall clock, JointState frames can
arrive a few ms after the tick they are meant for (the processes share the CPU with the
spinning control loop); a tick that finds no frame at all then looks like a feedback
outage and holds.  ``run_bench`` lets such a tick wait up to ``LATE_FEEDBACK_GRACE_S``
for them (``Harness.wait_late_feedback``).  This runs grace 0 (the old behaviour) and the
default grace alternately, so both see the same machine load, and prints per run the
hold ticks, the ticks that waited, and the jitter (which includes the waits).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from lce_ctrl.bench.faults import load_profile
from lce_ctrl.bench.lateness import LATE_FEEDBACK_GRACE_S
from lce_ctrl.bench.run import BenchOptions, check_options, run_bench
from lce_ctrl.config import ConfigError
from lce_ctrl.interrupts import run_tool
from lce_ctrl.transports.can_bus import LinkError, resolve_link


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="fig12", help="a shipped scenario or a scenario TOML file (default fig12)")
    ap.add_argument("--pairs", type=int, default=3, help="pairs of runs, grace 0 and the default grace (default 3)")
    ap.add_argument("--duration", type=float, default=20.0, help="bench seconds per run")
    a = ap.parse_args()
    if a.pairs < 1:
        ap.error(f"--pairs must be 1 or more (got {a.pairs})")
    try:  # a bad --scenario or --duration before the first run (was a ConfigError traceback)
        check_options(BenchOptions(a.scenario, resolve_link("udp", env={}), "realtime", load_profile(None),
                                   out=Path("unused"), duration_s=a.duration))
    except (ConfigError, LinkError) as exc:
        ap.error(str(exc))
    totals: dict[float, list[int]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.pairs):
            for grace in (0.0, LATE_FEEDBACK_GRACE_S):
                m = run_bench(BenchOptions(a.scenario, resolve_link("udp", env={}), "realtime", load_profile(None),
                                           out=Path(tmp) / f"{i}-{grace}", duration_s=a.duration,
                                           late_feedback_grace_s=grace))
                b = m["bench"]
                lt, lf, ticks = b["loop_timing"], b["late_feedback"], b["loop_timing"]["ticks"]
                hold = b["watchdog"]["hold_steps"]
                t = totals.setdefault(grace, [0, 0])
                t[0] += hold
                t[1] += ticks
                print(f"run {i} grace {1e3 * grace:.0f} ms: hold {hold}/{ticks} ticks, waited {lf['waits']} "
                      f"(feedback came {lf['recovered']}, longest {lf['wait_ms_max']:.2f} ms), jitter p50 "
                      f"{lt['jitter_ms_p50']:.3f} p99 {lt['jitter_ms_p99']:.3f} max {lt['jitter_ms_max']:.3f} ms, "
                      f"deadline misses {lt['deadline_misses']}, scheduler {b['scheduler']}", flush=True)
    for grace, (hold, ticks) in totals.items():
        print(f"grace {1e3 * grace:.0f} ms: {hold} hold ticks of {ticks} ({100.0 * hold / max(ticks, 1):.2f} %)")
    return 0


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
