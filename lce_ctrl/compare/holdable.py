"""Can a goal pose be held at all? The best clearance of any static arm configuration.

The randomized suite counts a scene as a success when the EE reaches the
object's final pose and holds it to the end without a collision. A scene in
which every configuration that reaches that pose is crossed by an obstacle's
sweep during the hold tests no controller: each of them must fail. This
module measures that, so the suite can draw such scenes again.

For a planar chain of s >= 3 links and a goal pose (x, y, phi): the first
s - 3 joints are sampled (uniformly within their limits); the last link then
fixes the wrist w = (x, y) - l_s (cos phi, sin phi), links s - 2 and s - 1 reach
it as a two-link arm (both elbow solutions, law of cosines), and the last
joint closes the attitude. Samples outside the joint limits or out of reach
are dropped. The result is the largest, over the samples, of the smallest
distance from any link segment to any obstacle surface over the sampled
obstacle positions: > 0 means some static configuration clears every
obstacle during the whole hold; it is a lower bound (a finite sample, and an
arm may also dodge while holding), so the suite's test is conservative.
Goals near full reach are sampled sparsely (the first joints must then be
nearly straight), and may come out as unreachable; the suite's object ring
(200-480 mm of a 616 mm arm) stays clear of that.
"""

from __future__ import annotations

import numpy as np

from ..sim.geometry import points_segments_distance


def hold_configurations(goal: np.ndarray, obstacles: list[tuple[np.ndarray, float]],
                        link_lengths: np.ndarray, joint_min: np.ndarray, joint_max: np.ndarray,
                        rng: np.random.Generator, samples: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """The sampled static configurations that reach ``goal``, and the clearance (mm) each keeps.

    Returns (joint angles N x s in rad, clearance N): the configurations within
    the joint limits (N may be 0), and per configuration the smallest distance
    of any link to any obstacle surface over ``obstacles``' positions
    (+inf without obstacles).
    """
    links = np.asarray(link_lengths, float)
    lo, hi = np.asarray(joint_min, float), np.asarray(joint_max, float)
    s = len(links)
    if s < 3:
        raise ValueError(f"hold_configurations needs a chain of at least 3 links (got {s})")
    x, y, phi = (float(v) for v in goal[:3])
    free = s - 3
    th = rng.uniform(lo[:free], hi[:free], size=(samples, free))
    heading = np.cumsum(th, axis=1)
    joints = np.zeros((samples, s + 1, 2))
    for k in range(free):
        joints[:, k + 1] = joints[:, k] + links[k] * np.c_[np.cos(heading[:, k]), np.sin(heading[:, k])]
    wrist = np.array([x, y]) - links[-1] * np.array([np.cos(phi), np.sin(phi)])
    l1, l2 = links[s - 3], links[s - 2]
    d = wrist - joints[:, free]
    r = np.linalg.norm(d, axis=1)
    reach = (r <= l1 + l2) & (r >= abs(l1 - l2))
    configs, clearances = [np.zeros((0, s))], [np.zeros(0)]
    for elbow in (1.0, -1.0):
        cos_a = np.clip((r ** 2 + l1 ** 2 - l2 ** 2) / (2 * l1 * np.maximum(r, 1e-9)), -1.0, 1.0)
        h1 = np.arctan2(d[:, 1], d[:, 0]) + elbow * np.arccos(cos_a)
        elbow_pt = joints[:, free] + l1 * np.c_[np.cos(h1), np.sin(h1)]
        h2 = np.arctan2(wrist[1] - elbow_pt[:, 1], wrist[0] - elbow_pt[:, 0])
        headings = np.c_[heading, h1, h2, np.full(samples, phi)] if free else np.c_[h1, h2, np.full(samples, phi)]
        rel = np.diff(np.c_[np.zeros(samples), headings], axis=1)
        rel[:, free:] = (rel[:, free:] + np.pi) % (2 * np.pi) - np.pi
        ok = reach & np.all((rel >= lo) & (rel <= hi), axis=1)
        if not ok.any():
            continue
        q = joints[ok].copy()
        q[:, s - 2] = elbow_pt[ok]
        q[:, s - 1] = wrist
        q[:, s] = (x, y)
        clear = np.full(int(ok.sum()), np.inf)
        for positions, radius in obstacles:
            for k in range(s):
                clear = np.minimum(clear, points_segments_distance(positions, q[:, k], q[:, k + 1]).min(axis=1) - radius)
        configs.append(rel[ok])
        clearances.append(clear)
    return np.concatenate(configs), np.concatenate(clearances)


def best_hold_clearance(goal: np.ndarray, obstacles: list[tuple[np.ndarray, float]],
                        link_lengths: np.ndarray, joint_min: np.ndarray, joint_max: np.ndarray,
                        rng: np.random.Generator, samples: int = 4000) -> float:
    """Largest clearance (mm) a static configuration reaching ``goal`` keeps from ``obstacles``.

    ``obstacles``: (positions K x 2 over the hold window, radius) per obstacle.
    Returns ``-inf`` when no sampled configuration reaches the goal within the
    joint limits, ``+inf`` when it is reachable and there are no obstacles.
    """
    if len(link_lengths) < 3:
        raise ValueError(f"best_hold_clearance needs a chain of at least 3 links (got {len(link_lengths)})")
    _, clear = hold_configurations(goal, obstacles, link_lengths, joint_min, joint_max, rng, samples)
    return float(clear.max()) if clear.size else -np.inf
