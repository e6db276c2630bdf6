"""Does a scenario fit the robot and controller it is run with?

Scenario and controller are separate files, each valid on its own; this checks
the pairs of keys that depend on each other, before anything runs, so a
mismatch is one ``ConfigError`` line (exit 2) naming the scenario's key, not a
traceback or a run that silently clamps or drops values.
"""

from __future__ import annotations

import math

from .controller import ControllerConfig
from .errors import ConfigError, count_values
from .scenario import MAX_DURATION_S, MAX_STEPS, Scenario
from .schema import FLT_MAX


def check_scenario_fits(scenario: Scenario, cfg: ControllerConfig, duration_s: float | None = None) -> None:
    """Raise :class:`ConfigError` if ``scenario`` cannot run with ``cfg`` (for ``duration_s``, default its own).

    A ``duration_s`` shorter than the scenario's is a deliberate cut (a short
    run): the object may then stop after the end. A longer one extends the
    run, so the object's stop is checked against it.
    """
    file = scenario.source
    run_s = scenario.duration_s if duration_s is None else duration_s
    if not (math.isfinite(run_s) and run_s <= MAX_DURATION_S and run_s / cfg.dt_s <= MAX_STEPS
            and round(run_s / cfg.dt_s) >= 1):  # the bounds first: round(1e308 / dt) overflows
        # (an unbounded run would sample its trajectories for ever before it starts)
        raise ConfigError("(command line)" if duration_s is not None else file,
                          "--duration" if duration_s is not None else "scenario.duration_s", run_s,
                          f"a positive time of at least one control step (dt_s = {cfg.dt_s:g} s) and at most "
                          f"{MAX_DURATION_S:g} s (a day) and {MAX_STEPS:,} steps")
    n = cfg.n_joints
    if len(scenario.theta0_rad) != n:
        from .scenario import list_scenarios

        stem = file[: -len(".toml")] if file.endswith(".toml") else file
        shipped = ("/" not in file and stem in list_scenarios())  # (a shipped one is named by its file name)
        hint = (f"; the shipped scenarios are for the paper's 7-joint arm: copy lce_ctrl/data/scenarios/{file}, "
                f"give its theta0_deg {n} angles and run the copy" if shipped else "")
        raise ConfigError(file, "scenario.theta0_deg", count_values(len(scenario.theta0_rad)),
                          f"{count_values(n)}, one per joint of robot '{cfg.robot_name}' ({cfg.source}){hint}")
    for i, (v, lo, hi) in enumerate(zip(scenario.theta0_rad, cfg.joint_min_rad, cfg.joint_max_rad)):
        if not lo <= v <= hi:
            raise ConfigError(file, f"scenario.theta0_deg[{i}]", round(math.degrees(v), 6),
                              f"within joint {i + 1}'s limits [{math.degrees(lo):g}, {math.degrees(hi):g}] deg "
                              f"(robot.joint_min_deg / joint_max_deg of {cfg.source})")
    if len(scenario.obstacles) > cfg.max_obstacles:
        raise ConfigError(file, "obstacles", f"{len(scenario.obstacles)} obstacles",
                          f"at most {cfg.max_obstacles} (control.max_obstacles of {cfg.source})")
    if scenario.arm_gains is not None and len(scenario.arm_gains) > cfg.max_obstacles:
        raise ConfigError(file, "scenario.arm_gains", count_values(len(scenario.arm_gains)),
                          f"at most {cfg.max_obstacles}, one per obstacle slot (control.max_obstacles of {cfg.source})")
    end_s = max(run_s, scenario.duration_s)
    if scenario.object_stops_at_s is not None and scenario.object_stops_at_s >= end_s:
        raise ConfigError(file, "scenario.object_stops_at_s", scenario.object_stops_at_s,
                          f"a time before the end of the run ({end_s:g} s)")
    check_float32_inputs(scenario, run_s, cfg.dt_s)


