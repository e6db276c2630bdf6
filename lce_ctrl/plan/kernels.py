"""The route planner's two hot loops in C: the arm's joint positions and its clearance, for a batch.

``route.search`` and the supervisor's rollouts spend most of their time in these two
functions on batches of up to tens of thousands of configurations, where numpy's
one-array-per-operation passes make a dozen temporaries of K x links x obstacles each. The C
loops here compute the same IEEE operations in the same order (``-ffp-contract=off``, no fast
math; the minima propagate NaN as numpy's do), so they return the very bits of the numpy
definitions in ``route.py`` (``tests/test_route_kernels.py`` checks it on random and degenerate
batches); only the time changes. The sines and cosines stay numpy's.

Host-only double-precision helpers of the vision-host planner, not firmware: built once per
compiler into the core cache (``core.cbuild``). Without a C compiler, or with
``LCE_ROUTE_KERNELS=numpy``, the numpy definitions run instead (the same values, slower);
``LCE_ROUTE_KERNELS=c`` is what unset means, and any other value is an error.
"""

from __future__ import annotations

import ctypes
import os

import numpy as np

SOURCE = r"""
/* lce-ctrl route planner kernels (host, double precision): see lce_ctrl/plan/kernels.py. */
#include <math.h>
#include <stddef.h>

/* pts[i][0] = 0; pts[i][j + 1] = pts[i][j] + links[j] * (c, s)[i][j]: numpy's cumsum of the products */
void lce_route_points(long k, long s, const double *links, const double *c, const double *sn, double *pts)
{
    long i, j;
    for (i = 0; i < k; ++i) {
        const double *ci = c + i * s, *si = sn + i * s;
        double *p = pts + i * (s + 1) * 2;
        double x = 0.0, y = 0.0;
        p[0] = 0.0;
        p[1] = 0.0;
        for (j = 0; j < s; ++j) {
            x = x + links[j] * ci[j];
            y = y + links[j] * si[j];
            p[2 * (j + 1)] = x;
            p[2 * (j + 1) + 1] = y;
        }
    }
}

/* out[i] = min over obstacles o of (sqrt(min over links of |closest point - centre|^2) - radii[o]),
   the centres of row i being centres[index ? index[i] : i] (n x 2). numpy's min gives NaN when any
   value is NaN: the loops take plain minima (no branch to mispredict) and a flag of NaNs seen. */
#define LCE_ROUTE_MAX_LINKS 64
int lce_route_chain_clearance(long k, long s, long n, const double *pts, const double *centres,
                              const long *index, const double *radii, double *out)
{
    long i, j, o;
    double ax[LCE_ROUTE_MAX_LINKS], ay[LCE_ROUTE_MAX_LINKS], bx[LCE_ROUTE_MAX_LINKS], by[LCE_ROUTE_MAX_LINKS];
    double len2[LCE_ROUTE_MAX_LINKS];
    if (s > LCE_ROUTE_MAX_LINKS) return -1;
    for (i = 0; i < k; ++i) {
        const double *p = pts + i * (s + 1) * 2;
        const double *cen = centres + (index ? index[i] : i) * n * 2;
        double best = HUGE_VAL;
        int nan_seen = 0;
        for (j = 0; j < s; ++j) {
            double l2;
            ax[j] = p[2 * j];
            ay[j] = p[2 * j + 1];
            bx[j] = p[2 * j + 2] - ax[j];
            by[j] = p[2 * j + 3] - ay[j];
            l2 = bx[j] * bx[j] + by[j] * by[j];
            nan_seen |= l2 != l2;
            len2[j] = l2 < 1e-12 ? 1e-12 : l2;           /* np.maximum(., 1e-12) (NaN: flagged) */
        }
        for (o = 0; o < n; ++o) {
            double cx = cen[2 * o], cy = cen[2 * o + 1], near = HUGE_VAL, d;
            for (j = 0; j < s; ++j) {
                double rx = cx - ax[j], ry = cy - ay[j];
                double t = (rx * bx[j] + ry * by[j]) / len2[j];
                double dx, dy, d2;
                t = t < 0.0 ? 0.0 : t;                       /* np.clip(., 0, 1) */
                t = t > 1.0 ? 1.0 : t;
                dx = rx - t * bx[j];
                dy = ry - t * by[j];
                d2 = dx * dx + dy * dy;
                nan_seen |= d2 != d2;
                near = d2 < near ? d2 : near;
            }
            d = sqrt(near) - radii[o];
            nan_seen |= d != d;
            best = d < best ? d : best;
        }
        out[i] = nan_seen ? (double)NAN : best;
    }
    return 0;
}
"""

