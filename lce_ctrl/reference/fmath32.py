"""Deterministic float32 math, bit-identical to ``codegen/runtime/lce_math.c``.

Every function performs exactly the float32 operations of its C twin, in the
same order: + - * /, unary minus, comparisons and selects (``np.where``), no
fused operations, no float64 intermediates, no libm.  The functions accept
scalars or arrays (converted to float32) and are vectorised elementwise; a
0-d input gives an ``np.float32`` scalar.  Results agree with the C bit for
bit (all NaNs are considered equal) on any IEEE-754 host that rounds to
nearest-even and keeps denormals.

Semantics (see also the header comment of ``lce_math.h``):

``sqrt``   <= 1 ULP; sqrt(+0)=+0, sqrt(-0)=-0, sqrt(x<0)=NaN, sqrt(+inf)=+inf.
``sin``, ``cos``  sin(+-0)=+-0, sin/cos(+-inf)=NaN; accurate for |x| <= 1e4,
           finite with |result| <= 1 for every finite x.
``tanh``   tanh(+-0)=+-0, tanh(+-inf)=+-1, exactly +-1 for |x| >= 9.011.
``exp``    exp(+inf)=+inf (overflow for x > 88.7228), exp(-inf)=+0
           (gradual underflow, +0 for x < -103.97).
``atan2``  atan2(y, x) with the C99 special cases, except atan2(+-0, -0)
           which returns +-0 (C99: +-pi).
``floor``  exact for every float; keeps -0; |x| >= 2^23, inf, NaN unchanged.
``fabs``   fabs(-0)=+0.
``fmin``, ``fmax``  C99: a NaN operand is ignored (NaN only if both are NaN);
           for equal operands (including -0 vs +0) the second one is returned.
``sign``   -1, +1, or x itself for +-0 and NaN.

``OP_COSTS`` gives, per function, the primitive operations one call performs
(``add`` includes subtraction and unary minus; ``select`` is ``c ? a : b``);
``FUNCTIONS`` maps the short name to ``(numpy callable, C name, arity)``.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = [
    "sqrt", "sin", "cos", "tanh", "atan2", "exp", "floor", "fabs", "fmin",
    "fmax", "sign", "OP_COSTS", "FUNCTIONS", "CONSTANTS",
]

_where = np.where

#: every float constant used (hex literal as written in lce_math.c -> value)
CONSTANTS: dict[str, np.float32] = {}


def _h(lit: str) -> np.float32:
    """Exact float32 from a C99 hex float literal (without the ``f``)."""
    v = float.fromhex(lit)
    f = np.float32(v)
    if float(f) != v:  # pragma: no cover - guards against typos
        raise ValueError(f"{lit} is not exactly representable in float32")
    CONSTANTS[lit] = f
    return f


def _f32(x):
    """Convert an argument to a float32 array (subclasses are preserved)."""
    return np.asanyarray(x, dtype=np.float32)


def _vectorised(fn):
    @functools.wraps(fn)
    def wrapper(*args):
        with np.errstate(all="ignore"):
            out = fn(*[_f32(a) for a in args])
        if isinstance(out, np.ndarray) and out.ndim == 0 and type(out) is np.ndarray:
            return out[()]
        return out
    return wrapper


_ZERO = _h("0x0p+0")
_ONE = _h("0x1p+0")
_HALF = _h("0x1p-1")
_FLT_MAX = _h("0x1.fffffep+127")
_INF = np.float32(np.inf)
_NAN = np.float32(np.nan)
_M23 = _h("0x1p+23")
_M23H = _h("0x1.8p+23")


# ----------------------------------------------------------------- fabs
def _fabs(x):
    return _where(x <= _ZERO, _ZERO - x, x)


@_vectorised
def fabs(x):
    """|x|; fabs(-0) = +0, NaN -> NaN."""
    return _fabs(x)


# ------------------------------------------------------------ fmin/fmax
@_vectorised
def fmin(x, y):
    """C99 fmin: NaN operands are ignored; equal operands return y."""
    r = _where(x < y, x, y)
    return _where(y >= y, r, x)


@_vectorised
def fmax(x, y):
    """C99 fmax: NaN operands are ignored; equal operands return y."""
    r = _where(x > y, x, y)
    return _where(y >= y, r, x)


# ----------------------------------------------------------------- sign
_MONE = _h("-0x1p+0")


@_vectorised
def sign(x):
    """-1 for x < 0, +1 for x > 0, x itself for +-0 and NaN."""
    r = _where(x < _ZERO, _MONE, x)
    return _where(x > _ZERO, _ONE, r)


# ---------------------------------------------------------------- floor
_MM23 = _h("-0x1p+23")


@_vectorised
def floor(x):
    """Exact floor for every float32; floor(-0) = -0; |x| >= 2^23, inf, NaN -> x."""
    ax = _fabs(x)
    m = _where(x < _ZERO, _MM23, _M23)
    r = (x + m) - m
    r = _where(r > x, r - _ONE, r)
    r = _where(ax > _ZERO, r, x)
    return _where(ax < _M23, r, x)


# ----------------------------------------------------------------- sqrt
# Range reduction m = x * 4^-e into [1/4, 1), s = 2^e, all exact: seven levels, each scaling
# down (m >= hi) or up (m < lo), never both. (hi, factor on m, factor on s, lo, factor on m,
# factor on s) in execution order; denormals need the 4^32 step up twice, the last step down
# takes [1, 4) to [1/4, 1).
_SQRT_LEVELS = [
    ("0x1p+64", "0x1p-64", "0x1p+32", "0x1p-64", "0x1p+64", "0x1p-32"),
    ("0x1p+32", "0x1p-32", "0x1p+16", "0x1p-64", "0x1p+64", "0x1p-32"),
    ("0x1p+16", "0x1p-16", "0x1p+8", "0x1p-32", "0x1p+32", "0x1p-16"),
    ("0x1p+8", "0x1p-8", "0x1p+4", "0x1p-16", "0x1p+16", "0x1p-8"),
    ("0x1p+4", "0x1p-4", "0x1p+2", "0x1p-8", "0x1p+8", "0x1p-4"),
    ("0x1p+2", "0x1p-2", "0x1p+1", "0x1p-4", "0x1p+4", "0x1p-2"),
    ("0x1p+0", "0x1p-2", "0x1p+1", "0x1p-2", "0x1p+2", "0x1p-1"),
]
_SQRT_LEVELS = [tuple(_h(v) for v in level) for level in _SQRT_LEVELS]
_RS3 = _h("-0x1.380f5p+1")
_RS2 = _h("0x1.8ea862p+2")
_RS1 = _h("-0x1.7a43aep+2")
_RS0 = _h("0x1.8e5f64p+1")
_THREEHALF = _h("0x1.8p+0")


def _sqrt_reduce(x):
    """(m, s) with m = x / s^2 in [1/4, 1) and s a power of two, exactly, for finite x > 0."""
    m = x
    s = np.ones_like(x)
    for hi, fm_hi, fs_hi, lo, fm_lo, fs_lo in _SQRT_LEVELS:
        down = m >= hi
        up = m < lo
        m = m * _where(down, fm_hi, _where(up, fm_lo, _ONE))
        s = s * _where(down, fs_hi, _where(up, fs_lo, _ONE))
    return m, s


@_vectorised
def sqrt(x):
    """sqrt, <= 1 ULP; sqrt(+-0) = +-0, sqrt(x<0) = NaN, sqrt(+inf) = +inf."""
    m, s = _sqrt_reduce(x)
    y = _RS3
    y = y * m + _RS2
    y = y * m + _RS1
    y = y * m + _RS0
    hm = _HALF * m
    y = y * (_THREEHALF - (hm * y) * y)
    y = y * (_THREEHALF - (hm * y) * y)
    r = m * y
    d = m - r * r
    r = r + (_HALF * y) * d
    r = r * s
    r = _where(x < _INF, r, x)
    return _where(x > _ZERO, r, _where(x < _ZERO, _NAN, x))


# ------------------------------------------------------------ sin / cos
_TWO_OVER_PI = _h("0x1.45f306p-1")
_P1 = _h("0x1.92p+0")
_P2 = _h("0x1.fb4p-12")
_P3 = _h("0x1.4442d2p-24")
_S3 = _h("-0x1.9ab792p-13")
_S2 = _h("0x1.110c06p-7")
_S1 = _h("-0x1.555552p-3")
_C2 = _h("0x1.9bc63p-16")
_C1 = _h("-0x1.6c12aap-10")
_C0 = _h("0x1.555554p-5")
_QUARTER = _h("0x1p-2")
_EIGHTH = _h("0x1p-3")
_THREE_EIGHTHS = _h("0x1.8p-2")
_FIVE_EIGHTHS = _h("0x1.4p-1")


def _sincos_core(x):
    t = x * _TWO_OVER_PI
    q = (t + _M23H) - _M23H
    r = x - q * _P1
    r = r - q * _P2
    r = r - q * _P3
    r = _where(r > _ONE, _ONE, r)
    r = _where(r < _MONE, _MONE, r)

    z = r * r
    ps = _S3
    ps = ps * z + _S2
    ps = ps * z + _S1
    ps = r * (_ONE + z * ps)
    pc = _C2
    pc = pc * z + _C1
    pc = pc * z + _C0
    w = z * z
    pc = (pc * w - _HALF * z) + _ONE

    u = q * _QUARTER
    fl = (u + _M23H) - _M23H
    fl = _where(fl > u, fl - _ONE, fl)
    return ps, pc, u - fl


@_vectorised
def sin(x):
    """sin; <= 4 ULP or 1e-7 abs for |x| <= 1e4; sin(+-inf) = NaN; keeps -0."""
    s, c, f = _sincos_core(x)
    return _where(f < _EIGHTH, s,
                  _where(f < _THREE_EIGHTHS, c, _where(f < _FIVE_EIGHTHS, -s, -c)))


@_vectorised
def cos(x):
    """cos; <= 4 ULP or 1e-7 abs for |x| <= 1e4; cos(+-inf) = NaN."""
    s, c, f = _sincos_core(x)
    return _where(f < _EIGHTH, c,
                  _where(f < _THREE_EIGHTHS, -s, _where(f < _FIVE_EIGHTHS, -c, s)))


@_vectorised
def sincos(x):
    """(sin x, cos x) from one argument reduction: the bits of :func:`sin` and :func:`cos`
    (``lce_sincosf``; not in :data:`FUNCTIONS`, which are one-result functions)."""
    s, c, f = _sincos_core(x)
    return (_where(f < _EIGHTH, s, _where(f < _THREE_EIGHTHS, c, _where(f < _FIVE_EIGHTHS, -s, -c))),
            _where(f < _EIGHTH, c, _where(f < _THREE_EIGHTHS, -s, _where(f < _FIVE_EIGHTHS, -c, s))))


# ------------------------------------------------------------------ exp
_LOG2E = _h("0x1.715476p+0")
_LN2_HI = _h("0x1.62e4p-1")
_LN2_LO = _h("0x1.7f7d1cp-20")
_E4 = _h("0x1.6c6ap-10")
_E3 = _h("0x1.120b9cp-7")
_E2 = _h("0x1.5555bap-5")
_E1 = _h("0x1.5554dcp-3")
_E0 = _h("0x1p-1")
_EXP_HI = _h("0x1.63p+6")
_EXP_LO = _h("-0x1.ap+6")
# (j, 2^j, 2^-j) for the ladder steps 64, 64, 32, 16, 8, 4, 2 (1 is special)
_EXP_LADDER = [(_h(j), _h(fp), _h(fn)) for j, fp, fn in [
    ("0x1p+6", "0x1p+64", "0x1p-64"),
    ("0x1p+6", "0x1p+64", "0x1p-64"),
    ("0x1p+5", "0x1p+32", "0x1p-32"),
    ("0x1p+4", "0x1p+16", "0x1p-16"),
    ("0x1p+3", "0x1p+8", "0x1p-8"),
    ("0x1p+2", "0x1p+4", "0x1p-4"),
    ("0x1p+1", "0x1p+2", "0x1p-2"),
]]
_TWO = _h("0x1p+1")


def _exp_core(x):
    t = x * _LOG2E
    k = (t + _M23H) - _M23H
    r = x - k * _LN2_HI
    r = r - k * _LN2_LO
    z = r * r
    p = _E4
    p = p * r + _E3
    p = p * r + _E2
    p = p * r + _E1
    p = p * r + _E0
    p = _ONE + (r + z * p)
    return p, k


@_vectorised
def exp(x):
    """exp, <= 1.5 ULP; overflow -> +inf, gradual underflow -> +0."""
    xc = _where(x > _EXP_HI, _EXP_HI, x)
    xc = _where(xc < _EXP_LO, _EXP_LO, xc)
    p, k = _exp_core(xc)
    neg = k < _ZERO
    ka = _where(neg, -k, k)
    fs = []
    for j, fpos, fneg in _EXP_LADDER:
        c = ka >= j
        ka = _where(c, ka - j, ka)
        fs.append(_where(c, _where(neg, fneg, fpos), _ONE))
        if len(fs) > 2:
            p = p * fs[-1]
    c = ka >= _ONE
    p = p * _where(c, _where(neg, _HALF, _TWO), _ONE)
    p = p * fs[0]
    return p * fs[1]


# ----------------------------------------------------------------- tanh
_T4 = _h("-0x1.b24544p-8")
_T3 = _h("0x1.5d505p-6")
_T2 = _h("-0x1.b9a582p-5")
_T1 = _h("0x1.111006p-3")
_T0 = _h("-0x1.555554p-2")
_TEN = _h("0x1.4p+3")
_MTWO = _h("-0x1p+1")
_TANH_SPLIT = _h("0x1.19999ap-1")
_TANH_LADDER = [(_h(j), _h(f)) for j, f in [
    ("0x1p+4", "0x1p-16"), ("0x1p+3", "0x1p-8"), ("0x1p+2", "0x1p-4"), ("0x1p+1", "0x1p-2"),
]]


@_vectorised
def tanh(x):
    """tanh, <= 2 ULP; tanh(+-inf) = +-1, exactly +-1 for |x| >= 9.011; keeps -0."""
    ax = _fabs(x)
    z = x * x
    q = _T4
    q = q * z + _T3
    q = q * z + _T2
    q = q * z + _T1
    q = q * z + _T0
    ps = x * (_ONE + z * q)

    u = _where(ax > _TEN, _TEN, ax)
    e, k = _exp_core(_MTWO * u)
    ka = -k
    for j, f in _TANH_LADDER:
        c = ka >= j
        ka = _where(c, ka - j, ka)
        e = e * _where(c, f, _ONE)
    e = e * _where(ka >= _ONE, _HALF, _ONE)
    t = (_ONE - e) / (_ONE + e)
    t = _where(x < _ZERO, -t, t)
    return _where(ax < _TANH_SPLIT, ps, t)


# ---------------------------------------------------------------- atan2
_TAN_PI_8 = _h("0x1.a8279ap-2")
_G_THRESH = _h("0x1p+126")
_A4 = _h("-0x1.08e4fcp-4")
_A3 = _h("0x1.b84faep-4")
_A2 = _h("-0x1.24245ep-3")
_A1 = _h("0x1.999764p-3")
_A0 = _h("-0x1.555554p-2")
_PI_4 = _h("0x1.921fb6p-1")
_PI_2 = _h("0x1.921fb6p+0")
_PI = _h("0x1.921fb6p+1")
_PI_4_LO = _h("-0x1.777a5cp-26")
_PI_2_LO = _h("-0x1.777a5cp-25")
_PI_LO = _h("-0x1.777a5cp-24")


@_vectorised
def atan2(y, x):
    """atan2(y, x) in [-pi, pi], <= 3 ULP, C99 special cases; atan2(+-0, -0) = +-0."""
    ax = _fabs(x)
    ay = _fabs(y)
    sw = ay > ax
    mx = _where(sw, ay, ax)
    mn = _where(sw, ax, ay)
    bi = mn > _FLT_MAX
    mx = _where(bi, _ONE, mx)
    mn = _where(bi, _ONE, mn)
    g = _where(mx > _G_THRESH, _QUARTER, _ONE)
    mx = mx * g
    mn = mn * g
    big = mn > _TAN_PI_8 * mx
    num = _where(big, mn - mx, mn)
    den = _where(big, mn + mx, mx)
    yz = ay > _ZERO
    num = _where(yz, num, _ONE)
    den = _where(yz, den, y)
    z = num / den

    z2 = z * z
    q = _A4
    q = q * z2 + _A3
    q = q * z2 + _A2
    q = q * z2 + _A1
    q = q * z2 + _A0
    a = z + (z * z2) * q

    r = _where(big, _PI_4 + (a + _PI_4_LO), a)
    r = _where(sw, _PI_2 - (r - _PI_2_LO), r)
    xn = x < _ZERO
    r = _where(xn, _PI - (r - _PI_LO), r)
    r = _where(yz, r, _where(xn, _PI, _ZERO))
    neg = _where(yz, y < _ZERO, z < _ZERO)
    r = _where(neg, -r, r)
    a = ax + ay
    return _where(a <= a, r, a)


#: primitive operations per call (add includes sub and unary minus); checked
#: against an instrumented run of the numpy code by tests/test_fmath32.py.
OP_COSTS: dict[str, dict[str, int]] = {
    "sqrt": {"add": 7, "mul": 29, "div": 0, "cmp": 17, "select": 31},
    "sin": {"add": 18, "mul": 15, "div": 0, "cmp": 6, "select": 6},
    "cos": {"add": 18, "mul": 15, "div": 0, "cmp": 6, "select": 6},
    "tanh": {"add": 24, "mul": 22, "div": 1, "cmp": 9, "select": 13},
    "atan2": {"add": 17, "mul": 10, "div": 1, "cmp": 11, "select": 19},
    "exp": {"add": 18, "mul": 17, "div": 0, "cmp": 11, "select": 26},
    "floor": {"add": 4, "mul": 0, "div": 0, "cmp": 5, "select": 5},
    "fabs": {"add": 1, "mul": 0, "div": 0, "cmp": 1, "select": 1},
    "fmin": {"add": 0, "mul": 0, "div": 0, "cmp": 2, "select": 2},
    "fmax": {"add": 0, "mul": 0, "div": 0, "cmp": 2, "select": 2},
    "sign": {"add": 0, "mul": 0, "div": 0, "cmp": 2, "select": 2},
}

#: :func:`sincos` (two results, so not in :data:`OP_COSTS` / :data:`FUNCTIONS`): one argument
#: reduction and both quadrant selections, 53 operations against 45 + 45 for sin and cos apart
SINCOS_COSTS: dict[str, int] = {"add": 20, "mul": 15, "div": 0, "cmp": 9, "select": 9}

#: short name -> (numpy callable, C function name, number of arguments)
FUNCTIONS = {
    "sqrt": (sqrt, "lce_sqrtf", 1),
    "sin": (sin, "lce_sinf", 1),
    "cos": (cos, "lce_cosf", 1),
    "tanh": (tanh, "lce_tanhf", 1),
    "atan2": (atan2, "lce_atan2f", 2),
    "exp": (exp, "lce_expf", 1),
    "floor": (floor, "lce_floorf", 1),
    "fabs": (fabs, "lce_fabsf", 1),
    "fmin": (fmin, "lce_fminf", 2),
    "fmax": (fmax, "lce_fmaxf", 2),
    "sign": (sign, "lce_signf", 1),
}