def check_float32_inputs(scenario: Scenario, run_s: float, dt_s: float) -> None:
    """Every number the law will be given must be a finite float32: refuse the scenario otherwise.

    The law's non-finite guard treats a larger input as infinite and holds the arm
    at every such step, so a scenario with an arm gain, a radius or a position
    (or a velocity, the step's position difference over dT) beyond float32 ran to
    the end doing nothing (and its metrics claimed convergence). Checked on every
    control step of the run, positions and velocities as ``sim/world.py`` forms them.
    """
    import numpy as np

    file = scenario.source
    where = "what the float32 law takes as input"
    for i, g in enumerate(scenario.arm_gains or ()):
        if g > FLT_MAX:
            raise ConfigError(file, f"scenario.arm_gains[{i}]", g, f"a gain <= {FLT_MAX:.6g} ({where})")
    for i, ob in enumerate(scenario.obstacles):
        if ob.radius_mm > FLT_MAX:
            raise ConfigError(file, f"obstacles[{i}].radius_mm", ob.radius_mm, f"a radius <= {FLT_MAX:.6g} mm ({where})")
    steps = int(round(run_s / dt_s))
    tracks = [("object", scenario.object, ("x", "y", "phi"))]
    tracks += [(f"obstacles[{i}]", ob.trajectory, ("x", "y")) for i, ob in enumerate(scenario.obstacles)]
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is what is looked for
        for k0 in range(0, steps + 1, 100_000):  # in chunks: an hour-long run has 180,000 steps
            ts = np.arange(max(k0 - 1, 0), min(steps + 1, k0 + 100_000)) * dt_s  # one step back for the velocity
            for key, traj, names in tracks:
                p = traj.at_many(ts)[:, :len(names)]
                v = np.diff(p, axis=0) / dt_s
                for what, arr, t0, unit in (("", p, 0, "mm"), ("velocity ", v, 1, "mm/s")):
                    bad = np.argwhere(~(np.abs(arr) <= FLT_MAX))
                    if bad.size:
                        row, col = bad[0]
                        u = "rad" if names[col] == "phi" else "mm"
                        u = u + "/s" if what else u
                        raise ConfigError(file, key, f"{what}{names[col]} = {arr[row, col]:.6g} {u} at t = "
                                          f"{ts[row + t0]:g} s",
                                          f"|{what}{names[col]}| <= {FLT_MAX:.6g} {u} over the whole run ({where})")


def check_vision_range(scenario: Scenario, run_s: float, dt_s: float) -> None:
    """Every pose a bench run will see must fit the SCI vision packet (``protocols/vision_packet.py``).

    The bench's vision emulator (and the camera PC on the real system) cannot
    encode a coordinate beyond +-COORD_LIMIT_MM, an attitude beyond +-2 pi or a
    radius over RADIUS_MAX_MM: such a scenario stopped the bench with a
    traceback mid-run. Checked on every control step of the run, by the bench
    only: the simulator (``--link direct``, ``compare``) sends no packets, so
    any range runs there.
    """
    from ..protocols.vision_packet import COORD_LIMIT_MM, PHI_LIMIT_RAD, RADIUS_MAX_MM

    file = scenario.source
    where = "protocols/vision_packet.py"
    for i, ob in enumerate(scenario.obstacles):
        if ob.radius_mm > RADIUS_MAX_MM:
            raise ConfigError(file, f"obstacles[{i}].radius_mm", ob.radius_mm,
                              f"at most {RADIUS_MAX_MM:g} mm (what the vision packet carries, {where})")
    steps = int(round(run_s / dt_s))
    import numpy as np

    for k0 in range(0, steps + 1, 100_000):  # in chunks: an hour-long run has 180,000 steps
        ts = np.arange(k0, min(steps + 1, k0 + 100_000)) * dt_s
        pose = scenario.object.at_many(ts)
        for col, name, limit, unit in ((0, "x", COORD_LIMIT_MM, "mm"), (1, "y", COORD_LIMIT_MM, "mm"),
                                       (2, "phi", PHI_LIMIT_RAD, "rad")):
            bad = np.flatnonzero(np.abs(pose[:, col]) > limit)
            if bad.size:
                v, t = pose[bad[0], col], ts[bad[0]]
                raise ConfigError(file, "object", f"{name} = {v:.6g} {unit} at t = {t:g} s",
                                  f"|{name}| <= {limit:.6g} {unit} over the whole run (what the vision packet "
                                  f"carries, {where})")
        for i, ob in enumerate(scenario.obstacles):
            p = ob.trajectory.at_many(ts)
            for col, name in ((0, "x"), (1, "y")):
                bad = np.flatnonzero(np.abs(p[:, col]) > COORD_LIMIT_MM)
                if bad.size:
                    v, t = p[bad[0], col], ts[bad[0]]
                    raise ConfigError(file, f"obstacles[{i}]", f"{name} = {v:.6g} mm at t = {t:g} s",
                                      f"|{name}| <= {COORD_LIMIT_MM:g} mm over the whole run (what the vision "
                                      f"packet carries, {where})")


