#!/usr/bin/env python3
"""Do the controllers' own runs hide contacts between the 20 ms steps? A measurement, not a metric.

    python tools/continuous_check.py [--seeds 200] [--seed 0] [--others-seeds N] [--fine 256]
                                     [--methods lce,apf,lrcm,cosine,none] [--no-scenarios]
                                     [--workers 2] [--json FILE]

The suite counts a collision only at the control steps (``sim.record.Recorder`` with
``sim.geometry.arm_clearance``, ``sim.metrics``). This tool runs every method as the suite does
(``random_suite._init_worker`` builds the laws and casadi64 cores, ``random_scene`` draws scene i of
base seed S, ``sim.runner.simulate`` runs it; the joint trajectory is ``run.recorder.theta``, the
angles at the 500 steps) and on the six shipped scenarios (``load_scenario``), then:

1. ``feasibility_probe.continuous_gaps`` (imported, unchanged): joints linear between steps, a
   Lipschitz bound on the clearance (sum_j w_j |dq_j| + obstacle speed * dt) proves each step
   interval clear in continuous time or reports it as *unproven*;
2. every unproven interval is sampled finely (``--fine`` sub-steps, joints linear, every obstacle
   at its true position ``trajectory.at_many``). A *between-step contact* is an interval whose two
   step samples are clear (>= 0 mm for every obstacle, so the suite sees nothing there) but some
   sub-step sample is < 0 mm. An unproven interval with neither is *unresolved*: its true minimum
   is >= the sampled minimum - L / (2 fine), reported as ``worst_lower_bound_mm``.

A scene the suite counts as a success (converged, no collision step) with a between-step contact
would become a failure under a continuous-time definition.

Results (base seed 0, ``--fine 256``, 2 workers on the shared 2-core machine, Dec 2026):

                 suite scenes (of 200)                                 step intervals
    method  success  >= 1 collision step  >= 1 unproven  hidden contact  unproven  hidden  unresolved
    lce       168            19                19              0           381       0        0
    apf       154            27                27              0           606       0        2
    lrcm      158            24                24              0           757       0        1
    cosine    167            20                20              0           332       0        3
    none      157            20                20         1 (scene 109)    311       1        0

    (all five methods on all 200 scenes + the six scenarios: 915 s wall with 2 workers, on a machine
    loaded by other test runs; ``--others-seeds 50`` does about 40 % of that work)

No: the runs hide no contact that matters. In every scene without a collision step, every one of
the 499 intervals of every method is PROVEN clear in continuous time (the bound, not sampling),
so no success becomes a failure, and the success rates stay (LCE 84.0 %). The unproven intervals
all lie in the scenes that already fail by a collision step, almost all of them next to one (an
end sample inside the obstacle). Between clear steps, only one real contact was sampled: the
``none`` baseline in scene 109 (a failure with 34 collision steps, not converged) at step 338,
0.012 mm deep. The 6 unresolved intervals (no sample inside, not proven at 256 sub-steps) are
grazes in failing scenes: their true minimum is >= -0.14 mm (apf 85, -0.135; lrcm 155, -0.084;
cosine 118, -0.046, and 4, -0.020; apf 23, -0.006). The six scenarios (fig8, fig9, fig9_onpath,
fig10, fig11, fig12): every interval of every method is proven clear (0 unproven).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import pathlib
import sys
import time
from typing import Any

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from feasibility_probe import continuous_gaps, obstacle_speed_bound  # noqa: E402

from lce_ctrl.compare import random_suite  # noqa: E402
from lce_ctrl.config import load_scenario  # noqa: E402
from lce_ctrl.config.controller import ControllerConfig  # noqa: E402
from lce_ctrl.config.scenario import Scenario  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402
from lce_ctrl.sim.runner import simulate  # noqa: E402

SCENARIOS = ("fig8", "fig9", "fig9_onpath", "fig10", "fig11", "fig12")
METHODS = random_suite.DEFAULT_METHODS


def arm_points(links: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Joint positions K x (s + 1) x 2 (base first) of K configurations (``geometry.joint_positions``, vectorised)."""
    phi = np.cumsum(np.atleast_2d(q), axis=1)
    st = np.stack([links * np.cos(phi), links * np.sin(phi)], axis=-1)
    return np.concatenate([np.zeros((len(phi), 1, 2)), np.cumsum(st, axis=1)], axis=1)


