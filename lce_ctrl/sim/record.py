"""Per-step records of a run and the ``states.csv`` they are written to."""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..law.step import Law
from .geometry import arm_clearances, joint_positions


#: steps whose clearances are measured in one batch (bounds the batch's temporary arrays)
CLEARANCE_BATCH = 4096


@dataclass
class Recorder:
    """Collects one row per step; arrays are float64 copies of what the core produced.

    ``clearance[k]`` (one value per obstacle: the smallest distance from its surface to any link,
    negative inside it) is measured when it is first read, for all the steps recorded since in a
    few array operations: the same values as one step at a time (``geometry.arm_clearances``
    does elementwise operations only), and a run's steps cost a few microseconds each instead of
    the dozens of small numpy calls per step that dominated a simulated step.
    """

    law: Law
    t: list[float] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    outputs: list[np.ndarray] = field(default_factory=list)
    object_pose: list[np.ndarray] = field(default_factory=list)
    obstacles: list[list[tuple[np.ndarray, float]]] = field(default_factory=list)
    _clearance: list[np.ndarray] = field(default_factory=list, repr=False)
    #: (step, joint positions) of the steps whose clearances are not measured yet
    _unmeasured: list[tuple[int, np.ndarray]] = field(default_factory=list, repr=False)

    def add(self, t: float, theta: np.ndarray, out: np.ndarray, obj: np.ndarray,
            obstacles: list[tuple[np.ndarray, float]]) -> None:
        theta = np.array(theta, dtype=float)
        self._unmeasured.append((len(self._clearance), joint_positions(self._links, theta)))
        self._clearance.append(np.zeros(0))  # a placeholder until measured
        self.t.append(t)
        self.theta.append(theta)
        self.outputs.append(np.array(out, dtype=float))
        self.object_pose.append(np.array(obj, dtype=float))
        self.obstacles.append([(np.array(p, dtype=float), r) for p, r in obstacles])

    @property
    def clearance(self) -> list[np.ndarray]:
        """Per step: each obstacle's clearance from the arm (mm), measured on first reading."""
        if self._unmeasured:
            self._measure()
        return self._clearance

    def _measure(self) -> None:
        """Clearances of the unmeasured steps, in batches of steps with the same obstacle count."""
        todo, self._unmeasured = self._unmeasured, []
        i = 0
        while i < len(todo):
            n_obs = len(self.obstacles[todo[i][0]])
            j = i
            while j < len(todo) and j - i < CLEARANCE_BATCH and len(self.obstacles[todo[j][0]]) == n_obs:
                j += 1
            steps = [k for k, _ in todo[i:j]]
            joints = np.stack([q for _, q in todo[i:j]])
            centres = np.array([[p[:2] for p, _ in self.obstacles[k]] for k in steps], dtype=float).reshape(
                len(steps), n_obs, 2)
            radii = np.array([[r for _, r in self.obstacles[k]] for k in steps], dtype=float).reshape(
                len(steps), n_obs)
            for k, row in zip(steps, arm_clearances(joints, centres, radii)):
                self._clearance[k] = row
            i = j

    @functools.cached_property
    def _links(self) -> np.ndarray:
        return np.asarray(self.law.cfg.link_lengths_mm, dtype=float)

    def output(self, name: str) -> np.ndarray:
        """steps x size array of one output field."""
        return np.array([o[self.law.outputs.slice(name)] for o in self.outputs])

    def write_csv(self, path: Path) -> None:
        s = self.law.cfg.n_joints
        n_obs = max((len(c) for c in self.clearance), default=0)
        w = self.law.cfg.max_obstacles
        head = (["t_s"] + [f"theta{i+1}_rad" for i in range(s)] + [f"theta_cmd{i+1}_rad" for i in range(s)]
                + ["ee_x_mm", "ee_y_mm", "ee_phi_rad", "obj_x_mm", "obj_y_mm", "obj_phi_rad",
                   "err_x_mm", "err_y_mm", "err_phi_rad", "err_pos_mm", "dx_x_mm", "dx_y_mm", "dx_phi_rad",
                   "f_ee", "d_ee_mm"]
                + [f"vartheta{j+1}" for j in range(w)] + [f"d_arm{j+1}_mm" for j in range(w)]
                + [f"clearance{j+1}_mm" for j in range(n_obs)] + ["clearance_min_mm", "fault_flags"])
        lay = self.law.outputs
        with open(path, "w", newline="") as fh:
            wr = csv.writer(fh, lineterminator="\n")
            wr.writerow(head)
            for k, t in enumerate(self.t):
                o = self.outputs[k]
                err = o[lay.slice("pose_error")]
                clr = self.clearance[k]
                row = ([t] + list(self.theta[k]) + list(o[lay.slice("theta_cmd")]) + list(o[lay.slice("ee_pose")])
                       + list(self.object_pose[k]) + list(err) + [float(np.hypot(err[0], err[1]))]
                       + list(o[lay.slice("dx")]) + list(o[lay.slice("f_ee")]) + list(o[lay.slice("d_ee")])
                       + list(o[lay.slice("vartheta")]) + list(o[lay.slice("d_arm")]) + list(clr)
                       + [float(np.min(clr)) if len(clr) else ""] + [int(o[lay.slice("fault_flags")][0])])
                wr.writerow([f"{v:.9g}" if isinstance(v, float) else v for v in row])
