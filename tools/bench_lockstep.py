#!/usr/bin/env python3
"""Benchmark the bench: lockstep speed (bench time / wall time) and realtime jitter.

    .venv/bin/python tools/bench_lockstep.py                 # fig12 lockstep on virtual
    .venv/bin/python tools/bench_lockstep.py --realtime 5    # plus a 5 s realtime run

Prints the loop wall time of a 20 s lockstep fig12 run (target <= 2 s) and the ratio;
with --realtime, the realtime run's period, jitter p50/p99 (target p99 < 2 ms) and
deadline misses.  Run folders go to a temporary directory.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lce_ctrl.bench.faults import load_profile  # noqa: E402
from lce_ctrl.bench.run import BenchOptions, run_bench  # noqa: E402
from lce_ctrl.codegen import CodegenError  # noqa: E402
from lce_ctrl.config import ConfigError  # noqa: E402
from lce_ctrl.core import CORE_NAMES  # noqa: E402
from lce_ctrl.core.cbuild import CoreBuildError  # noqa: E402
from lce_ctrl.transports.can_bus import LINKS, LinkError, resolve_link  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="fig12", help="a shipped scenario or a scenario TOML file (default fig12)")
    ap.add_argument("--link", default="virtual", choices=[name for name in LINKS if name != "direct"],
                    help="a bus link (the bench has no loop to time on direct; default virtual)")
    ap.add_argument("--core", default=None, choices=CORE_NAMES,
                    help="the core in the loop (default: c, casadi64 if c is unavailable)")
    ap.add_argument("--realtime", type=float, default=0.0, help="also run this many seconds on the wall clock")
    a = ap.parse_args(argv)
    if not 0.0 <= a.realtime <= 3600.0:  # NaN fails too
        ap.error(f"--realtime must be 0 .. 3600 s (got {a.realtime})")
    try:
        return _run(a)
    except (ConfigError, LinkError, CodegenError, CoreBuildError) as exc:
        print(f"bench_lockstep: error: {exc}", file=sys.stderr)
        return 2


def _run(a: argparse.Namespace) -> int:
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        m = run_bench(BenchOptions(a.scenario, resolve_link(a.link), "lockstep", load_profile(None),
                                   out=Path(tmp) / "lockstep", core=a.core))
        b = m["bench"]
        wall, bt = b["loop_wall_s"], b["bench_time_s"]
        print(f"lockstep {a.scenario} on {a.link} (core {b['core']}): {bt:.1f} s bench time in {wall:.3f} s wall, "
              f"ratio {bt / wall:.1f}x real time (target: wall <= 2 s) collisions={m.get('collisions')}")
        ok &= wall <= 2.0
        if a.realtime > 0:
            m = run_bench(BenchOptions(a.scenario, resolve_link(a.link), "realtime", load_profile(None),
                                       out=Path(tmp) / "realtime", core=a.core, duration_s=a.realtime))
            lt = m["bench"]["loop_timing"]
            print(f"realtime {a.realtime:.1f} s: period mean {lt['period_ms_mean']:.3f} ms, jitter p50 "
                  f"{lt['jitter_ms_p50']:.3f} ms p99 {lt['jitter_ms_p99']:.3f} ms max {lt['jitter_ms_max']:.3f} ms, "
                  f"compute p99 {lt['compute_ms_p99']:.3f} ms, deadline misses {lt['deadline_misses']} "
                  f"(target: p99 < 2 ms)")
            ok &= lt["jitter_ms_p99"] < 2.0
    return 0 if ok else 1


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
