"""The robot + controller configuration (SPEC section 3, paper Tables I and II).

The default file ``lce_ctrl/data/planar7.toml`` is the paper's planar 7-DoF arm
with the calibrated neuron parameters; ``planar7_table2.toml`` is the same arm
with Table II read literally (which diverges, see docs/neuron.md). A key of
``[control]``, ``[ee_avoid]`` or ``[arm_avoid]`` left out of a file takes the value
``planar7.toml`` gives it. In ``[neuron]``, ``normalisation`` and ``input_scale``
default to the literal paper (``"scale"``, ``[1, 1, 1]``), not to the shipped
file's calibrated ``"norm"`` and ``[1, 1, 0.01]``: a robot file meant to run the
shipped planner must spell them out.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import ConfigError, count_values
from .schema import FLT_MAX, Key, check_table, check_tables, read_toml
from .supervisor import SUPERVISOR_KEYS, SupervisorSettings


def default_controller_path() -> str:
    """Path of the shipped default controller file."""
    return str(resources.files("lce_ctrl") / "data" / "planar7.toml")


def _n_joints(v: dict[str, Any]) -> int:
    return len(v["link_lengths_mm"])


#: The fewest links a planar arm may have: redundant, s > N = 3.
MIN_LINKS = 4

#: The shortest and longest link a robot file may give (mm).
LINK_MIN_MM = 1e-3
LINK_MAX_MM = 1e6

ROBOT_KEYS = {
    "name": Key("str", default="robot", nonempty=True),
    "kind": Key("str", default="planar", choices=("planar",),
                doc="'planar' (N = 3, M = 2); spatial chains come later"),
    # bounded both ways: the law divides by a link's squared length, which overflowed (1e300 mm) or was
    # 0 (1e-300 mm) while the law was built, a traceback; a micrometre to a kilometre runs
    "link_lengths_mm": Key("vector", required=True, low=LINK_MIN_MM, high=LINK_MAX_MM,
                           doc=f"a list of link lengths in mm (each {LINK_MIN_MM:g} to {LINK_MAX_MM:g})"),
    "joint_min_deg": Key("vector", required=True, length=_n_joints, length_of="robot.link_lengths_mm", low=-360.0, high=360.0),
    "joint_max_deg": Key("vector", required=True, length=_n_joints, length_of="robot.link_lengths_mm", low=-360.0, high=360.0),
    "joint_speed_max_deg_s": Key("vector", required=True, length=_n_joints, length_of="robot.link_lengths_mm", low=0.0, strict=True),
    "critical_points_per_link": Key("int", default=5, low=1, high=20),
}

CONTROL_KEYS = {
    "dt_s": Key("float", default=0.02, low=0.0, strict=True),
    "ee_speed_max_mm_s": Key("float", default=700.0, low=0.0, strict=True),
    "dls_lambda_mm2": Key("float", default=400.0, low=0.0, strict=True),
    "point_dls_lambda_mm2": Key("float", default=400.0, low=0.0, strict=True),
    "attitude_weight_mm_per_rad": Key("float", default=100.0, low=0.0, strict=True),
    "max_obstacles": Key("int", default=4, low=1, high=16),
    "feedforward": Key("bool", default=True),
    "joint_limit_margin": Key("bool", default=True,
                              doc="joints within 20 deg of a position limit drift back in the task's "
                                  "null space (the EE does not move)"),
}

NEURON_KEYS = {
    "alpha": Key("vector", required=True, length=3, low=0.0, strict=True),
    "beta": Key("vector", required=True, length=3, low=0.0),
    "delta": Key("vector", required=True, length=3, low=0.0),
    "eta_p": Key("vector", required=True, length=3, low=0.0),
    "eta_i": Key("vector", required=True, length=3, low=0.0),
    "eta_d": Key("vector", required=True, length=3, low=0.0),
    "k_p": Key("vector", required=True, length=3),
    "k_i": Key("vector", required=True, length=3),
    "k_d": Key("vector", required=True, length=3),
    "input_scale": Key("vector", default=[1.0, 1.0, 1.0], length=3, low=0.0, strict=True),
    "normalisation": Key("str", default="scale", choices=("scale", "norm"),
                         doc="'scale' (x = e / input_scale; with 1.0 the paper's literal eq 8-12) or 'norm'"),
    "calibrated_by": Key("str", default=""),
}

EE_AVOID_KEYS = {
    "theta1": Key("float", default=0.6, low=0.0, strict=True),
    "d0_mm": Key("float", default=40.0, low=0.0),
    "degenerate_tolerance": Key("float", default=0.1, low=0.0, high=1.0),
    "seed": Key("int", default=12345, low=1, high=30268),
    "arm_aware": Key("bool", default=True,
                     doc="also avoid each obstacle's shadow (the ray from it away from the base) "
                         "when an arm wrapping the obstacle cannot reach the object"),
    "wrap_slack_mm": Key("float", default=0.0,
                         doc="added to the arm length in the wrap test (> 0: the shadow acts less often)"),
    "unwind": Key("bool", default=True,
                  doc="when the arm and its base-EE chord enclose the nearest obstacle, circle it the "
                      "way that unwraps the arm"),
}

ARM_AVOID_KEYS = {
    "theta2": Key("float", default=0.2, low=0.0, strict=True),
    "d_beta_mm": Key("float", default=90.0, low=0.0),
    "gains": Key("vector", default=None, low=0.0,
                 doc="K per obstacle slot; default (38, 74, 38, 38, ...) cut or padded with 38 to max_obstacles"),
    "gain_scale": Key("float", default=0.06, low=0.0),
}

#: The clearance limit (ours, the safety layer: law/limits/clearance_scale.py). Measured choices, not
#: the paper's: docs/arm-avoidance.md has the sweeps behind each default.
CLEARANCE_KEYS = {
    "margin_mm": Key("float", default=5.0, low=0.0,
                     doc="closest a link may come to an obstacle's surface (mm; grows with margin_time_s)"),
    "guard_mm": Key("float", default=25.0, low=0.0, strict=True,
                    doc="distance (mm, > margin_mm) inside which a link's approach is slowed"),
    "margin_time_s": Key("float", default=0.1, low=0.0,
                         doc="margin and guard grow by this many seconds of the obstacle's own speed"),
    "evade_passes": Key("int", default=4, low=1, high=8,
                        doc="passes of the evade's cyclic projections (each about 2,550 C28x cycles "
                            "at 7 joints and 4 obstacles)"),
}

#: The default K: Fig 13's (38, 74, 38), then 38 for every further slot (planar7.toml's (38, 74, 38, 38)).
DEFAULT_ARM_GAINS = (38.0, 74.0, 38.0)


def default_arm_gains(w: int) -> list[float]:
    return [DEFAULT_ARM_GAINS[i] if i < len(DEFAULT_ARM_GAINS) else 38.0 for i in range(w)]

TOP_KEYS = {"robot", "control", "neuron", "ee_avoid", "arm_avoid", "clearance", "supervisor"}


@dataclass(frozen=True)
class NeuronParams:
    """Single-neuron adaptive PID parameters (eq 8-12, Table II), one value per pose axis."""

    alpha: tuple[float, ...]
    beta: tuple[float, ...]
    delta: tuple[float, ...]
    eta_p: tuple[float, ...]
    eta_i: tuple[float, ...]
    eta_d: tuple[float, ...]
    k_p: tuple[float, ...]
    k_i: tuple[float, ...]
    k_d: tuple[float, ...]
    input_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    normalisation: str = "scale"
    calibrated_by: str = ""


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the law needs; angles are stored in radians internally."""

    source: str
    robot_name: str
    link_lengths_mm: tuple[float, ...]
    joint_min_rad: tuple[float, ...]
    joint_max_rad: tuple[float, ...]
    joint_speed_max_rad_s: tuple[float, ...]
    critical_points_per_link: int
    dt_s: float
    ee_speed_max_mm_s: float
    dls_lambda_mm2: float
    point_dls_lambda_mm2: float
    attitude_weight_mm_per_rad: float
    max_obstacles: int
    feedforward: bool
    joint_limit_margin: bool
    neuron: NeuronParams
    theta1: float
    d0_mm: float
    degenerate_tolerance: float
    seed: int
    ee_arm_aware: bool
    ee_wrap_slack_mm: float
    ee_unwind: bool
    theta2: float
    d_beta_mm: float
    arm_gains: tuple[float, ...]
    arm_gain_scale: float
    clearance_margin_mm: float
    clearance_guard_mm: float
    clearance_margin_time_s: float
    clearance_evade_passes: int
    #: the vision host's route supervisor (``[supervisor]``); not part of the firmware, nor of ``digest``
    supervisor: SupervisorSettings = field(default_factory=SupervisorSettings)
    raw: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_joints(self) -> int:
        return len(self.link_lengths_mm)

    @property
    def pose_dim(self) -> int:
        """N in the paper: 3 for a planar arm (x, y, phi)."""
        return 3

    @property
    def space_dim(self) -> int:
        """M in the paper: 2 for a planar arm."""
        return 2

    @property
    def n_critical_points(self) -> int:
        return self.n_joints * self.critical_points_per_link

    def digest(self) -> str:
        """SHA-256 of the canonical parameter values of the law (not of the file's text).

        The ``[supervisor]`` settings are left out: the supervisor runs on the vision host, so they
        change no generated firmware, and the firmware's digest check must not fail on them."""
        items = {k: v for k, v in self.__dict__.items() if k not in ("source", "raw", "supervisor")}
        return hashlib.sha256(repr(sorted(items.items(), key=lambda kv: kv[0])).encode()).hexdigest()

    def with_overrides(self, **changes: Any) -> "ControllerConfig":
        return replace(self, **changes)