def controller_warnings(cfg: ControllerConfig) -> list[str]:
    """What in a controller file that loads is likely not meant: each a line to warn with.

    ``[neuron] normalisation`` and ``input_scale`` default to the paper's literal reading
    (``"scale"``, ``[1, 1, 1]``), not to the shipped file's calibrated ``"norm"`` and
    ``[1, 1, 0.01]``. A robot file that copied the shipped weights and left the two keys out ran
    with a planner that diverged within a few steps (held still by the non-finite guard for the
    rest of the run), and nothing said why. A file that says ``normalisation = "scale"`` means the
    literal reading (``planar7_table2.toml``), and its ``input_scale`` may then be left at 1.
    """
    neuron = (cfg.raw or {}).get("neuron", {})
    left_out = [k for k in ("normalisation", "input_scale") if k not in neuron]
    if not left_out or neuron.get("normalisation") == "scale":
        return []
    it = "they default" if len(left_out) == 2 else "it defaults"
    return [f"{cfg.source}: [neuron] {' and '.join(left_out)} not given: {it} to the paper's literal reading "
            "(normalisation \"scale\", input_scale [1, 1, 1]), not to planar7.toml's calibrated \"norm\" and "
            "[1, 1, 0.01], and with Table II's or planar7.toml's weights the literal reading diverges within a "
            "few steps (docs/neuron.md); give both keys (copy them from lce_ctrl/data/planar7.toml), or run "
            "lce-bench calibrate"]


def scenario_warnings(scenario: Scenario, cfg: ControllerConfig, duration_s: float | None = None) -> list[str]:
    """What makes a scenario that fits the controller still unable to succeed: each a line to warn with.

    None of these is an error (a test of the safety layer may start in contact on purpose), but a user
    who did not mean it should hear it before reading a run's metrics: an obstacle that overlaps the
    arm at t = 0 (a collision from the first step), an object beyond the arm's reach (it cannot
    converge), an obstacle covering the object where the run ends (the EE cannot get there without
    a contact), or the object ending inside an obstacle's clearance margin (the clearance limit
    keeps the EE out).
    """
    import numpy as np

    from ..sim.geometry import arm_clearance, joint_positions

    run_s = scenario.duration_s if duration_s is None else duration_s
    file = scenario.source
    links = np.asarray(cfg.link_lengths_mm, dtype=float)
    reach = float(np.sum(links))
    out: list[str] = []
    joints = joint_positions(links, np.asarray(scenario.theta0_rad, dtype=float))
    for i, ob in enumerate(scenario.obstacles):
        c = arm_clearance(joints, ob.trajectory.at(0.0)[:2], ob.radius_mm)
        if c < 0.0:
            out.append(f"{file}: obstacles[{i}] overlaps the arm at t = 0 by {-c:.1f} mm: the run collides "
                       "from its first step (move the obstacle or scenario.theta0_deg)")
    steps = int(round(run_s / cfg.dt_s))
    if abs(steps * cfg.dt_s - run_s) > 1e-9 * max(1.0, run_s):  # (the run is whole steps: say what it will be)
        what = "--duration" if duration_s is not None else f"{file}: scenario.duration_s"
        out.append(f"{what} {run_s:g} s is not a whole number of control steps of {cfg.dt_s:g} s: "
                   f"the run is {steps:,} steps ({steps * cfg.dt_s:g} s)")
    ts = np.arange(0, steps + 1) * cfg.dt_s
    for k0 in range(0, len(ts), 100_000):
        r = np.hypot(*scenario.object.at_many(ts[k0:k0 + 100_000])[:, :2].T)
        if np.any(r > reach):
            k = int(np.argmax(r > reach))
            out.append(f"{file}: the object is {r[k]:.1f} mm from the base at t = {ts[k0 + k]:g} s, beyond the "
                       f"arm's reach of {reach:g} mm (the sum of robot.link_lengths_mm of {cfg.source})")
            break
    end = scenario.object.at(float(ts[-1]))[:2]
    for i, ob in enumerate(scenario.obstacles):
        gap = float(np.hypot(*(end - ob.trajectory.at(float(ts[-1]))[:2]))) - ob.radius_mm
        if gap < 0.0:
            out.append(f"{file}: obstacles[{i}] covers the object at the end of the run (t = {ts[-1]:g} s, "
                       f"{-gap:.1f} mm inside it): the EE cannot reach it without a contact")
        elif gap < cfg.clearance_margin_mm:  # the clearance limit keeps the EE out of the margin
            out.append(f"{file}: the object ends {gap:.1f} mm from obstacles[{i}]'s surface (t = {ts[-1]:g} s), "
                       f"inside the clearance margin of {cfg.clearance_margin_mm:g} mm ([clearance] margin_mm of "
                       f"{cfg.source}): the EE is kept from reaching it")
    return out


def warn_scenario(scenario: Scenario, cfg: ControllerConfig, duration_s: float | None = None,
                  prog: str = "lce-bench") -> list[str]:
    """Print :func:`scenario_warnings` to stderr, one ``PROG: warning:`` line each; return them."""
    import sys

    lines = controller_warnings(cfg) + scenario_warnings(scenario, cfg, duration_s)
    for line in lines:
        print(f"{prog}: warning: {line}", file=sys.stderr)
    return lines
