"""Closed-loop run of a core against the ideal plant (commanded angles are reached each step)."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from tqdm import tqdm

from ..config.controller import ControllerConfig
from ..config.scenario import Scenario
from ..core import Core
from ..interrupts import check_interrupt
from ..law.step import Law
from ..progress import redraw_interval
from .inputs import pack_inputs
from .metrics import ATT_TOL_RAD, POS_TOL_MM, compute_metrics, pose_errors
from .record import Recorder
from .world import World


@dataclass
class RunResult:
    recorder: Recorder
    metrics: dict[str, Any]
    wall_s: float


def arm_gains_for(cfg: ControllerConfig, scenario: Scenario) -> np.ndarray:
    """Scenario gains (padded with the config's for unused slots) or the config's."""
    gains = np.array(cfg.arm_gains, dtype=float)
    if scenario.arm_gains is not None:
        k = min(len(scenario.arm_gains), len(gains))
        gains[:k] = scenario.arm_gains[:k]
    return gains


def _known(v: float) -> float | None:
    """``v``, or None when it is NaN (an error a non-finite input left unknown: JSON has no NaN)."""
    return None if np.isnan(v) else v


def tracking_metrics(rec: Recorder, scenario: Scenario) -> dict[str, Any]:
    """For scenarios whose object stops: how well the EE follows it.

    ``max_position_error_after_stop_mm``: the largest error from 3 s after the stop to
    the end; ``tracked`` when it stays below the scenario's ``tracking_bound_mm``
    (default: the 4 mm convergence tolerance). ``max_tracking_error_while_moving_mm``:
    the largest error while the object moves and after the EE first reached it (the
    initial approach is convergence, not tracking); None if it never did before the stop.
    """
    if scenario.object_stops_at_s is None:
        return {}
    t = np.asarray(rec.t)
    err, pos, _ = pose_errors(rec)  # NaN where a non-finite input left the error unknown
    bound = scenario.tracking_bound_mm if scenario.tracking_bound_mm is not None else POS_TOL_MM
    after = t >= scenario.object_stops_at_s + 3.0
    worst = _known(float(np.max(pos[after]))) if np.any(after) else None
    obj = np.asarray(rec.object_pose)
    moved = np.flatnonzero(np.any(obj != obj[0], axis=1)) if len(obj) else np.array([], dtype=int)
    reached = np.flatnonzero((pos < POS_TOL_MM) & (np.abs(err[:, 2]) < ATT_TOL_RAD))
    while_moving = None
    if len(moved) and len(reached):
        start = t[max(int(moved[0]), int(reached[0]))]
        window = (t >= start) & (t < scenario.object_stops_at_s)
        while_moving = _known(float(np.max(pos[window]))) if np.any(window) else None
    return {
        "object_stops_at_s": scenario.object_stops_at_s,
        "tracking_bound_mm": bound,
        "max_position_error_after_stop_mm": worst,
        "tracked": worst is not None and worst < bound,
        "max_tracking_error_while_moving_mm": while_moving,
    }


#: a supervisor's say over each step's joint command: (step, joints, the law's state before the step, object
#: pose, object velocity, obstacles, arm gains, the law's command) -> the command sent (``plan.supervisor``)
Steer = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list, np.ndarray, np.ndarray], np.ndarray]


def simulate(law: Law, core: Core, scenario: Scenario, progress: bool = True, steer: Steer | None = None) -> RunResult:
    """Run ``scenario`` in closed loop with ``core`` and an ideal plant; ``steer`` (if given) decides each
    step's joint command from the law's, and the recorder keeps the command sent."""
    cfg = law.cfg
    if len(scenario.theta0_rad) != cfg.n_joints:
        raise ValueError(
            f"{scenario.source}: theta0_deg has {len(scenario.theta0_rad)} values but the robot has {cfg.n_joints} joints"
        )
    if len(scenario.obstacles) > cfg.max_obstacles:
        raise ValueError(
            f"{scenario.source}: {len(scenario.obstacles)} obstacles but the controller has "
            f"{cfg.max_obstacles} slots (control.max_obstacles)"
        )
    dt = cfg.dt_s
    steps = int(round(scenario.duration_s / dt))
    world = World(scenario, dt)
    gains = arm_gains_for(cfg, scenario)
    theta = np.array(scenario.theta0_rad, dtype=core.dtype)
    state = np.zeros(law.state.size, dtype=core.dtype)
    rec = Recorder(law)
    t0 = time.perf_counter()
    bar = tqdm(total=steps, desc=f"{scenario.name} [{core.name}]", unit="step", delay=1.0,
               disable=not progress, leave=False, mininterval=redraw_interval())
    for p in range(steps):
        t = p * dt
        obj, obj_vel, obs = world.at_step(p)  # = object_pose(t), object_velocity(t), obstacles(t)
        u = pack_inputs(law.inputs, theta, obj, obj_vel, obs, gains, dtype=core.dtype)
        before = state.copy() if steer is not None else state  # (a core may write its state in place)
        out, state = core.step(u, state)
        check_interrupt()  # a Ctrl-C that CasADi's call swallowed (lce_ctrl/interrupts.py)
        cmd = out[law.outputs.slice("theta_cmd")].astype(core.dtype)
        if steer is not None:
            cmd = np.asarray(steer(p, theta, before, np.asarray(obj, float), np.asarray(obj_vel, float), obs, gains,
                                   cmd), dtype=core.dtype)
            out = out.copy()
            out[law.outputs.slice("theta_cmd")] = cmd  # the recorder's command is the one sent
        rec.add(t, theta, out, obj, [(o.pos, o.radius) for o in obs])
        theta = cmd
        bar.update(1)
    bar.close()
    wall = time.perf_counter() - t0
    metrics = compute_metrics(rec, scenario.name, dt)
    metrics.update(tracking_metrics(rec, scenario))
    return RunResult(rec, metrics, wall)


def fmt_metric(v: Any) -> str:
    """A metric for reports and the command line: floats to 4 significant digits, lists element-wise."""
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt_metric(x) for x in v) + "]"
    return str(v)


def write_run_folder(result: RunResult, out: Path, scenario: Scenario, extra: dict[str, Any],
                     metrics_json: bool = True, plots: bool = True, routed: np.ndarray | None = None) -> None:
    """metrics.json (unless the caller writes its own: ``metrics_json=False``), states.csv, plots (unless
    ``plots=False``; ``routed``: the steps a route supervisor drove, shaded in errors.png), report.md."""
    from .plots import write_plots

    out.mkdir(parents=True, exist_ok=True)
    metrics = dict(result.metrics)
    metrics.update(extra)
    result.recorder.write_csv(out / "states.csv")
    title = f"{scenario.name} ({scenario.paper})" if scenario.paper else scenario.name
    drawn = write_plots(result.recorder, out, title, routed) if plots else []
    if metrics_json:
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    from .summary import run_verdict

    lines = [f"# Run: {scenario.name}", "", scenario.description, "", f"**{run_verdict(metrics)}**", "",
             "| metric | value |", "|---|---|"]
    for k in sorted(metrics):
        lines.append(f"| {k} | {fmt_metric(metrics[k])} |")
    lines += [""] + [f"![{p}]({p})" for p in drawn]
    (out / "report.md").write_text("\n".join(lines) + "\n")
