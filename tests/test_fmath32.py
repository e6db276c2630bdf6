"""The deterministic float32 math library: C (codegen/runtime/lce_math.c) vs
numpy (lce_ctrl/reference/fmath32.py) bit equality, semantics, accuracy vs
float64, source rules and the op-cost table."""

from __future__ import annotations

import collections
import ctypes
import pathlib
import re
import shutil
import subprocess
import zlib
from fractions import Fraction

import numpy as np
import pytest

from lce_ctrl.reference import fmath32 as fm
from toolkit import load_tool

ROOT = pathlib.Path(__file__).resolve().parents[1]
RUNTIME = ROOT / "codegen" / "runtime"
SRC = RUNTIME / "lce_math.c"
HDR = RUNTIME / "lce_math.h"
BATCH = ROOT / "tests" / "c" / "fmath_batch.c"

F32 = np.float32
WARN = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion",
        "-Wconversion", "-Wfloat-equal", "-Wshadow", "-Wstrict-prototypes",
        "-Wmissing-prototypes", "-Werror", "-ffp-contract=off", "-fno-fast-math"]


acc = load_tool("fmath_accuracy")


# --------------------------------------------------------------- C build
def _gcc():
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found: C/numpy bit-equality tests need a host C compiler")
    return gcc


@pytest.fixture(scope="module")
def clib(tmp_path_factory):
    gcc = _gcc()
    so = tmp_path_factory.mktemp("fmath") / "libfmath_batch.so"
    subprocess.run([gcc, *WARN, "-fPIC", "-shared", f"-I{RUNTIME}", str(SRC), str(BATCH),
                    "-o", str(so)], check=True, capture_output=True, text=True)
    lib = ctypes.CDLL(str(so))
    P = ctypes.POINTER(ctypes.c_float)
    funcs = {}
    for name, (_, _cname, arity) in fm.FUNCTIONS.items():
        cf = getattr(lib, "batch_" + name)
        cf.restype = None
        cf.argtypes = [P] * (arity + 1) + [ctypes.c_long]

        def call(*args, _cf=cf):
            args = [np.ascontiguousarray(np.broadcast_to(a, np.broadcast(*args).shape),
                                         dtype=F32) for a in args]
            out = np.empty_like(args[0])
            _cf(*[a.ctypes.data_as(P) for a in args], out.ctypes.data_as(P),
                out.size)
            return out
        funcs[name] = call
    # scalar entry points exist with the documented names
    for _, cname, arity in fm.FUNCTIONS.values():
        f = getattr(lib, cname)
        f.restype = ctypes.c_float
        f.argtypes = [ctypes.c_float] * arity
    funcs["_lib"] = lib
    return funcs


