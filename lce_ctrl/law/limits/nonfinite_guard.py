"""Non-finite guard: any NaN / inf in the inputs, state or results -> hold the last command.

A block of values is finite iff s = sum_i (1e-30 x_i) is: an inf or NaN
anywhere makes s inf or NaN, while finite values (|x| <= FLT_MAX) scale to
at most 3.4e8 each, so the sum cannot overflow. One comparison |s| <= FLT_MAX
then decides (false for inf, and for NaN, since every comparison with NaN is
false). That costs a multiply and an add per value instead of an abs, a
compare and a select. "Finite" is in the core's own precision: 1e39 is inf
in the float32 cores (and held) but finite for the double casadi64 core
(where "finite" means |x| <= FLT_MAX / 1e-30, about 3.4e68: larger values
are held there too). The
guard selects with ``if_else``, which exports as a select (never 0 * NaN), so
no NaN ever reaches an output.
"""

from __future__ import annotations

import casadi as ca

FLT_MAX = 3.4028234663852886e38


SCALE = 1e-30


def all_finite(v: ca.SX) -> ca.SX:
    """1 if every element of ``v`` is finite, else 0 (one scaled sum, one comparison)."""
    total = ca.SX(0)
    for i in range(v.numel()):
        total = total + SCALE * v[i]
    return ca.fabs(total) <= FLT_MAX


def hold_if(ok: ca.SX, value: ca.SX, fallback: ca.SX) -> ca.SX:
    """``value`` where ``ok``, else ``fallback``, element-wise (a select: never 0 * NaN).

    Callers pass an ``ok`` that covers ``value`` itself (the step checks the
    command, the next state, dX and the diagnostics it reports), so no NaN
    passes a select.
    """
    return ca.if_else(ok, ca.SX(value), fallback)
