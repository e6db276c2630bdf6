#!/usr/bin/env python3
"""Step time of the cores (C, CasADi, float32 reference), measured side by side in one run.

    python tools/bench_cores.py [--config FILE] [--rounds 7] [--seconds 0.3]

Prints, as medians over ``--rounds`` interleaved rounds (each round times every
core for about ``--seconds``): the C core through ctypes (what the bench loop
pays), the C step inside C (``lce_core_step_repeat``, no Python), the CasADi
Function call in double (``law.function(u, x)`` on numpy arrays: the figure the
issue compares against), CasADi's buffer evaluation of the same Function
(``Function.buffer()``: arguments and results in place, no conversions; what the
``casadi64`` core pays, the same bits), and the float32 reference (``ref32``
single step), with their ratios, and a CasADi call with the same inputs and
outputs but no work (the call's fixed cost: about half of the law's call). The sample is a mid-run state: fig8's start pose with four
valid obstacles, after 20 steps.

``--ablate`` times, side by side, the C step (inside C) and the CasADi call of the
law with parts of the clearance limit switched off: where the C step's time goes
(the sequential null-space pass per obstacle and the 28 sequential evade updates
are the longest dependency chains). The variants are for measurement only.

``--math`` times each of the own float32 math functions (sqrt, sin, cos, sincos,
atan2, tanh, exp, floor: built from + - * / for the same bits everywhere) in a C
loop and prints what the law's calls of them take of the C step (the law calls
sincos, not sin or cos: one call per angle, ``fuse.py``).

``--flags`` compiles the same generated C with other host flags (-O2, -O1,
-march=native) and prints, side by side, the machine-code size of
``lce_core_step`` and its step time, and checks that every build gives the same
output bits. Measured here: the time follows the code size, nearly the same
bytes per ns for every flag set within one run (43-47 in one run, 30-36 in a
busier one). The ~90 KB of straight-line code does not stay in the decoded-
instruction cache, so the step is bound by instruction fetch and decode; flags
that schedule better but grow the code do not help.
"""

from __future__ import annotations

import argparse
import copy
import pathlib
import statistics
import sys
import time

import casadi as ca
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.codegen.program import Program  # noqa: E402
from lce_ctrl.config import ConfigError, load_controller  # noqa: E402
from lce_ctrl.core import make_core  # noqa: E402
from lce_ctrl.core.cbuild import CoreBuildError  # noqa: E402
from lce_ctrl.law.default import build_paper_law, paper_modules  # noqa: E402
from lce_ctrl.law.limits.clearance_scale import ClearanceScale  # noqa: E402
from lce_ctrl.law.step import build_step  # noqa: E402
from lce_ctrl.interrupts import check_interrupt, run_tool  # noqa: E402

#: --ablate: ClearanceScale options per variant (the shipped law is "full")
ABLATIONS = {"full": {}, "no evade": {"evade": False}, "no null-space pass": {"null_first": False},
             "neither": {"evade": False, "null_first": False}}


