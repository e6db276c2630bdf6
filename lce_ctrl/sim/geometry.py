"""Numeric (numpy float64) kinematics and clearances, for metrics and plots only."""

from __future__ import annotations

import numpy as np


def joint_positions(link_lengths: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(s + 1) x 2 joint positions, base first, for relative joint angles ``theta``.

    Each joint is the running sum of the links' (l cos phi, l sin phi), phi the running sum of
    the angles (the forward kinematics of eq 1). Written into one array: the simulator calls this
    every step."""
    phi = np.cumsum(theta)
    out = np.zeros((len(phi) + 1, 2))
    np.cumsum(link_lengths * np.cos(phi), out=out[1:, 0])
    np.cumsum(link_lengths * np.sin(phi), out=out[1:, 1])
    return out


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from point p (2,) to each segment a[i]-b[i] (n x 2)."""
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    closest = a + t[:, None] * ab
    return np.linalg.norm(p - closest, axis=1)


def arm_clearance(joints: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Smallest distance from the obstacle's surface to any link segment (and so the EE)."""
    return float(np.min(point_segment_distance(centre, joints[:-1], joints[1:])) - radius)


def arm_clearances(joints: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """:func:`arm_clearance` of K obstacles at once, the same values: joints (..., s + 1, 2),
    centres (..., K, 2), radii (..., K) -> (..., K), over any leading (e.g. step) dimensions."""
    joints = np.asarray(joints, dtype=float)
    lead = joints.shape[:-2]
    centres = np.asarray(centres, dtype=float).reshape(lead + (-1, 2))
    if centres.shape[-2] == 0:
        return np.zeros(lead + (0,))
    dist = points_segments_distance(centres, joints[..., :-1, :], joints[..., 1:, :])
    return dist.min(axis=-2) - np.asarray(radii, dtype=float).reshape(lead + (-1,))


def points_segments_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each of K points (..., K, 2) to each of N segments a[n]-b[n] (..., N, 2): (..., N, K).

    :func:`point_segment_distance`'s operations in its order (component sums of two products, the
    clipped projection, the root of a sum of two squares), elementwise on N x K arrays, so every
    entry, and every entry of a batch over leading dimensions, is that function's value. The
    recorder measures every obstacle at every step with it, and the hold search thousands of
    postures against every sample of an obstacle's path."""
    points, a, b = (np.asarray(v, dtype=float) for v in (points, a, b))
    ax, ay = a[..., :, 0, None], a[..., :, 1, None]                      # ... x N x 1
    abx, aby = b[..., :, 0, None] - ax, b[..., :, 1, None] - ay
    px, py = points[..., None, :, 0], points[..., None, :, 1]            # ... x 1 x K
    t = np.clip(((px - ax) * abx + (py - ay) * aby) / np.maximum(abx * abx + aby * aby, 1e-12), 0.0, 1.0)
    dx, dy = px - (ax + t * abx), py - (ay + t * aby)
    return np.sqrt(dx * dx + dy * dy)


def winding_number(polygon: np.ndarray, point: np.ndarray) -> int:
    """How many times the closed polygon (n x 2, last vertex joined to the first) turns around
    ``point``, counter-clockwise positive; 0 when the point is outside."""
    rel = np.asarray(polygon, float) - np.asarray(point, float)
    nxt = np.roll(rel, -1, axis=0)
    cross = rel[:, 0] * nxt[:, 1] - rel[:, 1] * nxt[:, 0]
    dot = np.einsum("ij,ij->i", rel, nxt)
    return int(round(float(np.sum(np.arctan2(cross, dot))) / (2.0 * np.pi)))
