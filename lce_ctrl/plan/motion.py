"""Obstacle motion learned from what a vision host has seen: constant velocity, a circle, or a patrol.

An obstacle's centre is seen at every 20 ms step. From that past alone this module picks, per
obstacle, the simplest of three motions that explains it exactly and extrapolates it:

* **static / constant velocity**: the last step's displacement, continued;
* **circle** (constant angular rate): the last three positions are not collinear; the centre is
  their circumcentre, the rate the angle turned over the last step;
* **patrol** (a segment run back and forth at one speed, reversing at once): the positions are
  collinear and the motion has reversed at least once. The end where it reversed is found exactly
  from the two steps around the reversal (the speed is constant: 2E = s_before + s_after + v dt);
  the other end is the farthest point seen on the other side (a patrol seen from one of its ends,
  as the suite's are, and a guess otherwise). Before its first reversal a patrol is a
  constant-velocity motion, and predicted as one.

It is a prediction, not the truth: a motion that changes its kind, speed or segment is predicted
wrongly until the past shows the change.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

#: positions within this distance (mm) of the line through the others count as collinear
COLLINEAR_MM = 1e-3
#: displacements (mm per step) below this count as standing still
STILL_MM = 1e-6


def _circle(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The circumcentre of three points and the signed angle from p1 to p2 about it (None: collinear)."""
    a, b = p1 - p0, p2 - p0
    d = 2.0 * (a[0] * b[1] - a[1] * b[0])
    if abs(d) < 1e-12:
        return None
    aa, bb = a @ a, b @ b
    c = p0 + np.array([b[1] * aa - a[1] * bb, a[0] * bb - b[0] * aa]) / d
    r1, r2 = p1 - c, p2 - c
    return c, math.atan2(r1[0] * r2[1] - r1[1] * r2[0], r1 @ r2)


def _off_line(points: np.ndarray) -> float:
    """The largest distance (mm) of a point from the line through the first and the last."""
    u = points[-1] - points[0]
    n = float(np.hypot(*u))
    if n < STILL_MM:
        return float(np.max(np.linalg.norm(points - points[0], axis=1)))
    rel = points - points[0]
    return float(np.max(np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0]) / n))


def one_obstacle(seen: np.ndarray, dt: float) -> Callable[[np.ndarray], np.ndarray]:
    """Centres T x 2 at times (s from now) for one obstacle seen at ``seen`` (K x 2, the last is now)."""
    now = seen[-1].astype(float)
    if len(seen) < 2 or np.hypot(*(seen[-1] - seen[-2])) < STILL_MM:
        return lambda tau: np.tile(now, (len(tau), 1))
    step = (seen[-1] - seen[-2]).astype(float)
    if len(seen) >= 3:
        circ = _circle(*(seen[-3:].astype(float)))
        if circ is not None and _off_line(seen[-3:].astype(float)) > COLLINEAR_MM:
            c, turn = circ
            rate = turn / dt

            def rotate(tau: np.ndarray) -> np.ndarray:
                ang = rate * np.asarray(tau, float)
                r = now - c
                cs, sn = np.cos(ang), np.sin(ang)
                return c[None] + np.stack([cs * r[0] - sn * r[1], sn * r[0] + cs * r[1]], axis=1)
            return rotate
    pts = seen.astype(float)
    u = step / np.hypot(*step)
    s = (pts - pts[0]) @ u
    ds = np.diff(s)
    moving = np.abs(ds) > STILL_MM
    speed = float(np.max(np.abs(ds))) / dt
    signs = np.sign(ds[moving])
    flips = np.nonzero(signs[1:] != signs[:-1])[0]
    direction = 1.0 if ds[-1] > 0 else -1.0
    if len(flips) == 0 or _off_line(pts) > COLLINEAR_MM:
        return lambda tau: now[None] + np.asarray(tau, float)[:, None] * (step / dt)[None]
    idx = np.nonzero(moving)[0]
    ends: dict[float, float] = {}
    for f in flips:  # the reversal between moving displacements idx[f] and idx[f + 1]
        k_before, k_after = idx[f], idx[f + 1] + 1  # s indices around the reversal
        sgn = signs[f]  # direction before the reversal: the end is on that side
        e = 0.5 * (s[k_before] + s[k_after] + sgn * speed * dt * (k_after - k_before))
        ends[sgn] = e if sgn not in ends else (max(ends[sgn], e) if sgn > 0 else min(ends[sgn], e))
    hi = ends.get(1.0, float(np.max(s)))
    lo = ends.get(-1.0, float(np.min(s)))
    if hi - lo < STILL_MM:
        return lambda tau: np.tile(now, (len(tau), 1))
    s_now, length = float(s[-1]), hi - lo

    def patrol(tau: np.ndarray) -> np.ndarray:
        # unfold the back-and-forth onto a circle of length 2 * length, phase 0 at lo moving up
        phase0 = (s_now - lo) if direction > 0 else (2 * length - (s_now - lo))
        ph = np.mod(phase0 + speed * np.asarray(tau, float), 2 * length)
        along = np.where(ph <= length, ph, 2 * length - ph) + lo
        return pts[0][None] + along[:, None] * u[None]
    return patrol


