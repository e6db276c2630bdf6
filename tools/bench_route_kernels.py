"""How much the route planner's C kernels (``lce_ctrl/plan/kernels.py``) save, side by side.

    python tools/bench_route_kernels.py [--rounds 7] [--scenes 4,15,23,53,82]

Two measurements, each alternating the numpy definitions and the C kernels in one process
(``LCE_ROUTE_KERNELS=numpy`` switches them), medians over the rounds:

1. the clearance of a batch of configurations at their time steps (``Problem.clearance``: joint
   positions, then the nearest link to every obstacle), for the batch sizes the search asks for
   (its median is about 20 rows, its largest calls tens of thousands);
2. whole ``lce_route`` runs of randomized-suite scenes (the law, its rollouts and the route searches),
   with the supervisor's own search time; the runs are checked to give the same joint path both ways.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lce_ctrl.plan import kernels, route  # noqa: E402


def _mode(numpy_only: bool) -> None:
    if numpy_only:
        os.environ["LCE_ROUTE_KERNELS"] = "numpy"
    else:
        os.environ.pop("LCE_ROUTE_KERNELS", None)


def bench_batches(rounds: int) -> None:
    from lce_ctrl.config import load_controller

    cfg = load_controller()
    arm = route.Arm.from_config(cfg)
    rng = np.random.default_rng(0)
    table = rng.uniform(-600, 600, (2000, 4, 2))
    prob = route.Problem(arm, 500, 4, table, np.full(4, 25.0), 1.0, np.zeros(7), np.zeros(3), 0)
    print("Problem.clearance of a batch (7 joints, 4 obstacles), median of", rounds, "rounds:")
    print(f"  {'rows':>6} {'numpy':>10} {'C':>10} {'numpy / C':>10}")
    for k in (20, 2000, 32000):
        q = rng.uniform(-2.5, 2.5, (k, 7))
        idx = rng.integers(0, len(table), k)
        reps = max(1, 20000 // k)
        times: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(rounds):
            for numpy_only in (True, False):
                _mode(numpy_only)
                t0 = time.perf_counter()
                for _ in range(reps):
                    prob.clearance(q, idx)
                times[numpy_only].append((time.perf_counter() - t0) / reps)
        _mode(False)
        a, b = statistics.median(times[True]), statistics.median(times[False])
        print(f"  {k:>6} {1e6 * a:>8.1f} us {1e6 * b:>8.1f} us {a / b:>9.2f}x")


def bench_scenes(rounds: int, scenes: list[int]) -> None:
    from lce_ctrl.compare.methods import LCE_ROUTE, rollout_core_for
    from lce_ctrl.compare.random_suite import random_scene
    from lce_ctrl.config import load_controller
    from lce_ctrl.core import make_core

    cfg = load_controller()
    law = LCE_ROUTE.build(cfg)
    core, ahead = make_core("casadi64", law), rollout_core_for(law)
    print(f"\nlce_route runs of suite scenes (seed 0), median of {rounds} rounds:")
    print(f"  {'scene':>5} {'run numpy':>10} {'run C':>8} {'ratio':>6} {'search numpy':>13} {'search C':>9} {'ratio':>6}")
    totals = {True: [0.0, 0.0], False: [0.0, 0.0]}
    for i in scenes:
        sc = random_scene(0, i, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
        wall: dict[bool, list[float]] = {True: [], False: []}
        search: dict[bool, list[float]] = {True: [], False: []}
        paths = {}
        for _ in range(rounds):
            for numpy_only in (True, False):
                _mode(numpy_only)
                t0 = time.perf_counter()
                run = LCE_ROUTE.simulate(law, core, sc, (0, i), ahead)
                wall[numpy_only].append(time.perf_counter() - t0)
                search[numpy_only].append(run.metrics["supervisor"]["search_s"])
                paths[numpy_only] = np.asarray(run.recorder.theta)
        _mode(False)
        if not np.array_equal(paths[True], paths[False]):
            raise SystemExit(f"scene {i}: the joint paths differ between numpy and C (a defect)")
        w = {m: statistics.median(v) for m, v in wall.items()}
        s = {m: statistics.median(v) for m, v in search.items()}
        for m in (True, False):
            totals[m][0] += w[m]
            totals[m][1] += s[m]
        ratio = f"{s[True] / s[False]:5.2f}x" if s[False] > 0 else "    -"
        print(f"  {i:>5} {w[True]:>9.2f}s {w[False]:>7.2f}s {w[True] / w[False]:5.2f}x {s[True]:>12.2f}s "
              f"{s[False]:>8.2f}s {ratio}")
    (wn, sn), (wc, scc) = totals[True], totals[False]
    print(f"  {'all':>5} {wn:>9.2f}s {wc:>7.2f}s {wn / wc:5.2f}x {sn:>12.2f}s {scc:>8.2f}s "
          f"{(sn / scc if scc else float('nan')):5.2f}x   (same joint paths both ways)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5, help="rounds of each measurement (default 5)")
    ap.add_argument("--scenes", default="4,15,23,53,82", help="suite scenes (seed 0) to run (default 4,15,23,53,82)")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    try:
        scenes = [int(s) for s in args.scenes.split(",") if s.strip()]
    except ValueError:
        ap.error(f"--scenes: a comma list of scene indices, got {args.scenes!r}")
    if any(s < 0 for s in scenes):
        ap.error("--scenes: indices are 0 or more")
    if kernels.library() is None:
        print("the route kernels are not built here (no C compiler, or LCE_ROUTE_KERNELS=numpy): nothing to compare",
              file=sys.stderr)
        return 1
    bench_batches(args.rounds)
    if scenes:
        bench_scenes(args.rounds, scenes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