def check_float32(file: str, table: str, values: dict[str, Any], specs: dict[str, Key]) -> None:
    """Every number of a controller table must be one the float32 law can hold: ConfigError otherwise.

    The law runs in float32 (the ``c`` / ``ref32`` / ``firmware`` cores, and the C that
    ``lce-codegen`` writes for the board): a value beyond FLT_MAX became ``inf`` there (a gain
    of 1e300 ran to the end with NaN errors and stopped ``lce-bench run`` / ``compare`` with a
    traceback, and was exported as ``lce_core_inf_`` without a word), and a value that must be
    > 0 but is below float32's smallest became 0 (a division by zero in the law).
    """
    import numpy as np

    for name, spec in specs.items():
        v = values.get(name)
        if v is None or spec.kind not in ("float", "vector"):
            continue
        items = list(enumerate(v)) if spec.kind == "vector" else [(None, v)]
        for i, x in items:
            key = f"{table}.{name}" + ("" if i is None else f"[{i}]")
            if abs(x) > FLT_MAX:
                raise ConfigError(file, key, x, f"a number of magnitude <= {FLT_MAX:.6g} (the law runs in "
                                  "float32, where a larger one is infinite)")
            if spec.strict and spec.low == 0.0 and np.float32(x) == 0.0:
                raise ConfigError(file, key, x, f"a number > 0 that float32 holds, at least "
                                  f"{float(np.nextafter(np.float32(0), np.float32(1))):.6g} (the law runs in "
                                  "float32, where a smaller one is 0)")


