"""Scenario files: initial configuration, object and obstacle trajectories, duration.

Trajectories are one of ``static`` (a pose), ``waypoints`` (piecewise linear
in time, held after the last point), ``linear`` (start + constant velocity) or
``circle`` (centre, orbit radius, period, phase). Positions are mm, angles
rad unless the key says ``_deg``. Each motion takes only its own keys (``pose``
for the object, ``position_mm`` for an obstacle): static the start; waypoints
``waypoints``; linear the start and ``velocity``; circle ``center_mm``,
``orbit_radius_mm``, ``period_s``, ``phase_deg`` (and the object's ``pose`` for
its attitude); any of them ``note`` and, for an obstacle, ``radius_mm``. A key
the motion would ignore is an error, not a no-op.
"""

from __future__ import annotations

import functools
import math
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, did_you_mean
from .schema import Key, check_table, check_tables, read_toml

MOTIONS = ("static", "waypoints", "linear", "circle")
#: Longest run a scenario (or --duration) may ask for: one day (4.32 million 20 ms steps).
MAX_DURATION_S = 86400.0
#: Most control steps a run may take (a day at 20 ms, with room).
MAX_STEPS = 10_000_000

SCENARIO_KEYS = {
    "name": Key("str", required=True),
    "paper": Key("str", default=""),
    "description": Key("str", default=""),
    "variant_of": Key("str", default=""),
    "duration_s": Key("float", required=True, low=0.0, high=MAX_DURATION_S, strict=True),
    "theta0_deg": Key("vector", required=True, low=-360.0, high=360.0,
                      doc="a list of start angles in degrees, one per joint (each within its limits)"),
    "arm_gains": Key("vector", default=None, low=0.0),
    "object_stops_at_s": Key("float", default=None, low=0.0),
    "tracking_bound_mm": Key("float", default=None, low=0.0, strict=True),
}


def _traj_keys(dim: int) -> dict[str, Key]:
    return {
        "motion": Key("str", default="static", choices=MOTIONS),
        "pose" if dim == 3 else "position_mm": Key("vector", length=dim),
        "waypoints": Key("table"),  # checked by hand below
        "velocity": Key("vector", length=dim),
        "center_mm": Key("vector", length=2),
        "orbit_radius_mm": Key("float", low=0.0),
        "period_s": Key("float", low=0.0, strict=True),
        "phase_deg": Key("float", default=0.0),
        "radius_mm": Key("float", default=20.0, low=0.0, strict=True),
        "note": Key("str", default=""),
    }


def _motion_keys(start_key: str) -> dict[str, set[str]]:
    """The keys each motion reads (``note`` and an obstacle's ``radius_mm`` go with any)."""
    common = {"motion", "note", "radius_mm"}
    return {
        "static": common | {start_key},
        "waypoints": common | {"waypoints"},
        "linear": common | {start_key, "velocity"},
        # an obstacle's circle starts at center + orbit radius at phase_deg; the object's pose gives its attitude
        "circle": common | {"center_mm", "orbit_radius_mm", "period_s", "phase_deg"}
        | ({"pose"} if start_key == "pose" else set()),
    }


