"""The fig8 first-step tuning of the baseline planners (paper section IV-B).

The paper tunes every compared planner so that its first step is the same,
dX0 = (-20.8 mm, 6.34 mm, 0.03 rad), from the fig8 start (Theta0 = (-10, 10,
10, 10, 0, 20, 20) deg, X_obj = (203 mm, 296 mm, 1.535 rad)). Each planner
module has a ``first_step_tuning(e0, dx0, dt)`` that inverts its own first
step for its gains (exactly where the form allows it, least squares where it
does not: see each module's docstring); this file computes e0 and applies them.

Every one of these planners steps along its error with a positive gain, so the
tuning needs dX0_j / e0_j > 0 on every axis. A robot whose fig8 start error
has another sign than dX0 on some axis (or is zero there) cannot be tuned this
way; that is a :class:`ConfigError` naming the robot file, not a NaN or
negative gain (which would drive the EE away from the object).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..config.controller import ControllerConfig
from ..config.errors import ConfigError

PAPER_FIRST_STEP = (-20.8, 6.34, 0.03)
AXES = ("x", "y", "phi")
FIG8_THETA0_DEG = (-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, 20.0)
FIG8_OBJECT = (203.0, 296.0, 1.535)


def ee_pose(cfg: ControllerConfig, theta: Sequence[float]) -> np.ndarray:
    """(x, y, phi) of the EE for relative joint angles ``theta`` (rad)."""
    phi = np.cumsum(np.asarray(theta, float))
    lengths = np.asarray(cfg.link_lengths_mm)
    return np.array([np.sum(lengths * np.cos(phi)), np.sum(lengths * np.sin(phi)), phi[-1]])


def initial_error(cfg: ControllerConfig, theta0_rad: Sequence[float], obj_pose: Sequence[float]) -> np.ndarray:
    """e0 = X_obj - X(Theta0), the attitude difference wrapped to (-pi, pi] (eq 6-7, planar)."""
    x = ee_pose(cfg, theta0_rad)
    d = obj_pose[2] - x[2]
    return np.array([obj_pose[0] - x[0], obj_pose[1] - x[1], math.atan2(math.sin(d), math.cos(d))])


def fig8_initial_error(cfg: ControllerConfig) -> np.ndarray:
    return initial_error(cfg, np.radians(FIG8_THETA0_DEG), FIG8_OBJECT)


def first_step_tuning(name: str, cfg: ControllerConfig, e0: Sequence[float] | None = None,
                      dx0: Sequence[float] = PAPER_FIRST_STEP) -> dict[str, Any]:
    """Gains of baseline planner ``name`` whose first step from error ``e0`` (default: fig8's) is ``dx0``."""
    from .planners import classical_pid, fixed_clamping, fixed_proportion, sliding_mode, virtual_controller

    mods = {"fixed_proportion": fixed_proportion, "fixed_clamping": fixed_clamping,
            "virtual_controller": virtual_controller, "classical_pid": classical_pid,
            "sliding_mode": sliding_mode}
    if name not in mods:
        raise ValueError(f"planner '{name}' has no first-step tuning (one of {', '.join(mods)})")
    e = fig8_initial_error(cfg) if e0 is None else np.asarray(e0, float)
    dx = np.asarray(dx0, float)
    check_tunable(name, cfg, e, dx)
    return mods[name].first_step_tuning(e, dx, cfg.dt_s)


def check_tunable(name: str, cfg: ControllerConfig, e0: np.ndarray, dx0: np.ndarray) -> None:
    """ConfigError unless dX0_j / e0_j is finite and positive on every axis (see the module docstring)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = dx0 / e0
    bad = [AXES[j] for j in range(3) if not (np.isfinite(ratio[j]) and ratio[j] > 0)]
    if bad:
        found = (f"start error e0 = ({', '.join(f'{v:.4g}' for v in e0)}) against first step dX0 = "
                 f"({', '.join(f'{v:.4g}' for v in dx0)}): not the same sign on {', '.join(bad)}")
        raise ConfigError(cfg.source, "robot (first-step tuning of planner " + repr(name) + ")", found,
                          "a robot whose fig8 start pose (Theta0 = (-10, 10, 10, 10, 0, 20, 20) deg) has an error "
                          "toward the object (203 mm, 296 mm, 1.535 rad) with the paper's first step's signs; "
                          "the baseline planners are tuned to that step, so use the neuron planner for this robot "
                          "or pass e0 and dX0 of matching signs")