@pytest.mark.parametrize("extra", [[], ["-fsingle-precision-constant"], ["-O0"], ["-O3"]])
def test_compiles_warning_free(tmp_path, extra):
    gcc = _gcc()
    r = subprocess.run([gcc, *WARN, *extra, "-c", str(SRC), "-o", str(tmp_path / "m.o")],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr


# ------------------------------------------------------------- helpers
def bits_equal(a, b):
    a = np.asarray(a, F32)
    b = np.asarray(b, F32)
    assert a.shape == b.shape
    na, nb = np.isnan(a), np.isnan(b)
    ok = (na & nb) | (~na & ~nb & (a.view(np.uint32) == b.view(np.uint32)))
    return bool(ok.all()), np.flatnonzero(~ok.ravel())


def log_uniform(rng, n, lo=1e-30, hi=1e30):
    v = np.exp(rng.uniform(np.log(lo), np.log(hi), n)) * rng.choice([-1.0, 1.0], n)
    return v.astype(F32)


def edge_values():
    fi = np.finfo(F32)
    tiny = fi.smallest_subnormal
    v = [0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, tiny, -tiny, 2 * tiny, 3 * tiny,
         fi.tiny, -fi.tiny, fi.tiny / 2, fi.tiny * (1 - 2**-23), fi.max, -fi.max,
         fi.max / 2, 2.0**127, 2.0**126, 2.0**-126, 2.0**-127, 2.0**-149, 0.5, -0.5,
         1.5, -1.5, 2.5, -2.5, 0.49999997, -0.49999997, 0.99999994, -0.99999994, 1.0,
         -1.0, 2.0**23, -(2.0**23), 2.0**23 - 0.5, -(2.0**23 - 0.5), 2.0**22 + 0.5,
         -(2.0**22 + 0.5), 2.0**24, 8388607.0, -8388607.0, 2.0**64, 2.0**-64, 4.0,
         0.25, 1e-30, 1e30, 88.72283, 88.7229, 88.75, 89.0, -87.3, -103.97, -103.98,
         -104.0, -200.0, 9.0, 9.011, 9.02, -9.02, 10.0, 0.55, -0.55, 0.5499999,
         0.5500001, 2.0**-12, 1e-3, 7.0, -7.0]
    v += list(np.arange(-40, 41, dtype=np.float64))
    v += list(np.arange(-20, 21) + 0.5)
    k = np.arange(-6400, 6401, dtype=np.float64)
    for scale in (np.pi / 2, np.pi, np.pi / 4):
        v += list(k * scale)
    base = np.array(v, dtype=F32)
    # neighbours one ULP away
    with np.errstate(all="ignore"):
        return np.unique(np.concatenate([base, np.nextafter(base, F32(np.inf)),
                                         np.nextafter(base, F32(-np.inf))]))


EDGE = edge_values()


def pair_grid():
    """All (y, x) combinations of special values, signs, axes and quadrants."""
    sv = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -1.0, 3.0, -3.0, 0.5, -0.5,
                   np.finfo(F32).max, -np.finfo(F32).max, 1e-45, -1e-45, 1e-38, -1e-38,
                   2.0**126, -(2.0**126), 3e38, -3e38, 0.41421356, -0.41421356,
                   2.4142135, -2.4142135, 1e30, -1e30, 1e-30, -1e-30], dtype=F32)
    y, x = np.meshgrid(sv, sv, indexing="ij")
    return y.ravel(), x.ravel()


# --------------------------------------------------- bit equality C == numpy
N_BIG = 1_000_000


