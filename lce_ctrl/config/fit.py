"""Does a scenario fit the robot and controller it is run with?

Scenario and controller are separate files, each valid on its own; this checks
the pairs of keys that depend on each other, before anything runs, so a
mismatch is one ``ConfigError`` line (exit 2) naming the scenario's key, not a
traceback or a run that silently clamps or drops values.
"""

from __future__ import annotations

import math

from .controller import ControllerConfig
from .errors import ConfigError
from .scenario import Scenario


def check_scenario_fits(scenario: Scenario, cfg: ControllerConfig, duration_s: float | None = None) -> None:
    """Raise :class:`ConfigError` if ``scenario`` cannot run with ``cfg`` (for ``duration_s``, default its own).

    A ``duration_s`` shorter than the scenario's is a deliberate cut (a short
    run): the object may then stop after the end. A longer one extends the
    run, so the object's stop is checked against it.
    """
    file = scenario.source
    run_s = scenario.duration_s if duration_s is None else duration_s
    if not (math.isfinite(run_s) and round(run_s / cfg.dt_s) >= 1):
        raise ConfigError("(command line)" if duration_s is not None else file,
                          "--duration" if duration_s is not None else "scenario.duration_s", run_s,
                          f"a positive time of at least one control step (dt_s = {cfg.dt_s:g} s)")
    n = cfg.n_joints
    if len(scenario.theta0_rad) != n:
        raise ConfigError(file, "scenario.theta0_deg", f"{len(scenario.theta0_rad)} values",
                          f"{n} values, one per joint of robot '{cfg.robot_name}' ({cfg.source})")
    for i, (v, lo, hi) in enumerate(zip(scenario.theta0_rad, cfg.joint_min_rad, cfg.joint_max_rad)):
        if not lo <= v <= hi:
            raise ConfigError(file, f"scenario.theta0_deg[{i}]", round(math.degrees(v), 6),
                              f"within joint {i + 1}'s limits [{math.degrees(lo):g}, {math.degrees(hi):g}] deg "
                              f"(robot.joint_min_deg / joint_max_deg of {cfg.source})")
    if len(scenario.obstacles) > cfg.max_obstacles:
        raise ConfigError(file, "obstacles", f"{len(scenario.obstacles)} obstacles",
                          f"at most {cfg.max_obstacles} (control.max_obstacles of {cfg.source})")
    if scenario.arm_gains is not None and len(scenario.arm_gains) > cfg.max_obstacles:
        raise ConfigError(file, "scenario.arm_gains", f"{len(scenario.arm_gains)} values",
                          f"at most {cfg.max_obstacles}, one per obstacle slot (control.max_obstacles of {cfg.source})")
    end_s = max(run_s, scenario.duration_s)
    if scenario.object_stops_at_s is not None and scenario.object_stops_at_s >= end_s:
        raise ConfigError(file, "scenario.object_stops_at_s", scenario.object_stops_at_s,
                          f"a time before the end of the run ({end_s:g} s)")
