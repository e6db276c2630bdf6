#!/usr/bin/env python3
"""Accuracy report of the deterministic float32 math library.

For every function of ``lce_ctrl.reference.fmath32`` (bit-identical to
``codegen/runtime/lce_math.c``, see tests/test_fmath32.py) this prints the
maximum error in float32 ULPs and the maximum absolute error against numpy
float64 over a large random batch drawn from the function's working domain.

    python tools/fmath_accuracy.py [-n 2000000] [--seed 0]

ULP error = |f32 - ref64| / ulp32(ref64), ulp32(v) = 2^(max(e, -126) - 23) with
e = floor(log2|v|) (so denormal results are measured in units of 2^-149).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.reference import fmath32  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402


def ulp32(ref: np.ndarray) -> np.ndarray:
    """float32 ULP size at float64 values ``ref`` (as float64)."""
    a = np.abs(ref)
    _, e = np.frexp(a)
    e = np.where(a > 0, e - 1, -126)
    return np.ldexp(1.0, np.maximum(e, -126) - 23)


def ulp_error(got: np.ndarray, ref: np.ndarray) -> np.ndarray:
    got = np.asarray(got, dtype=np.float64)
    return np.abs(got - ref) / ulp32(ref)


def _log_uniform(rng, n, lo, hi, signed=True):
    v = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    if signed:
        v = v * rng.choice([-1.0, 1.0], n)
    return v


def domains(rng: np.random.Generator, n: int) -> dict[str, tuple]:
    """name -> (args as float32 arrays, float64 reference, description)."""
    f32 = np.float32
    out = {}

    x = np.concatenate([_log_uniform(rng, n // 2, 1e-45, 3.4e38, signed=False),
                        rng.uniform(0, 16, n - n // 2)]).astype(f32)
    out["sqrt"] = ((x,), np.sqrt(x.astype(np.float64)), "[0, FLT_MAX] log-uniform + [0, 16]")

    x = np.concatenate([rng.uniform(-1e4, 1e4, n // 2), rng.uniform(-10, 10, n // 4),
                        _log_uniform(rng, n - n // 2 - n // 4, 1e-30, 1e4)]).astype(f32)
    out["sin"] = ((x,), np.sin(x.astype(np.float64)), "|x| <= 1e4")
    out["cos"] = ((x,), np.cos(x.astype(np.float64)), "|x| <= 1e4")

    x = np.concatenate([rng.uniform(-12, 12, n // 2),
                        _log_uniform(rng, n - n // 2, 1e-30, 12)]).astype(f32)
    out["tanh"] = ((x,), np.tanh(x.astype(np.float64)), "|x| <= 12")

    x = np.concatenate([rng.uniform(-103.9, 88.72, n // 2), rng.uniform(-2, 2, n // 4),
                        _log_uniform(rng, n - n // 2 - n // 4, 1e-30, 80)]).astype(f32)
    out["exp"] = ((x,), np.exp(x.astype(np.float64)), "[-103.9, 88.72]")

    y = _log_uniform(rng, n, 1e-30, 1e30).astype(f32)
    x = _log_uniform(rng, n, 1e-30, 1e30).astype(f32)
    k = n // 2  # half of the batch with comparable magnitudes
    x[:k] = (y[:k] * _log_uniform(rng, k, 1e-3, 1e3)).astype(f32)
    out["atan2"] = ((y, x), np.arctan2(y.astype(np.float64), x.astype(np.float64)),
                    "log-uniform 1e-30..1e30, all quadrants")

    x = np.concatenate([_log_uniform(rng, n // 2, 1e-30, 1e30),
                        rng.uniform(-1e3, 1e3, n - n // 2)]).astype(f32)
    out["floor"] = ((x,), np.floor(x.astype(np.float64)), "log-uniform 1e-30..1e30")
    out["fabs"] = ((x,), np.abs(x.astype(np.float64)), "log-uniform 1e-30..1e30")
    out["sign"] = ((x,), np.sign(x.astype(np.float64)), "log-uniform 1e-30..1e30")
    y = _log_uniform(rng, x.size, 1e-30, 1e30).astype(f32)
    out["fmin"] = ((x, y), np.fmin(x.astype(np.float64), y.astype(np.float64)), "log-uniform")
    out["fmax"] = ((x, y), np.fmax(x.astype(np.float64), y.astype(np.float64)), "log-uniform")
    return out


#: the largest -n: about 4 GB of arrays (200 bytes per sample)
MAX_N = 20_000_000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=2_000_000,
                    help=f"samples per function, 1 .. {MAX_N:,} (default 2,000,000; about 200 bytes each)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random batch, 0 or more (default 0)")
    a = ap.parse_args(argv)
    if not 1 <= a.n <= MAX_N:  # a huge -n was a numpy MemoryError traceback
        ap.error(f"-n must be 1 .. {MAX_N:,} (got {a.n})")
    if a.seed < 0:  # numpy's "expected non-negative integer" traceback
        ap.error(f"--seed must be 0 or more (got {a.seed})")
    rng = np.random.default_rng(a.seed)
    print(f"{'function':8s} {'max ULP':>9s} {'ULP|r|>1e-3':>11s} {'max abs err':>12s}"
          f"  domain (n={a.n})")
    for name, (args, ref, desc) in domains(rng, a.n).items():
        got = fmath32.FUNCTIONS[name][0](*args)
        ue = ulp_error(got, ref)
        u = np.max(ue)
        u4 = np.max(ue[np.abs(ref) > 1e-3], initial=0.0)
        e = np.max(np.abs(got.astype(np.float64) - ref))
        print(f"{name:8s} {u:9.3f} {u4:11.3f} {e:12.3e}  {desc}")
    print("ULP|r|>1e-3: max ULP where the reference exceeds 1e-3 in magnitude "
          "(sin/cos near their zeros are bounded by the absolute error instead)")
    return 0


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