def sample(law) -> tuple[np.ndarray, np.ndarray]:
    lin = law.inputs
    u = np.zeros(lin.size, dtype=np.float32)
    u[lin.slice("theta_meas")] = np.resize(np.deg2rad([-10, 10, 10, 10, 0, 20, 20]), law.cfg.n_joints)
    u[lin.slice("object_pose")] = [203.0, 296.0, 1.535]
    obs = [(325, 237, 10, -5, 20), (160, 150, 0, 0, 15), (386, 169, -8, 3, 25), (95, 33.8, 0, 4, 10)]
    o = lin["obstacles"].offset
    for j, (x, y, vx, vy, r) in enumerate(obs[: lin["obstacles"].size // 6]):
        u[o + 6 * j: o + 6 * j + 6] = [x, y, vx, vy, r, 1.0]
    u[lin.slice("arm_gains")] = 38.0
    c = make_core("ref32", law)
    x = np.zeros(law.state.size, dtype=np.float32)
    for _ in range(20):
        y, x = c.step(u, x)
        u[lin.slice("theta_meas")] = y[law.outputs.slice("theta_cmd")]
    return u, x


def per_call(fn, seconds: float) -> float:
    """Seconds per call of ``fn`` (loop of at least ``seconds``)."""
    n, t0 = 0, time.perf_counter()
    while True:
        for _ in range(50):
            fn()
        n += 50
        check_interrupt()  # a Ctrl-C that CasADi swallowed in fn (the loop went on to the end of every round)
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return dt / n


#: the largest --rounds and --seconds (the default run times 5 loops per round: 1000 x 5 x 60 s is 3.5 days)
MAX_ROUNDS, MAX_SECONDS = 1000, 60.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=None, help="controller TOML file (default: the shipped planar7.toml)")
    ap.add_argument("--rounds", type=int, default=7, help=f"interleaved rounds, 1 .. {MAX_ROUNDS} (default 7)")
    ap.add_argument("--seconds", type=float, default=0.3,
                    help=f"time per core and round, above 0 and at most {MAX_SECONDS:g} s (default 0.3)")
    ap.add_argument("--ablate", action="store_true", help="time the law without parts of the clearance limit")
    ap.add_argument("--flags", action="store_true", help="time the C step built with other host compiler flags")
    ap.add_argument("--math", action="store_true", help="time the own math functions and their share of the step")
    args = ap.parse_args(argv)
    # inf: each timing loop ran for ever (and 1e300 as good as for ever, silently: the medians come at the end)
    if not 1 <= args.rounds <= MAX_ROUNDS or not 0 < args.seconds <= MAX_SECONDS:
        ap.error(f"--rounds must be 1 .. {MAX_ROUNDS} and --seconds above 0 and at most {MAX_SECONDS:g} "
                 f"(got {args.rounds}, {args.seconds})")
    try:
        cfg = load_controller(args.config)
    except ConfigError as exc:
        ap.error(f"--config: {exc}")
    try:
        if args.flags:
            return flag_sweep(cfg, args.rounds, args.seconds)
        if args.math:
            return math_share(cfg, args.rounds, args.seconds)
        if args.ablate:
            return ablate(cfg, args.rounds, args.seconds)
        return cores(cfg, args.rounds, args.seconds)
    except CoreBuildError as exc:  # no compiler, a build or load failure: one line
        print(f"bench_cores: {exc}", file=sys.stderr)
        return 2


def cores(cfg, rounds: int, seconds: float) -> int:
    """The C core (through ctypes and inside C), the CasADi call and ref32, interleaved rounds, medians."""
    law = build_paper_law(cfg)
    u, x = sample(law)
    c, r = make_core("c", law), make_core("ref32", law)
    f = law.function
    ud, xd = u.astype(float), x.astype(float)
    repeat_n = 2000
    # the same inputs and outputs with one instruction: what a CasADi call costs before it computes
    us, xs = ca.SX.sym("u", f.size1_in(0)), ca.SX.sym("x", f.size1_in(1))
    trivial = ca.Function("same_io", [us, xs], [ca.vertcat(us[0], ca.SX.zeros(f.size1_out(0) - 1)), xs])

    def c_inside() -> None:
        c.step_repeat(u, x, repeat_n)

    buf, buf_eval = f.buffer()  # CasADi's own evaluation on arrays it reads and writes in place
    buf_res = [np.zeros(f.nnz_out(i)) for i in range(2)]
    for i, arr in enumerate((ud, xd)):
        buf.set_arg(i, memoryview(arr))
    for i, arr in enumerate(buf_res):
        buf.set_res(i, memoryview(arr))

    timers = {
        "C step via ctypes": lambda: c.step(u, x),
        "C step inside C": None,
        "CasADi call (double)": lambda: f(ud, xd),
        "CasADi buffer eval (double)": buf_eval,
        "CasADi call, same I/O, no work": lambda: trivial(ud, xd),
        "ref32 step (numpy float32)": lambda: r.step(u, x),
    }
    res: dict[str, list[float]] = {k: [] for k in timers}
    for _ in range(rounds):
        for name, fn in timers.items():
            if fn is None:
                res[name].append(per_call(c_inside, seconds) / repeat_n)
            else:
                res[name].append(per_call(fn, seconds))
    med = {k: statistics.median(v) for k, v in res.items()}
    n_c = len(Program.from_function(f).instrs)
    print(f"{f.n_instructions()} CasADi instructions per step ({n_c} C statements after fusing if_else); "
          f"medians of {rounds} rounds")
    for k, v in med.items():
        spread = (max(res[k]) - min(res[k])) / med[k] * 100
        print(f"  {k:32s} {v * 1e6:10.2f} us   (spread {spread:4.0f} %)")
    cas = med["CasADi call (double)"]
    print(f"  CasADi call / C via ctypes  {cas / med['C step via ctypes']:10.1f} x")
    print(f"  CasADi call / C inside C    {cas / med['C step inside C']:10.1f} x")
    evl = med["CasADi buffer eval (double)"]
    print(f"  CasADi buffer / C inside C  {evl / med['C step inside C']:10.1f} x   (the casadi64 core's cost)")
    print(f"  ref32 / C via ctypes        {med['ref32 step (numpy float32)'] / med['C step via ctypes']:10.1f} x")
    print(f"  ref32 / CasADi call         {med['ref32 step (numpy float32)'] / cas:10.1f} x")
    return 0


def ablated_limits(cfg, opts: dict) -> list:
    """The paper law's joint limits with its clearance limit changed by ``opts`` (the rest of the
    limit as the controller file's [clearance] table sets it: margins, evade_passes)."""
    out = []
    for m in paper_modules(cfg).joint_limits:
        if isinstance(m, ClearanceScale):
            m = copy.copy(m)
            for key, value in opts.items():
                setattr(m, key, value)
        out.append(m)
    return out


def ablate(cfg, rounds: int, seconds: float) -> int:
    """C step inside C and CasADi call for each of ``ABLATIONS``, interleaved rounds, medians."""
    runs = {}
    for name, opts in ABLATIONS.items():
        mods = paper_modules(cfg)
        limits = ablated_limits(cfg, opts)
        law = build_step(cfg, type(mods)(mods.planner, mods.ee_avoider, mods.arm_avoider, mods.task_limits, limits),
                         name="lce_step_ablate")
        u, x = sample(law)
        runs[name] = (law, u, x, make_core("c", law))
    c_t: dict[str, list[float]] = {k: [] for k in runs}
    f_t: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(rounds):
        for name, (law, u, x, c) in runs.items():
            c_t[name].append(per_call(lambda: c.step_repeat(u, x, 2000), seconds) / 2000)
            ud, xd = u.astype(float), x.astype(float)
            f_t[name].append(per_call(lambda: law.function(ud, xd), seconds))
    print(f"clearance-limit ablation; medians of {rounds} rounds")
    print(f"  {'variant':20s} {'instructions':>12s} {'C inside C':>12s} {'CasADi call':>12s} {'ratio':>7s}")
    for name, (law, *_rest) in runs.items():
        mc, mf = statistics.median(c_t[name]), statistics.median(f_t[name])
        print(f"  {name:20s} {law.function.n_instructions():12d} {mc * 1e6:9.2f} us {mf * 1e6:9.1f} us {mf / mc:6.1f}x")
    return 0


#: --math: the own float32 math functions timed one by one (ops name -> C call on x): every function the
#: generated step calls (``codegen.ops`` ops with a call; ``sincos`` is ``fuse.py``'s one call for sin and cos
#: of one angle, the law's only sin / cos since the eleventh session)
MATH_CALLS = {"sqrt": "lce_sqrtf(x)", "sin": "lce_sinf(x)", "cos": "lce_cosf(x)",
              "sincos": "lce_sincosf(x, &c); v += c", "atan2": "lce_atan2f(x, 0.7f)",
              "tanh": "lce_tanhf(x)", "exp": "lce_expf(x)", "floor": "lce_floorf(x)"}
MATH_SHIM = """\
/* Host-only timing loop over one lce_math function (tools/bench_cores.py --math). */
#include <stdint.h>
#include "lce_math.h"

float lce_bench_math(uint32_t which, uint32_t n, float x0);

float lce_bench_math(uint32_t which, uint32_t n, float x0)
{{
    float acc = 0.0f;
    float x = x0;
    uint32_t i;
    for (i = 0u; i < n; ++i) {{
        float v;
        float c = 0.0f;
        switch (which) {{
{cases}
        default: v = x * 1.0001f; break; /* the loop alone */
        }}
        acc += v;
        x += 1e-7f;
    }}
    return acc;
}}
"""


def math_share(cfg, rounds: int, seconds: float) -> int:
    """ns per call of each own math function, and what the law's calls of them take of the C step."""
    import ctypes

    from lce_ctrl.codegen import generate
    from lce_ctrl.core.cbuild import build_library

    law = build_paper_law(cfg)
    gen = generate(law)
    counts = gen.program.op_counts()
    cases = "\n".join(f"        case {k}u: v = {call}; break;" for k, call in enumerate(MATH_CALLS.values()))
    srcs = {n: gen.sources[n] for n in ("lce_math.c", "lce_math.h")}
    srcs["lce_bench_math.c"] = MATH_SHIM.format(cases=cases)
    lib = ctypes.CDLL(str(build_library(srcs)))
    lib.lce_bench_math.argtypes = [ctypes.c_uint32, ctypes.c_uint32, ctypes.c_float]
    lib.lce_bench_math.restype = ctypes.c_float
    c = make_core("c", law)
    u, x = sample(law)
    n = 20000
    names = list(MATH_CALLS) + ["(loop)"]
    times: dict[str, list[float]] = {k: [] for k in names + ["step"]}
    for _ in range(rounds):
        for k, name in enumerate(names):
            times[name].append(per_call(lambda: lib.lce_bench_math(k, n, 0.37), seconds) / n)
        times["step"].append(per_call(lambda: c.step_repeat(u, x, 2000), seconds) / 2000)
    loop, step = statistics.median(times["(loop)"]), statistics.median(times["step"])
    print(f"own math functions, timed in a C loop (minus the loop alone); medians of {rounds} rounds")
    print(f"  {'function':8s} {'ns per call':>11s} {'calls per step':>14s} {'us per step':>11s}")
    total = 0.0
    for name in MATH_CALLS:
        each = max(statistics.median(times[name]) - loop, 0.0)
        k = counts.get(name, 0)
        total += k * each
        print(f"  {name:8s} {each * 1e9:11.1f} {k:14d} {k * each * 1e6:11.2f}")
    print(f"  all: {total * 1e6:.2f} us of the C step's {step * 1e6:.2f} us ({total / step * 100:.0f} %); "
          f"with free math the step would be {(step - total) * 1e6:.2f} us")
    return 0


#: --flags: extra host flags per variant (appended to HOST_CFLAGS, so a later -O wins)
FLAG_SETS = {"-Os (shipped)": (), "-O2": ("-O2",), "-O1": ("-O1",), "-Os -march=native": ("-march=native",)}


def symbol_size(lib: pathlib.Path, symbol: str) -> int | None:
    """Size in bytes of ``symbol`` in ``lib`` (``nm -S``), or None without nm."""
    import shutil
    import subprocess

    if shutil.which("nm") is None:
        return None
    out = subprocess.run(["nm", "-S", str(lib)], capture_output=True, text=True).stdout
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3] == symbol and parts[2] in "Tt":
            return int(parts[1], 16)
    return None