def predict(seen: np.ndarray, dt: float) -> Callable[[np.ndarray], np.ndarray]:
    """Centres (T x n x 2) at times ``tau`` s from now, each obstacle by ``one_obstacle``; ``seen`` is
    K x n x 2, the obstacles' centres at the last K steps (the last row is now)."""
    models = [one_obstacle(seen[:, j], dt) for j in range(seen.shape[1])]

    def at(tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, float)
        if not models:
            return np.zeros((len(tau), 0, 2))
        return np.stack([m(tau) for m in models], axis=1)
    return at


#: ghosts of a constant-velocity mover: reversals this many seconds from now
GHOST_REVERSALS_S = (0.0, 0.1, 0.2, 0.3, 0.4)
#: how far ahead (s) the ghosts count; after that they are taken out of the way
GHOST_HORIZON_S = 0.6
FAR_MM = 1e6


def ghosts(seen: np.ndarray, dt: float, reversals: tuple[float, ...] = GHOST_REVERSALS_S,
           horizon: float = GHOST_HORIZON_S) -> tuple[Callable[[np.ndarray], np.ndarray], list[int]]:
    """Hedges for movers the model predicts at constant velocity (a patrol before its first reversal
    looks like one): for each, copies that reverse ``reversals`` s from now and come back at the same
    speed, counted only ``horizon`` s ahead (farther, a replan has seen what happened).

    Returns (centres of the ghosts, T x g x 2 at times from now; the index of the obstacle each
    ghost copies)."""
    owners: list[int] = []
    paths: list[Callable[[np.ndarray], np.ndarray]] = []
    for j in range(seen.shape[1]):
        s = seen[:, j].astype(float)
        if len(s) < 2 or np.hypot(*(s[-1] - s[-2])) < STILL_MM:
            continue
        if len(s) >= 3 and _circle(*s[-3:]) is not None and _off_line(s[-3:]) > COLLINEAR_MM:
            continue
        u = s - s[0]
        ds = np.diff(u @ ((s[-1] - s[-2]) / np.hypot(*(s[-1] - s[-2]))))
        sg = np.sign(ds[np.abs(ds) > STILL_MM])
        if len(sg) and np.any(sg[1:] != sg[:-1]):
            continue  # a patrol that has reversed: its model is exact
        vel = (s[-1] - s[-2]) / dt
        now = s[-1]
        for tr in reversals:
            def path(tau: np.ndarray, tr: float = tr, vel: np.ndarray = vel, now: np.ndarray = now) -> np.ndarray:
                tau = np.asarray(tau, float)
                along = np.where(tau <= tr, tau, 2 * tr - tau)
                p = now[None] + along[:, None] * vel[None]
                return np.where((tau <= horizon)[:, None], p, FAR_MM)
            paths.append(path)
            owners.append(j)

    def at(tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, float)
        if not paths:
            return np.zeros((len(tau), 0, 2))
        return np.stack([p(tau) for p in paths], axis=1)
    return at, owners