#: numpy's integer of C's long (the index array's element)
_LONG = np.dtype(f"i{ctypes.sizeof(ctypes.c_long)}")
_lib: ctypes.CDLL | None = None
_tried = False
#: why the kernels did not build (None: built, or not tried yet); the numpy definitions run meanwhile
build_error: str | None = None


#: what ``LCE_ROUTE_KERNELS`` may say: "c" (or unset, or blank) compiles the kernels, "numpy" switches them off
CHOICES = ("c", "numpy")


def numpy_requested() -> bool:
    """True when ``LCE_ROUTE_KERNELS=numpy``; another value than the two choices is an error, not a silent "c"."""
    if "LCE_ROUTE_KERNELS" not in os.environ:  # (asked on every call: a membership test is cheap)
        return False
    value = os.environ["LCE_ROUTE_KERNELS"].strip().lower()
    if value not in CHOICES + ("",):
        from ..core.cbuild import CoreBuildError

        raise CoreBuildError(f"LCE_ROUTE_KERNELS={os.environ['LCE_ROUTE_KERNELS']!r}: expected 'numpy' (the route "
                             "search's numpy definitions) or 'c' (its compiled kernels, the same values; also "
                             "what unset means)")
    return value == "numpy"


def library() -> ctypes.CDLL | None:
    """The compiled kernels, or None (no C compiler, a failed build, or ``LCE_ROUTE_KERNELS=numpy``)."""
    global _lib, _tried, build_error
    if numpy_requested():  # asked on every call, so that the switch works at any time
        return None
    if not _tried:
        _tried = True
        from ..core.cbuild import CoreBuildError, build_library

        try:
            # -O2 for two small loops (the core's -Os is for its 90 KB of straight-line code);
            # -fno-math-errno: sqrt inline, no libm call (it changes no value)
            path = build_library({"route_kernels.c": SOURCE}, ("-O2", "-fno-math-errno"))
            lib = ctypes.CDLL(str(path))
        except (CoreBuildError, OSError) as exc:
            build_error = str(exc)
            return None
        # raw addresses (c_void_p): numpy's data_as took about 20 us per array, more than a small batch's loop
        ptr, size = ctypes.c_void_p, ctypes.c_long
        lib.lce_route_points.argtypes = [size, size, ptr, ptr, ptr, ptr]
        lib.lce_route_points.restype = None
        lib.lce_route_chain_clearance.argtypes = [size, size, size, ptr, ptr, ptr, ptr, ptr]
        lib.lce_route_chain_clearance.restype = ctypes.c_int
        _lib = lib
    return _lib


def _p(a: np.ndarray) -> int:
    """The address of a C-contiguous array's first element."""
    return a.ctypes.data


def points(lib: ctypes.CDLL, links: np.ndarray, cos_phi: np.ndarray, sin_phi: np.ndarray) -> np.ndarray:
    """K x (s + 1) x 2 joint positions from the absolute link angles' cosines and sines (K x s)."""
    c = np.ascontiguousarray(cos_phi, dtype=np.float64)
    s = np.ascontiguousarray(sin_phi, dtype=np.float64)
    lk = np.ascontiguousarray(links, dtype=np.float64)
    k, n = c.shape
    out = np.empty((k, n + 1, 2))
    lib.lce_route_points(k, n, _p(lk), _p(c), _p(s), _p(out))
    return out


def chain_clearance(lib: ctypes.CDLL, pts: np.ndarray, centres: np.ndarray, radii: np.ndarray,
                    index: np.ndarray | None = None) -> np.ndarray:
    """Per row i: the chain pts[i]'s smallest link-to-surface distance to the circles centres[index[i]]
    (or centres[i] without ``index``), radii n."""
    p = np.ascontiguousarray(pts, dtype=np.float64)
    cen = np.ascontiguousarray(centres, dtype=np.float64)
    r = np.ascontiguousarray(radii, dtype=np.float64)
    k, links = p.shape[0], p.shape[1] - 1
    n = cen.shape[1]
    if n == 0:  # (numpy's min over no obstacle raises too: a caller asks only with obstacles)
        raise ValueError("chain_clearance of no obstacle")
    out = np.empty(k)
    if index is None:
        if cen.shape[0] != k:
            raise ValueError(f"{cen.shape[0]} rows of centres for {k} chains")
        idx = None
    else:
        idx_arr = np.ascontiguousarray(index, dtype=_LONG)
        if idx_arr.shape != (k,) or (k and (idx_arr.min() < 0 or idx_arr.max() >= cen.shape[0])):
            raise IndexError(f"centre rows {index!r} for {k} chains of {cen.shape[0]} rows")
        idx = _p(idx_arr)
    if k == 0:
        return out
    if lib.lce_route_chain_clearance(k, links, n, _p(p), _p(cen), idx, _p(r), _p(out)) != 0:
        raise ValueError(f"chain_clearance of {links} links: the C kernel takes at most 64")
    return out
