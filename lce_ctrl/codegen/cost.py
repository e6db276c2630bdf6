"""Estimated C28x + FPU32 cycles of one step: a documented cost table.

The estimate is a budget tool, not a measurement: it counts what the generated
C does (instruction by instruction, and the primitive operations inside each
``lce_math`` call from ``fmath32.OP_COSTS``) and prices every primitive with
the figures below for the TMS320F28335 at 150 MHz.

- ``add`` (ADDF32 / SUBF32 / NEGF32), ``mul`` (MPYF32): 2 cycles: single
  issue with a 2p pipeline, counting one delay slot the compiler rarely fills.
- ``cmp`` (CMPF32 + MOVST0 of the flags): 2 cycles; ``select`` (conditional
  MOV32 on the copied flags): 1 cycle.
- ``div``: 25 cycles, the FastRTS division including the call (SPEC 5):
  FPU32 has no divide instruction.
- ``load`` / ``store`` (MOV32 between R0H..R7H and the static work vector):
  1 cycle per work-vector operand read and per result written.
- ``const`` (two MOVIZ/MOVXI 16-bit halves): 2 cycles.
- ``call`` (LCR + LRETR + argument / result moves + saves): 8 cycles per
  ``lce_math`` call. fabs, fmin, fmax and sign are written inline in the
  generated C (``ops.py``): no call, only their ``OP_COSTS`` primitives.

SPEC 5's FastRTS figures for sqrt / sin / cos / atan2 / exp are listed for
comparison (``FASTRTS_CYCLES``) but not used: the step calls the project's own
functions, so that the C and the Python reference agree bit for bit.
"""

from __future__ import annotations

from collections import Counter

from ..reference.fmath32 import OP_COSTS, SINCOS_COSTS
from .ops import BY_NAME
from .program import Program

PRIMITIVE_CYCLES: dict[str, int] = {
    "add": 2, "mul": 2, "cmp": 2, "select": 1, "div": 25,
    "load": 1, "store": 1, "const": 2, "call": 8,
}

#: SPEC 5, TI FastRTS (including the call); for comparison only
FASTRTS_CYCLES: dict[str, int] = {"div": 25, "sqrt": 29, "sin": 38, "cos": 38, "sincos": 44,
                                  "atan2": 50, "exp": 61}


#: per math function called, its primitive operations (``fuse.py``'s two-result sincos included)
MATH_COSTS: dict[str, dict[str, int]] = {**OP_COSTS, "sincos": SINCOS_COSTS}


def math_function_cycles(name: str) -> int:
    """Cycles inside one ``lce_<name>f`` call (without the call overhead)."""
    return sum(n * PRIMITIVE_CYCLES[p] for p, n in MATH_COSTS[name].items())


def instruction_primitives(op: str) -> Counter:
    """Primitive operations of one instruction, memory traffic included."""
    c: Counter = Counter()
    if op == "const":
        c.update(const=1, store=1)
    elif op in ("input", "output"):
        c.update(load=1, store=1)
    else:
        spec = BY_NAME[op]
        c.update(spec.primitives)
        c.update(load=spec.arity, store=1)
        if spec.math:
            c.update(MATH_COSTS[spec.math])
    return c


def instruction_cycles(op: str) -> int:
    return sum(n * PRIMITIVE_CYCLES[p] for p, n in instruction_primitives(op).items())


#: the ``by_op`` entry of the step's copy of its state (one load and one store per word)
STATE_COPY = "state_copy"

#: the TMS320F28335's clock
CPU_HZ = 150_000_000


def estimate(prog: Program, period_s: float = 0.02) -> dict:
    """Cycles per step: total, per op (most expensive first) with counts, per primitive.

    ``period_s``: the control period (the config's ``dt_s``) the fraction is of.
    """
    counts = prog.op_counts()
    by_op = {op: {"count": n, "cycles_each": instruction_cycles(op), "cycles": n * instruction_cycles(op)}
             for op, n in counts.items()}
    prims: Counter = Counter()
    for op, n in counts.items():
        for p, k in instruction_primitives(op).items():
            prims[p] += n * k
    # the step first copies the state into its own array (so that state and state_next may alias)
    n_state = prog.in_sizes[1]
    if n_state:
        each = PRIMITIVE_CYCLES["load"] + PRIMITIVE_CYCLES["store"]
        by_op[STATE_COPY] = {"count": n_state, "cycles_each": each, "cycles": n_state * each}
        prims.update(load=n_state, store=n_state)
    by_op = dict(sorted(by_op.items(), key=lambda kv: (-kv[1]["cycles"], kv[0])))
    by_prim = {p: {"count": prims[p], "cycles": prims[p] * PRIMITIVE_CYCLES[p]}
               for p in sorted(prims, key=lambda p: -prims[p] * PRIMITIVE_CYCLES[p])}
    total = sum(v["cycles"] for v in by_op.values())
    # what the step would cost with FastRTS sqrt/sin/cos/atan2/exp (not bit-exact with the reference)
    alt = total
    for fn in ("sqrt", "sin", "cos", "atan2", "exp"):
        if fn in counts:
            alt -= counts[fn] * (math_function_cycles(fn) + PRIMITIVE_CYCLES["call"] - FASTRTS_CYCLES[fn])
    return {
        "cycles_per_step": total,
        "cpu_hz": CPU_HZ,
        "period_s": period_s,
        "fraction_of_period": round(total / (CPU_HZ * period_s), 5),
        "by_op": by_op,
        "by_primitive": by_prim,
        "cycles_per_step_with_fastrts_math": alt,
    }


def cost_table() -> dict:
    """The documented table, for the manifest."""
    return {
        "target": "TMS320F28335 C28x + FPU32, 150 MHz; estimate, not a measurement",
        "primitive_cycles": dict(PRIMITIVE_CYCLES),
        "primitive_notes": {
            "add": "ADDF32/SUBF32/NEGF32, 2p pipeline", "mul": "MPYF32, 2p pipeline",
            "cmp": "CMPF32 + MOVST0", "select": "conditional MOV32 (c ? a : b)",
            "div": "FastRTS division incl. call (SPEC 5)", "load": "work vector operand read",
            "store": "result write", "const": "two 16-bit immediate moves",
            "call": "LCR/LRETR + argument and result moves, per lce_math call",
        },
        "instruction_rule": "cycles = op primitives + 1 load per operand + 1 store; "
                            "the state copy at the start of the step: 1 load + 1 store per state word; "
                            "lce_math calls add call + the function's fmath32.OP_COSTS primitives; "
                            "fabs/fmin/fmax/sign are inline in the C: their OP_COSTS primitives, no call",
        # per use in the step: the function's primitives, plus the call where the C calls it
        "math_function_cycles": {
            fn: math_function_cycles(fn) + PRIMITIVE_CYCLES["call"] * BY_NAME[fn].primitives.get("call", 0)
            for fn in OP_COSTS},
        "math_function_ops": {fn: dict(v) for fn, v in OP_COSTS.items()},
        "fastrts_cycles_for_comparison": dict(FASTRTS_CYCLES),
    }