@pytest.mark.parametrize("name", list(fm.FUNCTIONS))
def test_bit_exact_random_batch(clib, name):
    fn, _, arity = fm.FUNCTIONS[name]
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    args = [log_uniform(rng, N_BIG) for _ in range(arity)]
    if name in ("sin", "cos", "tanh", "exp"):  # also cover the working domain densely
        args[0][: N_BIG // 2] = rng.uniform(-120, 120, N_BIG // 2).astype(F32)
    if arity == 2:  # comparable magnitudes and exact ties
        args[1][: N_BIG // 4] = (args[0][: N_BIG // 4]
                                 * rng.uniform(-3, 3, N_BIG // 4)).astype(F32)
        args[1][-1000:] = args[0][-1000:]
    ok, bad = bits_equal(fn(*args), clib[name](*args))
    assert ok, f"{name}: {bad.size} mismatches, first inputs {[a[bad[:5]] for a in args]}"


@pytest.mark.parametrize("name", list(fm.FUNCTIONS))
def test_bit_exact_edge_cases(clib, name):
    fn, _, arity = fm.FUNCTIONS[name]
    if arity == 1:
        args = [EDGE]
    else:
        y, x = pair_grid()
        e = np.resize(EDGE, 20000)
        args = [np.concatenate([y, e, np.roll(e, 7)]), np.concatenate([x, np.roll(e, 3), e])]
    ok, bad = bits_equal(fn(*args), clib[name](*args))
    assert ok, f"{name}: mismatch for inputs {[a[bad[:5]] for a in args]}"


def test_scalar_entry_points_match(clib):
    lib = clib["_lib"]
    for name, (fn, cname, arity) in fm.FUNCTIONS.items():
        args = [F32(0.7), F32(-2.5)][:arity]
        c = getattr(lib, cname)(*[float(a) for a in args])
        assert bits_equal(fn(*args), F32(c))[0], name
        assert isinstance(fn(*args), np.float32)


# ------------------------------------------------------------- semantics
def _check(fn, x, expected):
    got = fn(*x) if isinstance(x, tuple) else fn(x)
    assert bits_equal(got, np.asarray(expected, F32))[0], (x, got, expected)


def test_special_values_semantics(clib):
    inf, nan = np.inf, np.nan
    cases = {
        "sqrt": [(0.0, 0.0), (-0.0, -0.0), (-1.0, nan), (-1e-45, nan), (inf, inf),
                 (-inf, nan), (nan, nan), (4.0, 2.0), (2.0**-148, 2.0**-74)],
        "sin": [(0.0, 0.0), (-0.0, -0.0), (inf, nan), (-inf, nan), (nan, nan)],
        "cos": [(0.0, 1.0), (-0.0, 1.0), (inf, nan), (-inf, nan), (nan, nan)],
        "tanh": [(0.0, 0.0), (-0.0, -0.0), (inf, 1.0), (-inf, -1.0), (nan, nan),
                 (9.011, 1.0), (-9.011, -1.0), (1e30, 1.0), (2.0**-20, 2.0**-20)],
        "exp": [(0.0, 1.0), (-0.0, 1.0), (inf, inf), (-inf, 0.0), (nan, nan), (88.7229, inf),
                (1e30, inf), (-104.0, 0.0), (-1e30, 0.0), (1.0, 2.7182817)],
        "floor": [(0.0, 0.0), (-0.0, -0.0), (0.5, 0.0), (-0.5, -1.0), (-1e-45, -1.0),
                  (1e-45, 0.0), (inf, inf), (-inf, -inf), (nan, nan), (-3.0, -3.0),
                  (2.0**23 - 0.5, 2.0**23 - 1), (-(2.0**23) + 0.5, -(2.0**23)), (1e30, 1e30)],
        "fabs": [(0.0, 0.0), (-0.0, 0.0), (-inf, inf), (nan, nan), (-2.0, 2.0)],
        "sign": [(0.0, 0.0), (-0.0, -0.0), (nan, nan), (-1e-45, -1.0), (inf, 1.0),
                 (-inf, -1.0), (3.0, 1.0)],
    }
    for name, lst in cases.items():
        for x, e in lst:
            _check(fm.FUNCTIONS[name][0], F32(x), e)
            _check(clib[name], np.array([x], F32), [e])
    pairs = {
        "fmin": [((nan, 1.0), 1.0), ((1.0, nan), 1.0), ((nan, nan), nan), ((2.0, -inf), -inf),
                 ((-0.0, 0.0), 0.0), ((0.0, -0.0), -0.0), ((1.0, 2.0), 1.0)],
        "fmax": [((nan, 1.0), 1.0), ((1.0, nan), 1.0), ((nan, nan), nan), ((2.0, inf), inf),
                 ((-0.0, 0.0), 0.0), ((0.0, -0.0), -0.0), ((1.0, 2.0), 2.0)],
        "atan2": [((0.0, -0.0), 0.0), ((-0.0, -0.0), -0.0), ((0.0, 0.0), 0.0),
                  ((-0.0, 0.0), -0.0), ((0.0, -1.0), np.pi), ((-0.0, -1.0), -np.pi),
                  ((-0.0, -inf), -np.pi), ((-0.0, inf), -0.0), ((1.0, -0.0), np.pi / 2),
                  ((-1.0, 0.0), -np.pi / 2), ((inf, inf), np.pi / 4),
                  ((-inf, -inf), -3 * np.pi / 4), ((inf, 5.0), np.pi / 2),
                  ((nan, 1.0), nan), ((1.0, nan), nan), ((0.0, nan), nan)],
    }
    for name, lst in pairs.items():
        for (a, b), e in lst:
            _check(fm.FUNCTIONS[name][0], (F32(a), F32(b)), e)
            _check(clib[name], (np.array([a], F32), np.array([b], F32)), [e])


def test_semantics_vs_numpy_on_edges():
    x = EDGE
    with np.errstate(all="ignore"):
        assert bits_equal(fm.floor(x), np.floor(x))[0]
        assert bits_equal(fm.fabs(x), np.abs(x))[0]
        nz = x != 0  # np.sign(-0) is +0, ours keeps -0
        assert bits_equal(fm.sign(x)[nz], np.sign(x)[nz])[0]
        sq = fm.sqrt(x)
        assert bits_equal(np.isnan(sq), np.isnan(np.sqrt(x)))[0]
        for fn in (fm.sin, fm.cos):
            r = fn(x)
            fin = np.isfinite(x)
            assert np.all(np.isfinite(r[fin])) and np.all(np.abs(r[fin]) <= 1)
            assert np.all(np.isnan(r[~fin]))
        y, xx = pair_grid()
        ref = np.arctan2(y, xx)
        got = fm.atan2(y, xx)
        dev = (y == 0) & (xx == 0) & np.signbit(xx)  # documented deviation
        assert bits_equal(np.isnan(got), np.isnan(ref))[0]
        assert np.all(np.signbit(got[~np.isnan(ref)]) == np.signbit(ref[~np.isnan(ref)]))
        ok = ~dev & ~np.isnan(ref)
        assert acc.ulp_error(got[ok], ref[ok].astype(np.float64)).max() <= 3
        assert np.all(got[dev] == 0) and np.all(np.signbit(got[dev]) == np.signbit(y[dev]))
        r = np.random.default_rng(1).normal(size=(2, 100000)).astype(F32)
        for a, b in (r, r[::-1], (r[0], r[0]), (EDGE, EDGE[::-1])):
            assert bits_equal(fm.fmin(a, b)[a != b], np.fmin(a, b)[a != b])[0]
            assert bits_equal(fm.fmax(a, b)[a != b], np.fmax(a, b)[a != b])[0]


def test_sqrt_perfect_squares_exact():
    k = np.arange(1, 4097, dtype=F32)
    for scale in (1.0, 2.0**-60, 2.0**40, 2.0**-74):
        v = (k * F32(scale)).astype(F32)
        assert np.array_equal(fm.sqrt(v * v), v)


def every_binade():
    """Each float32 binade's first and last value (subnormals included) and the power-of-two neighbours."""
    e = np.arange(-149, 128, dtype=np.float64)
    first = (2.0 ** e).astype(F32)
    last = np.nextafter(np.append(first[1:], F32(np.inf)), F32(0))  # the largest value below the next binade
    return np.unique(np.concatenate([first, last, np.nextafter(first, F32(np.inf))]))


def test_sqrt_reduction_is_exact_on_every_binade():
    """The paired range reduction (one multiply per level for m and s) lands every finite x > 0,
    subnormals included, in [1/4, 1) with x = m s^2 exactly: pairing a level's step down with its
    step up must never let one undo the other."""
    x = every_binade()
    with np.errstate(all="ignore"):
        m, s = fm._sqrt_reduce(x)
    assert np.all((m >= 0.25) & (m < 1.0)), x[~((m >= 0.25) & (m < 1.0))][:5]
    mantissa, exponent = np.frexp(s.astype(np.float64))
    assert np.all(mantissa == 0.5), "s must be a power of two"
    assert np.array_equal(m.astype(np.float64) * s.astype(np.float64) ** 2, x.astype(np.float64))


def test_sqrt_bit_exact_on_every_binade(clib):
    x = every_binade()
    ok, bad = bits_equal(fm.sqrt(x), clib["sqrt"](x))
    assert ok, f"sqrt: mismatch for inputs {x[bad[:5]]}"


def test_tanh_saturates_exactly():
    x = np.linspace(9.011, 50.0, 100001, dtype=F32)
    assert np.all(fm.tanh(x) == 1) and np.all(fm.tanh(-x) == -1)
    assert np.all(np.abs(fm.tanh(np.linspace(-9, 9, 100001, dtype=F32))) <= 1)


def test_sin_cos_bounded_for_huge_arguments():
    rng = np.random.default_rng(5)
    x = log_uniform(rng, 200000, 1e4, 3.4e38)
    for fn in (fm.sin, fm.cos):
        r = fn(x)
        assert np.all(np.isfinite(r)) and np.all(np.abs(r) <= 1)


# --------------------------------------------------- accuracy vs float64
ULP_BOUNDS = {"sqrt": 1.0, "tanh": 2.0, "exp": 1.5, "atan2": 3.0, "floor": 0.0,
              "fabs": 0.0, "sign": 0.0, "fmin": 0.0, "fmax": 0.0}


def test_the_ulp_measure_itself():
    """The accuracy tests below are only as good as tools/fmath_accuracy.ulp_error: hand values
    (the float32 spacing at 1, 1.5, 2, -3, 0 and in the subnormal range)."""
    for ref, ulp in ((1.0, 2.0**-23), (1.5, 2.0**-23), (2.0, 2.0**-22), (-3.0, 2.0**-22),
                     (0.0, 2.0**-149), (2.0**-130, 2.0**-149), (2.0**-126, 2.0**-149), (2.0**127, 2.0**104)):
        assert acc.ulp32(np.array([ref]))[0] == ulp, ref
    assert acc.ulp_error(np.array([1 + 2.0**-23], F32), np.array([1.0]))[0] == 1.0
    assert acc.ulp_error(np.array([1.0], F32), np.array([1.0 + 2.0**-24]))[0] == 0.5
    assert acc.ulp_error(np.array([-2.0], F32), np.array([-2.0 - 3 * 2.0**-22]))[0] == 3.0


def test_accuracy_vs_float64():
    rng = np.random.default_rng(2024)
    for name, (args, ref, _desc) in acc.domains(rng, 1_000_000).items():
        got = fm.FUNCTIONS[name][0](*args)
        u = acc.ulp_error(got, ref)
        err = np.abs(got.astype(np.float64) - ref)
        if name in ("sin", "cos"):
            assert np.all((u <= 4) | (err <= 1e-7)), (name, u.max(), err.max())
            assert err.max() <= 1e-7 and u[np.abs(ref) > 1e-3].max() <= 2.5
        else:
            assert u.max() <= ULP_BOUNDS[name], (name, u.max())


def test_sin_cos_accuracy_near_multiples_of_pi_over_2():
    k = np.arange(-6366, 6367, dtype=np.float64)
    base = (k * np.pi / 2).astype(F32)
    x = np.concatenate([base, np.nextafter(base, F32(np.inf)), np.nextafter(base, F32(-np.inf))])
    for fn, ref in ((fm.sin, np.sin), (fm.cos, np.cos)):
        r = ref(x.astype(np.float64))
        got = fn(x)
        u = acc.ulp_error(got, r)
        err = np.abs(got.astype(np.float64) - r)
        assert np.all((u <= 4) | (err <= 1e-7)) and err.max() <= 1e-7
        assert u[np.abs(r) > 1e-3].max() <= 2.5


# --------------------------------------------------------- source rules
def _strip_comments(src: str) -> str:
    src = re.sub(r"/\*.*?\*/", " ", src, flags=re.S)
    return re.sub(r"//[^\n]*", " ", src)


def test_c_source_rules():
    for path in (SRC, HDR):
        code = _strip_comments(path.read_text())
        assert not re.search(r"\bdouble\b", code), path
        assert "#include <" not in code, path  # no math.h, string.h, stdint.h ...
        libm = (r"\b(sqrtf?|sinf?|cosf?|tanf?|tanhf?|expf?|exp2f?|logf?|powf?|floorf?|"
                r"ceilf?|fabsf?|fminf?|fmaxf?|atan2?f?|roundf?|truncf?|fmodf?|ldexpf?|"
                r"frexpf?|modff?|copysignf?|nanf?|memcpy|union|long\s+long|uint8_t|"
                r"int8_t|malloc|free|for|while|do|if|switch|goto)\b")
        m = re.search(libm, code)
        assert m is None, f"{path.name}: forbidden identifier {m.group(0)!r}"
        assert not re.search(r"\(\s*(int|long|short|unsigned|char)\s*\)", code), path
        assert "&&" not in code and "||" not in code, path
        # every floating literal is a float (f suffix) and exactly representable
        for lit in re.findall(r"(?<![\w.])(0[xX][0-9a-fA-F.]+[pP][+-]?\d+[fF]?|"
                              r"\d+\.\d*(?:[eE][+-]?\d+)?[fF]?)", code):
            assert lit[-1] in "fF", f"{path.name}: literal without f suffix: {lit}"
            body = lit[:-1]
            v = float.fromhex(body) if body[:2].lower() == "0x" else float(Fraction(body))
            if body[:2].lower() != "0x":
                assert Fraction(body) == Fraction(float(F32(v))), lit
            assert float(F32(v)) == v, f"{path.name}: inexact float literal {lit}"


def test_c_and_python_use_the_same_constants():
    code = _strip_comments(SRC.read_text())
    c_vals = {abs(float.fromhex(h[:-1])) for h in
              re.findall(r"0x[0-9a-fA-F.]+p[+-]?\d+f", code)}
    c_vals |= {abs(float(d[:-1])) for d in re.findall(r"(?<![\w.])\d+\.\d*f", code)}
    py_vals = {abs(float(v)) for v in fm.CONSTANTS.values()}
    assert c_vals == py_vals, (sorted(c_vals - py_vals), sorted(py_vals - c_vals))


# ------------------------------------------------------------ op costs
_KIND = {"add": "add", "subtract": "add", "negative": "add", "multiply": "mul",
         "divide": "div", "true_divide": "div", "less": "cmp", "greater": "cmp",
         "less_equal": "cmp", "greater_equal": "cmp"}


class _Counted(np.ndarray):
    """ndarray that counts every float ufunc and np.where applied to it."""

    counts: collections.Counter = collections.Counter()

    def __array_ufunc__(self, ufunc, method, *inputs, **kw):
        assert ufunc.__name__ in _KIND, f"unexpected primitive {ufunc.__name__}"
        _Counted.counts[_KIND[ufunc.__name__]] += 1
        inputs = [i.view(np.ndarray) if isinstance(i, _Counted) else i for i in inputs]
        return np.asarray(getattr(ufunc, method)(*inputs, **kw)).view(_Counted)

    def __array_function__(self, func, types, args, kwargs):
        if func is np.where:
            _Counted.counts["select"] += 1
        elif func not in (np.ones_like, np.broadcast_arrays):
            raise AssertionError(f"unexpected numpy function {func.__name__}")
        args = [a.view(np.ndarray) if isinstance(a, _Counted) else a for a in args]
        r = func(*args, **kwargs)
        return r.view(_Counted) if isinstance(r, np.ndarray) else r


def test_op_costs_match_the_operations_performed():
    assert set(fm.OP_COSTS) == set(fm.FUNCTIONS)
    for name, (fn, cname, arity) in fm.FUNCTIONS.items():
        assert cname == f"lce_{name}f"
        _Counted.counts = collections.Counter()
        with np.errstate(all="ignore"):
            fn(*[np.ones(4, F32).view(_Counted) for _ in range(arity)])
        counted = {k: _Counted.counts[k] for k in ("add", "mul", "div", "cmp", "select")}
        assert fm.OP_COSTS[name] == counted, name


def test_sincos_costs_match_the_operations_performed():
    _Counted.counts = collections.Counter()
    with np.errstate(all="ignore"):
        fm.sincos(np.ones(4, F32).view(_Counted))
    assert fm.SINCOS_COSTS == {k: _Counted.counts[k] for k in ("add", "mul", "div", "cmp", "select")}


def test_sincos_gives_the_bits_of_sin_and_cos_in_c_and_numpy(clib):
    """lce_sincosf returns lce_sinf's bits and writes lce_cosf's; fmath32.sincos likewise."""
    rng = np.random.default_rng(17)
    x = np.concatenate([EDGE, log_uniform(rng, 200_000), rng.uniform(-50, 50, 200_000).astype(F32)])
    s, c = fm.sincos(x)
    for got, want in ((s, fm.sin(x)), (c, fm.cos(x))):
        ok, bad = bits_equal(got, want)
        assert ok, x[bad[:5]]
    lib = clib["_lib"]
    f = lib.lce_sincosf
    f.restype = ctypes.c_float
    f.argtypes = [ctypes.c_float, ctypes.POINTER(ctypes.c_float)]
    out = ctypes.c_float()
    picks = np.concatenate([EDGE, x[::997]])
    cs, cc = np.empty_like(picks), np.empty_like(picks)
    for i, v in enumerate(picks):
        cs[i] = f(float(v), ctypes.byref(out))
        cc[i] = out.value
    for got, want in ((cs, fm.sin(picks)), (cc, fm.cos(picks))):
        ok, bad = bits_equal(got, want)
        assert ok, picks[bad[:5]]


def test_functions_are_vectorised_and_float32():
    x = np.linspace(-3, 3, 60, dtype=F32).reshape(3, 4, 5)
    for name, (fn, _, arity) in fm.FUNCTIONS.items():
        r = fn(*([x] * arity))
        assert r.dtype == F32 and r.shape == x.shape, name
        r = fn(*([[0.5, 1.5]] * arity))  # lists / float64 input are converted
        assert r.dtype == F32, name