def clearance_many(pts: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Per row k: ``arm_clearance(pts[k], centres[k], radius)`` (segment distance minus radius)."""
    a, b = pts[:, :-1], pts[:, 1:]
    ab = b - a
    rel = centres[:, None, :] - a
    t = np.clip(np.einsum("kij,kij->ki", rel, ab) / np.maximum(np.einsum("kij,kij->ki", ab, ab), 1e-12), 0.0, 1.0)
    d = np.linalg.norm(rel - t[..., None] * ab, axis=2)
    return d.min(axis=1) - radius


def fine_interval(cfg: ControllerConfig, sc: Scenario, traj: np.ndarray, p: int, fine: int) -> dict[str, Any]:
    """Sample interval p -> p + 1 at ``fine`` sub-steps: the step samples' and the interior's minimum
    clearance (mm, over obstacles) and a lower bound on the true minimum (the Lipschitz bound)."""
    links = np.asarray(cfg.link_lengths_mm, float)
    s = np.arange(fine + 1) / fine
    dq = traj[p + 1] - traj[p]
    pts = arm_points(links, traj[p] + s[:, None] * dq)
    ts = (p + s) * cfg.dt_s
    w = np.cumsum(links[::-1])[::-1]
    ends, inner, lower = math.inf, math.inf, math.inf
    for o in sc.obstacles:
        f = clearance_many(pts, o.trajectory.at_many(ts)[:, :2], o.radius_mm)
        lip = float(np.dot(w, np.abs(dq))) + obstacle_speed_bound(o.trajectory) * cfg.dt_s
        ends = min(ends, float(f[0]), float(f[-1]))
        inner = min(inner, float(f[1:-1].min()))
        lower = min(lower, float(f.min()) - lip / (2 * fine))
    return {"step": p, "steps_min_mm": ends, "between_min_mm": inner, "lower_bound_mm": lower}


def check_run(cfg: ControllerConfig, sc: Scenario, traj: np.ndarray, metrics: dict[str, Any],
              fine: int) -> dict[str, Any]:
    """The continuous-time verdict on one run (``traj``: steps x joints, the recorded angles)."""
    gaps = continuous_gaps(cfg, sc, traj, max_refine=fine)
    rows = [fine_interval(cfg, sc, traj, p, fine) for p in gaps]
    hidden = [r for r in rows if r["steps_min_mm"] >= 0.0 and r["between_min_mm"] < 0.0]
    at_steps = [r for r in rows if r["steps_min_mm"] < 0.0]
    unresolved = [r for r in rows if r["steps_min_mm"] >= 0.0 and r["between_min_mm"] >= 0.0]
    success = bool(metrics["converged"]) and int(metrics["collisions"]) == 0
    return {"success": success, "converged": bool(metrics["converged"]), "collisions": int(metrics["collisions"]),
            "min_clearance_mm": metrics["min_clearance_mm"], "unproven": len(gaps),
            "hidden": len(hidden), "hidden_steps": [r["step"] for r in hidden][:20],
            "deepest_hidden_mm": max((-r["between_min_mm"] for r in hidden), default=0.0),
            "next_to_collision_steps": len(at_steps), "unresolved": len(unresolved),
            "worst_lower_bound_mm": min((r["lower_bound_mm"] for r in unresolved), default=None),
            "success_lost": success and bool(hidden)}


def run_scene(sc: Scenario, keys: tuple[str, ...], fine: int) -> dict[str, Any]:
    """Every method of ``keys`` on ``sc`` with the worker's laws and cores (``random_suite._WORKER``)."""
    w = random_suite._WORKER
    out = {}
    for k in keys:
        run = simulate(w["laws"][k], w["cores"][k], sc, progress=False)
        out[k] = check_run(w["cfg"], sc, np.asarray(run.recorder.theta, float), run.metrics, fine)
    return out


_FINE = [256]


def _init(config: str | None, keys: tuple[str, ...], fine: int) -> None:
    random_suite._init_pool_worker(config, keys)
    _FINE[0] = fine


def _job(job: tuple[str, int, int, tuple[str, ...]]) -> tuple[str, int, dict[str, Any]]:
    kind, seed, index, keys = job
    cfg = random_suite._WORKER["cfg"]
    if kind == "scenario":
        sc = load_scenario(SCENARIOS[index])
    else:
        sc = random_scene(seed, index, cfg)
    return kind, index, run_scene(sc, keys, _FINE[0])


def random_scene(seed: int, index: int, cfg: ControllerConfig) -> Scenario:
    """The suite's scene, drawn as ``random_suite._run_scene`` draws it."""
    return random_suite.random_scene(seed, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)


def table(results: dict[int, dict[str, Any]], keys: tuple[str, ...]) -> list[str]:
    """Per method: scenes, unproven, hidden contacts, deepest, successes lost (markdown-ish rows)."""
    lines = [f"{'method':8} {'scenes':>6} {'unproven>=1':>11} {'intervals':>9} {'hidden>=1':>9} {'intervals':>9} "
             f"{'deepest mm':>10} {'unresolved':>10} {'succ':>5} {'succ lost':>9}"]
    for k in keys:
        rows = [r[k] for r in results.values() if k in r]
        if not rows:
            continue
        lost = [i for i, r in results.items() if k in r and r[k]["success_lost"]]
        lines.append(f"{k:8} {len(rows):6d} {sum(r['unproven'] > 0 for r in rows):11d} "
                     f"{sum(r['unproven'] for r in rows):9d} {sum(r['hidden'] > 0 for r in rows):9d} "
                     f"{sum(r['hidden'] for r in rows):9d} {max(r['deepest_hidden_mm'] for r in rows):10.2f} "
                     f"{sum(r['unresolved'] for r in rows):10d} {sum(r['success'] for r in rows):5d} "
                     f"{len(lost):9d}" + (f"  {lost[:12]}" if lost else ""))
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200, help="suite scenes for LCE (and the others, see --others-seeds)")
    ap.add_argument("--seed", type=int, default=0, help="the suite's base seed")
    ap.add_argument("--others-seeds", type=int, default=None, help="suite scenes for the other methods (default: --seeds)")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated suite methods (default: all five)")
    ap.add_argument("--fine", type=int, default=256, help="sub-steps per interval (also the probe's max refinement)")
    ap.add_argument("--no-scenarios", action="store_true", help="skip the six shipped scenarios")
    ap.add_argument("--config", default=None, help="controller TOML (default: the shipped planar7.toml)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes, 1 or 2 (default 2)")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="also write every run's verdict to this file")
    a = ap.parse_args(argv)
    keys = tuple(a.methods.split(","))
    for k in keys:
        if k not in METHODS:
            ap.error(f"unknown method {k!r} (one of {', '.join(METHODS)})")
    if a.workers < 1 or a.workers > 2:
        ap.error("--workers: 1 or 2 (a shared 2-core machine)")
    if a.seeds < 0 or (a.others_seeds is not None and a.others_seeds < 0):
        ap.error("--seeds / --others-seeds: >= 0")
    if a.seed < 0:
        ap.error("--seed: >= 0 (numpy's seed sequence)")
    if a.fine < 4 or 4 ** round(math.log(a.fine, 4)) != a.fine:
        ap.error("--fine: a power of 4, >= 4 (continuous_gaps refines x4 from 4 up to it)")
    if a.json is not None:
        try:
            a.json.open("a").close()
        except OSError as exc:
            ap.error(f"--json {a.json}: cannot write ({exc.strerror})")
    others = a.seeds if a.others_seeds is None else min(a.others_seeds, a.seeds)
    jobs: list[tuple[str, int, int, tuple[str, ...]]] = []
    if not a.no_scenarios:
        jobs += [("scenario", 0, i, keys) for i in range(len(SCENARIOS))]
    for i in range(a.seeds):
        ks = keys if i < others else tuple(k for k in keys if k == "lce")
        if ks:
            jobs.append(("random", a.seed, i, ks))
    t0 = time.perf_counter()
    scen: dict[int, dict[str, Any]] = {}
    suite: dict[int, dict[str, Any]] = {}
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    with ctx.Pool(a.workers, initializer=_init, initargs=(a.config, keys, a.fine)) as pool:
        for n, (kind, index, res) in enumerate(pool.imap_unordered(_job, jobs, chunksize=1), 1):
            (scen if kind == "scenario" else suite)[index] = res
            if n % 20 == 0:
                print(f"  {n}/{len(jobs)} jobs, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    if scen:
        print("six scenarios:")
        for i in sorted(scen):
            cells = [f"{k} {r['unproven']}/{r['hidden']}" + (f" ({r['deepest_hidden_mm']:.1f} mm)" if r["hidden"] else "")
                     for k, r in scen[i].items()]
            print(f"  {SCENARIOS[i]:12} unproven/hidden: " + ", ".join(cells))
        print("\n".join("  " + line for line in table({i: scen[i] for i in scen}, keys)))
    print(f"random suite (base seed {a.seed}, LCE {a.seeds} scenes, others {others}):")
    print("\n".join("  " + line for line in table(dict(sorted(suite.items())), keys)))
    print(f"wall {wall:.0f} s, {a.workers} workers")
    if a.json:
        a.json.write_text(json.dumps({"seed": a.seed, "seeds": a.seeds, "others_seeds": others, "fine": a.fine,
                                      "wall_s": wall, "scenarios": {SCENARIOS[i]: scen[i] for i in sorted(scen)},
                                      "suite": {str(i): suite[i] for i in sorted(suite)}}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    run_tool(main)