@dataclass(frozen=True)
class Trajectory:
    """A position (and for the object, attitude) trajectory, sampled by ``at(t)``."""

    motion: str
    start: tuple[float, ...]
    waypoints: tuple[tuple[float, ...], ...] = ()
    velocity: tuple[float, ...] = ()
    center: tuple[float, float] = (0.0, 0.0)
    orbit_radius: float = 0.0
    period: float = 1.0
    phase: float = 0.0

    @functools.cached_property
    def _waypoint_table(self) -> np.ndarray:
        """The waypoints as one array (t, values...) per row, built once: ``at`` runs every step."""
        return np.array(self.waypoints, dtype=float)

    def at(self, t: float) -> np.ndarray:
        """Position (and attitude) at time t (s)."""
        if self.motion == "static":
            return np.array(self.start, dtype=float)
        if self.motion == "linear":
            return np.array(self.start, dtype=float) + t * np.array(self.velocity, dtype=float)
        if self.motion == "circle":
            a = self.phase + 2 * math.pi * t / self.period
            p = np.array(self.start, dtype=float).copy()
            p[0] = self.center[0] + self.orbit_radius * math.cos(a)
            p[1] = self.center[1] + self.orbit_radius * math.sin(a)
            return p
        wp = self._waypoint_table
        times = wp[:, 0]
        return np.array([np.interp(t, times, wp[:, k]) for k in range(1, wp.shape[1])])

    def at_many(self, ts: np.ndarray) -> np.ndarray:
        """``at(t)`` for every t of ``ts`` (one row each), vectorised: the same values."""
        ts = np.asarray(ts, dtype=float)
        start = np.array(self.start, dtype=float)
        if self.motion == "static":
            return np.broadcast_to(start, (len(ts), len(start))).copy()
        if self.motion == "linear":
            return start + ts[:, None] * np.array(self.velocity, dtype=float)
        if self.motion == "circle":
            a = self.phase + 2 * math.pi * ts / self.period
            p = np.broadcast_to(start, (len(ts), len(start))).copy()
            p[:, 0] = self.center[0] + self.orbit_radius * np.cos(a)
            p[:, 1] = self.center[1] + self.orbit_radius * np.sin(a)
            return p
        wp = self._waypoint_table
        return np.stack([np.interp(ts, wp[:, 0], wp[:, k]) for k in range(1, wp.shape[1])], axis=1)

    def max_speed(self, duration: float, dt: float = 0.01) -> float:
        """Largest position speed (mm/s) over [0, duration], sampled (in chunks: an hour-long run is 360,000 samples)."""
        n = max(0, math.ceil((duration + dt) / dt))  # len(np.arange(0, duration + dt, dt))
        peak, prev = 0.0, None
        for k0 in range(0, n, 100_000):
            p = self.at_many(np.arange(k0, min(n, k0 + 100_000)) * dt)[:, :2]
            if prev is not None:
                p = np.vstack([prev, p])
            if len(p) >= 2:
                peak = max(peak, float(np.max(np.linalg.norm(np.diff(p, axis=0), axis=1))))
            prev = p[-1:]
        return peak / dt


@dataclass(frozen=True)
class ObstacleSpec:
    trajectory: Trajectory
    radius_mm: float
    note: str = ""


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    paper: str
    description: str
    variant_of: str
    duration_s: float
    theta0_rad: tuple[float, ...]
    object: Trajectory
    obstacles: tuple[ObstacleSpec, ...]
    arm_gains: tuple[float, ...] | None
    object_stops_at_s: float | None
    tracking_bound_mm: float | None
    raw: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)


