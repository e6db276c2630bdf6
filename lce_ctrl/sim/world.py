"""The scenario as the controller sees it: object and obstacles sampled each step.

Velocities are position differences over dT (Remark 2), as a camera-based
system would estimate them; the first step reports zero velocity.
"""

from __future__ import annotations

import numpy as np

from ..config.scenario import Scenario, Trajectory
from .inputs import ObstacleSample

#: control steps sampled per table (:meth:`World.at_step`): an hour-long run is 180,000 steps
STEP_TABLE = 1000


def _table(traj: Trajectory, ts: np.ndarray) -> np.ndarray:
    """``traj.at(t)`` for every t of ``ts``: ``at_many``'s array operations, which give the same values,
    except for a circle, whose sin and cos stay the scalar ones of ``at``."""
    if traj.motion == "circle":
        return np.array([traj.at(float(t)) for t in ts])
    return traj.at_many(ts)


class World:
    def __init__(self, scenario: Scenario, dt: float) -> None:
        self.scenario, self.dt = scenario, dt
        self._block: int | None = None
        self._rows: list[tuple[np.ndarray, np.ndarray, list[ObstacleSample]]] = []

    def object_pose(self, t: float) -> np.ndarray:
        return self.scenario.object.at(t)

    def object_velocity(self, t: float) -> np.ndarray:
        if t <= 0.0:
            return np.zeros(3)
        return (self.object_pose(t) - self.object_pose(t - self.dt)) / self.dt

    def obstacles(self, t: float) -> list[ObstacleSample]:
        out = []
        for spec in self.scenario.obstacles:
            pos = spec.trajectory.at(t)[:2]
            vel = np.zeros(2) if t <= 0.0 else (pos - spec.trajectory.at(t - self.dt)[:2]) / self.dt
            out.append(ObstacleSample(pos, vel, spec.radius_mm))
        return out

    def at_step(self, p: int) -> tuple[np.ndarray, np.ndarray, list[ObstacleSample]]:
        """What the controller sees at control step p (t = p dt): the object's pose and velocity and
        the obstacles, the values of :meth:`object_pose`, :meth:`object_velocity` and :meth:`obstacles`
        at that t, from tables of :data:`STEP_TABLE` steps (the simulator's loop: a few array
        operations per table instead of a dozen small ones per step)."""
        block = p // STEP_TABLE
        if block != self._block:
            self._fill(block)
        return self._rows[p - block * STEP_TABLE]

    def _fill(self, block: int) -> None:
        dt = self.dt
        ts = np.arange(block * STEP_TABLE, (block + 1) * STEP_TABLE) * dt
        moving = ts > 0.0

        def sampled(traj: Trajectory, n: int) -> tuple[np.ndarray, np.ndarray]:
            pos = _table(traj, ts)[:, :n]
            vel = np.zeros_like(pos)
            vel[moving] = (pos[moving] - _table(traj, ts[moving] - dt)[:, :n]) / dt
            return pos, vel

        obj, obj_vel = sampled(self.scenario.object, 3)
        obs = [(sampled(s.trajectory, 2), s.radius_mm) for s in self.scenario.obstacles]
        self._rows = [(obj[k], obj_vel[k], [ObstacleSample(pv[0][k], pv[1][k], r) for pv, r in obs])
                      for k in range(len(ts))]
        self._block = block