def parse_controller(data: dict[str, Any], file: str) -> ControllerConfig:
    """Validate a parsed TOML document and build a ControllerConfig."""
    if "robot" not in data and ("scenario" in data or "object" in data):  # ``--config fig9_mine.toml``
        table = "scenario" if "scenario" in data else "object"
        raise ConfigError(file, table, f"a [{table}] table: this is a scenario file, not a controller file",
                          "a controller file ([robot], [neuron], ...; lce_ctrl/data/planar7.toml): give a "
                          f"scenario as the scenario (lce-bench run {file}), not as a controller file (--config, "
                          "calibrate --write)")
    check_tables(file, data, {"robot": ROBOT_KEYS, "control": CONTROL_KEYS, "neuron": NEURON_KEYS,
                              "ee_avoid": EE_AVOID_KEYS, "arm_avoid": ARM_AVOID_KEYS,
                              "clearance": CLEARANCE_KEYS, "supervisor": SUPERVISOR_KEYS})
    for required in ("robot", "neuron"):
        if required not in data:
            raise ConfigError(file, required, "nothing (missing)", f"a [{required}] table")
    links = data["robot"].get("link_lengths_mm") if isinstance(data["robot"], dict) else None
    numbers = isinstance(links, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in links)
    if numbers and len(links) < MIN_LINKS:  # before the keys whose length follows it (a list of lists: the type check's):
        # with 2 links, joint_min_deg's 7 values were the mistake named ("expected 2 values")
        raise ConfigError(file, "robot.link_lengths_mm", f"{len(links)} links",
                          f"at least {MIN_LINKS} links (a redundant planar arm needs s > N = 3)")
    robot = check_table(file, "robot", data["robot"], ROBOT_KEYS)
    control = check_table(file, "control", data.get("control", {}), CONTROL_KEYS)
    neuron = check_table(file, "neuron", data["neuron"], NEURON_KEYS)
    ee = check_table(file, "ee_avoid", data.get("ee_avoid", {}), EE_AVOID_KEYS)
    arm = check_table(file, "arm_avoid", data.get("arm_avoid", {}), ARM_AVOID_KEYS)
    clearance = check_table(file, "clearance", data.get("clearance", {}), CLEARANCE_KEYS)
    supervisor = check_table(file, "supervisor", data.get("supervisor", {}), SUPERVISOR_KEYS)
    for table, values, specs in (("robot", robot, ROBOT_KEYS), ("control", control, CONTROL_KEYS),
                                 ("neuron", neuron, NEURON_KEYS), ("ee_avoid", ee, EE_AVOID_KEYS),
                                 ("arm_avoid", arm, ARM_AVOID_KEYS), ("clearance", clearance, CLEARANCE_KEYS),
                                 ("supervisor", supervisor, SUPERVISOR_KEYS)):
        check_float32(file, table, values, specs)
    for i, (lo, hi) in enumerate(zip(robot["joint_min_deg"], robot["joint_max_deg"])):
        if not lo < hi:
            raise ConfigError(file, f"robot.joint_min_deg[{i}]", f"{lo} (max {hi})",
                              "joint_min_deg < joint_max_deg for every joint")
    if not clearance["guard_mm"] > clearance["margin_mm"]:
        raise ConfigError(file, "clearance.guard_mm", f"{clearance['guard_mm']} (margin_mm "
                          f"{clearance['margin_mm']})", "guard_mm > margin_mm: the approach is slowed "
                          "between the two")
    w = control["max_obstacles"]
    gains = arm["gains"] if arm["gains"] is not None else default_arm_gains(w)
    if len(gains) != w:
        raise ConfigError(file, "arm_avoid.gains", count_values(len(gains)),
                          f"{count_values(w)} (control.max_obstacles)")
    rad = math.pi / 180.0
    return ControllerConfig(
        source=file,
        robot_name=robot["name"],
        link_lengths_mm=tuple(robot["link_lengths_mm"]),
        joint_min_rad=tuple(v * rad for v in robot["joint_min_deg"]),
        joint_max_rad=tuple(v * rad for v in robot["joint_max_deg"]),
        joint_speed_max_rad_s=tuple(v * rad for v in robot["joint_speed_max_deg_s"]),
        critical_points_per_link=robot["critical_points_per_link"],
        dt_s=control["dt_s"],
        ee_speed_max_mm_s=control["ee_speed_max_mm_s"],
        dls_lambda_mm2=control["dls_lambda_mm2"],
        point_dls_lambda_mm2=control["point_dls_lambda_mm2"],
        attitude_weight_mm_per_rad=control["attitude_weight_mm_per_rad"],
        max_obstacles=w,
        feedforward=control["feedforward"],
        joint_limit_margin=control["joint_limit_margin"],
        neuron=NeuronParams(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in neuron.items()}),
        theta1=ee["theta1"],
        d0_mm=ee["d0_mm"],
        degenerate_tolerance=ee["degenerate_tolerance"],
        seed=ee["seed"],
        ee_arm_aware=ee["arm_aware"],
        ee_wrap_slack_mm=ee["wrap_slack_mm"],
        ee_unwind=ee["unwind"],
        theta2=arm["theta2"],
        d_beta_mm=arm["d_beta_mm"],
        arm_gains=tuple(gains),
        arm_gain_scale=arm["gain_scale"],
        clearance_margin_mm=clearance["margin_mm"],
        clearance_guard_mm=clearance["guard_mm"],
        clearance_margin_time_s=clearance["margin_time_s"],
        clearance_evade_passes=clearance["evade_passes"],
        supervisor=SupervisorSettings.from_table(supervisor),
        raw=data,
    )


def load_controller(path: str | Path | None = None) -> ControllerConfig:
    """Load and validate a controller file (the shipped default when ``path`` is None)."""
    file = str(path) if path is not None else default_controller_path()
    return parse_controller(read_toml(file), Path(file).name if path is None else file)