def _parse_traj(file: str, key: str, table: Any, dim: int) -> tuple[Trajectory, float, str]:
    specs = _traj_keys(dim)
    if not isinstance(table, dict):
        raise ConfigError(file, key, table, "a table")
    if dim == 3:  # the object has no radius (only obstacles do)
        specs.pop("radius_mm")
    plain = {k: v for k, v in table.items() if k != "waypoints"}
    vals = check_table(file, key, plain, specs)  # waypoints: checked by hand below
    motion = vals["motion"]
    start_key = "pose" if dim == 3 else "position_mm"
    uses = _motion_keys(start_key)
    for k in table:  # a key the motion ignores is a mistake (a forgotten motion = "linear"), not a no-op
        if k not in uses[motion]:
            users = [m for m in MOTIONS if k in uses[m]]
            raise ConfigError(file, f"{key}.{k}", table[k],
                              f"no '{k}' with motion '{motion}'{' (the default)' if 'motion' not in table else ''}"
                              f", which does not use it (it is used by motion {' / '.join(repr(m) for m in users)})")
    waypoints: tuple[tuple[float, ...], ...] = ()
    if motion == "waypoints":
        wp = table.get("waypoints")
        if not isinstance(wp, list) or len(wp) < 2:
            raise ConfigError(file, f"{key}.waypoints", wp, f"a list of at least 2 rows [t_s, {'x, y, phi' if dim == 3 else 'x, y'}]")
        rows = []
        for i, row in enumerate(wp):
            spec = Key("vector", length=dim + 1)
            from .schema import check_value
            rows.append(tuple(check_value(file, f"{key}.waypoints[{i}]", row, spec, {})))
        times = [r[0] for r in rows]
        if times[0] != 0.0:  # name the first bad row, not every time of a long (logged) trajectory
            raise ConfigError(file, f"{key}.waypoints[0][0]", times[0], "0 (the times start at 0 s)")
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise ConfigError(file, f"{key}.waypoints[{i}][0]", times[i],
                                  f"a time after the previous row's {times[i - 1]:g} s (strictly increasing)")
        waypoints = tuple(rows)
        start = rows[0][1:]
    else:
        if motion == "circle":  # its own keys first: a circle has no start position to ask for
            for k in ("center_mm", "orbit_radius_mm", "period_s"):
                if vals[k] is None:
                    raise ConfigError(file, f"{key}.{k}", "nothing (missing)", "a value for motion 'circle'")
            if dim == 2:
                vals[start_key] = list(vals["center_mm"])
        if vals[start_key] is None:
            raise ConfigError(file, f"{key}.{start_key}", "nothing (missing)",
                              f"a list of {dim} numbers" + (" (x, y, phi: a circle takes its attitude phi from it)"
                                                            if motion == "circle" else ""))
        start = tuple(vals[start_key])
    if motion == "linear" and vals["velocity"] is None:
        raise ConfigError(file, f"{key}.velocity", "nothing (missing)", f"a list of {dim} numbers for motion 'linear'")
    traj = Trajectory(
        motion=motion, start=tuple(start), waypoints=waypoints,
        velocity=tuple(vals["velocity"] or ()),
        center=tuple(vals["center_mm"] or (0.0, 0.0)),  # type: ignore[arg-type]
        orbit_radius=vals["orbit_radius_mm"] or 0.0,
        period=vals["period_s"] or 1.0,
        phase=math.radians(vals["phase_deg"]),
    )
    return traj, vals.get("radius_mm", 0.0), vals["note"]


def parse_scenario(data: dict[str, Any], file: str, emulator: bool = False) -> Scenario:
    """``emulator``: for ``lce-bench plant`` / ``vision --scenario``, which take no controller file."""
    if "scenario" not in data and ("robot" in data or "neuron" in data):  # ``run my_robot.toml`` for --config
        table = "robot" if "robot" in data else "neuron"
        # (the emulators have no --config: "give it as --config" sent the user to an option they refuse)
        what = ("--scenario a scenario name (lce-bench list) or file; the emulators take no controller file"
                if emulator else f"a controller file as --config {file}, after a scenario name or file")
        raise ConfigError(file, table, f"a [{table}] table: this is a controller file, not a scenario",
                          f"a scenario ([scenario], [object], [[obstacles]]): give {what}")
    check_tables(file, data, {"scenario": SCENARIO_KEYS, "object": None, "obstacles": None})
    if "scenario" not in data:
        raise ConfigError(file, "scenario", "nothing (missing)", "a [scenario] table")
    sc = check_table(file, "scenario", data["scenario"], SCENARIO_KEYS)
    if "object" not in data:
        raise ConfigError(file, "object", "nothing (missing)", "an [object] table")
    obj, _, _ = _parse_traj(file, "object", data["object"], 3)
    obstacles = []
    raw_obs = data.get("obstacles", [])
    if not isinstance(raw_obs, list):
        raise ConfigError(file, "obstacles", raw_obs, "an array of tables [[obstacles]]")
    for i, t in enumerate(raw_obs):
        traj, radius, note = _parse_traj(file, f"obstacles[{i}]", t, 2)
        obstacles.append(ObstacleSpec(traj, radius, note))
    stop = sc["object_stops_at_s"]
    if stop is not None:  # the declared stop must be where the object's motion ends
        if obj.motion in ("linear", "circle"):
            raise ConfigError(file, "scenario.object_stops_at_s", stop,
                              f"no stop time: the object's motion '{obj.motion}' never stops "
                              "(use 'waypoints', or remove the key)")
        last = obj.waypoints[-1][0] if obj.motion == "waypoints" and obj.waypoints else 0.0
        if stop < last - 1e-9:
            raise ConfigError(file, "scenario.object_stops_at_s", stop,
                              f"a time at or after the object's last waypoint ({last:g} s), where it stops")
    speed = obj.max_speed(sc["duration_s"])
    if speed > 400.0 + 1e-6:
        raise ConfigError(file, "object", f"a peak speed of {speed:.0f} mm/s", "at most 400 mm/s (section IV-B)")
    return Scenario(
        name=sc["name"], source=file, paper=sc["paper"], description=sc["description"],
        variant_of=sc["variant_of"], duration_s=sc["duration_s"],
        theta0_rad=tuple(math.radians(v) for v in sc["theta0_deg"]),
        object=obj, obstacles=tuple(obstacles),
        arm_gains=tuple(sc["arm_gains"]) if sc["arm_gains"] is not None else None,
        object_stops_at_s=sc["object_stops_at_s"], tracking_bound_mm=sc["tracking_bound_mm"],
        raw=data,
    )