def flag_sweep(cfg, rounds: int, seconds: float) -> int:
    """Code size and step time of the C step per entry of ``FLAG_SETS``, interleaved rounds, medians."""
    import ctypes

    from lce_ctrl.codegen import generate
    from lce_ctrl.core.cbuild import build_library
    from lce_ctrl.core.ctypes_core import BATCH_SHIM, BATCH_SHIM_NAME, UNITY_NAME, host_unity_source, load_library

    law = build_paper_law(cfg)
    u, x = sample(law)
    gen = generate(law)
    srcs = dict(gen.sources)
    srcs[BATCH_SHIM_NAME] = BATCH_SHIM
    srcs[UNITY_NAME] = host_unity_source(srcs["lce_core.c"])
    builds = {}
    for name, extra in FLAG_SETS.items():
        path = build_library(srcs, extra_flags=extra, units=(UNITY_NAME,))
        builds[name] = (path, load_library(path, gen.manifest))
    outs = {k: (np.zeros(law.outputs.size, np.float32), np.zeros(law.state.size, np.float32)) for k in builds}
    times: dict[str, list[float]] = {k: [] for k in builds}
    for _ in range(rounds):
        for name, (_path, lib) in builds.items():
            o, nx = outs[name]
            args = (ctypes.c_uint32(2000), u.ctypes.data, x.ctypes.data, o.ctypes.data, nx.ctypes.data)
            times[name].append(per_call(lambda: lib.lce_core_step_repeat(*args), seconds) / 2000)
    ref = outs["-Os (shipped)"]
    print(f"host flags; medians of {rounds} rounds")
    print(f"  {'flags':20s} {'code bytes':>11s} {'C inside C':>12s} {'bytes per ns':>13s}  same bits")
    for name, (path, _lib) in builds.items():
        size, t = symbol_size(path, "lce_core_step"), statistics.median(times[name])
        same = all(np.array_equal(a.view(np.uint32), b.view(np.uint32)) for a, b in zip(outs[name], ref))
        per_ns = "-" if size is None else f"{size / (t * 1e9):.1f}"
        print(f"  {name:20s} {size if size is not None else '-':>11} {t * 1e6:9.2f} us {per_ns:>13s}  {same}")
    return 0


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
