"""Numeric (numpy float64) kinematics and clearances, for metrics and plots only."""

from __future__ import annotations

import numpy as np


def joint_positions(link_lengths: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(s + 1) x 2 joint positions, base first, for relative joint angles ``theta``."""
    phi = np.cumsum(theta)
    steps = np.c_[link_lengths * np.cos(phi), link_lengths * np.sin(phi)]
    return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from point p (2,) to each segment a[i]-b[i] (n x 2)."""
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    closest = a + t[:, None] * ab
    return np.linalg.norm(p - closest, axis=1)


def arm_clearance(joints: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Smallest distance from the obstacle's surface to any link segment (and so the EE)."""
    return float(np.min(point_segment_distance(centre, joints[:-1], joints[1:])) - radius)


def points_segments_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each of K points (K x 2) to each of N segments a[n]-b[n] (N x 2): N x K."""
    ab = b - a
    rel = points[None, :, :] - a[:, None, :]
    t = np.einsum("nkd,nd->nk", rel, ab) / np.maximum(np.einsum("nd,nd->n", ab, ab), 1e-12)[:, None]
    t = np.clip(t, 0.0, 1.0)
    closest = a[:, None, :] + t[..., None] * ab[:, None, :]
    return np.linalg.norm(points[None, :, :] - closest, axis=2)


def winding_number(polygon: np.ndarray, point: np.ndarray) -> int:
    """How many times the closed polygon (n x 2, last vertex joined to the first) turns around
    ``point``, counter-clockwise positive; 0 when the point is outside."""
    rel = np.asarray(polygon, float) - np.asarray(point, float)
    nxt = np.roll(rel, -1, axis=0)
    cross = rel[:, 0] * nxt[:, 1] - rel[:, 1] * nxt[:, 0]
    dot = np.einsum("ij,ij->i", rel, nxt)
    return int(round(float(np.sum(np.arctan2(cross, dot))) / (2.0 * np.pi)))