def _scenario_dir() -> Path:
    return Path(str(resources.files("lce_ctrl") / "data" / "scenarios"))


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    # natural order: fig8 before fig10, as the paper numbers them
    return sorted((p.stem for p in _scenario_dir().glob("*.toml")),
                  key=lambda s: [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)])


def load_shipped_scenario(name: str) -> Scenario:
    """The shipped scenario ``name`` (one of :func:`list_scenarios`)."""
    shipped = _scenario_dir() / f"{name}.toml"
    return parse_scenario(read_toml(str(shipped)), shipped.name)


def load_scenario(name_or_path: str, emulator: bool = False) -> Scenario:
    """A shipped scenario by name, or a scenario file by path.

    A folder of the same name in the working directory (``--out fig8`` makes
    one) does not hide the shipped scenario. ``emulator``: see :func:`parse_scenario`.
    """
    if not str(name_or_path).strip():  # Path("") is the current folder
        raise ConfigError("(scenario)", "name", name_or_path,
                          "one of " + ", ".join(list_scenarios()) + ", or a path to a .toml file")
    p = Path(name_or_path)
    shipped = _scenario_dir() / f"{name_or_path}.toml"
    if p.suffix == ".toml" and not os.path.lexists(p) and p.parent == Path(".") and p.stem in list_scenarios():
        # "fig8.toml" for the shipped fig8: a file of that name is looked for here, and there is none
        raise ConfigError(str(p), "(file)", "no such file",
                          f"an existing TOML file (did you mean the shipped scenario '{p.stem}'? name it without .toml)")
    if ("/" in name_or_path or os.sep in name_or_path) and not os.path.lexists(p):
        # "./fig12" or "scenes/fig12" names a file: running the shipped fig12 instead would hide the typo
        with_toml = Path(f"{name_or_path}.toml")
        if p.suffix != ".toml" and with_toml.is_file():  # (the user's own file, not the shipped one)
            hint = f" (did you mean {with_toml}? a file is named with its .toml)"
        elif p.stem in list_scenarios():
            hint = f" (the shipped scenario is named '{p.stem}', without a folder)"
        else:
            hint = ""
        raise ConfigError(name_or_path, "(file)", "no such file", "an existing scenario file" + hint)
    if p.suffix == ".toml" or (p.exists() and not (p.is_dir() and p.name == name_or_path and shipped.is_file())):
        return parse_scenario(read_toml(str(p)), str(p), emulator)
    if not shipped.exists():
        raise ConfigError(
            "(scenario)", "name", name_or_path,
            "one of " + ", ".join(list_scenarios()) + ", or a path to a .toml file"
            + did_you_mean(name_or_path, list_scenarios()),
        )
    return load_shipped_scenario(name_or_path)
