"""Attitude error, eq (6)-(7).

The general form takes rotation matrices: R(f, psi) = R_E^T R_T (eq 6), the
axis-angle (f, psi) of that rotation, and the error R_E (f psi) expressed in
the base frame (eq 7). For a planar arm every rotation is about z, and the
error reduces to the signed angle from the EE direction u_E = (cos phi,
sin phi) to the target direction u_T: ``atan2(u_E x u_T, u_E . u_T)``, which
is already wrapped to (-pi, pi]. The law uses the planar form; the rotation
form is kept for a spatial chain and tested to agree with it.
"""

from __future__ import annotations

import math

import casadi as ca


def planar_attitude_error(u_ee: ca.SX, u_target: ca.SX) -> ca.SX:
    """Signed angle (rad) rotating unit vector ``u_ee`` onto ``u_target`` (eq 6-7, planar)."""
    cross = u_ee[0] * u_target[1] - u_ee[1] * u_target[0]
    dot = u_ee[0] * u_target[0] + u_ee[1] * u_target[1]
    return ca.atan2(cross, dot)


def wrap_pi(a: ca.SX) -> ca.SX:
    """``a`` in [-2 pi, 2 pi] wrapped to [-pi, pi] by one 2 pi step (two selects, no atan2)."""
    two_pi = 2 * math.pi
    return a - ca.if_else(a > math.pi, two_pi, 0) + ca.if_else(a < -math.pi, two_pi, 0)


def rotation_attitude_error(r_ee: ca.SX, r_target: ca.SX) -> ca.SX:
    """Eq (6)-(7) with 3 x 3 rotation matrices: returns R_E (f psi), a 3-vector in the base frame.

    psi = acos((trace(R) - 1) / 2) and f from the skew part of R = R_E^T R_T.
    Valid away from psi = pi (where the axis is ambiguous).
    """
    r = r_ee.T @ r_target
    skew = ca.vertcat(r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1])
    sin_psi = 0.5 * ca.norm_2(skew)
    cos_psi = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1)
    psi = ca.atan2(sin_psi, cos_psi)
    axis = skew / ca.fmax(2 * sin_psi, 1e-12)
    return r_ee @ (axis * psi)
