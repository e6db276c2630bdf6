"""Float32 replay of the CasADi instruction list, bit-identical to the generated C.

The list replayed is the program the C is generated from: CasADi's, with each
``if_else`` fused into one select of the same bits (``codegen/fuse.py``).

The :class:`lce_ctrl.codegen.program.Program` is compiled once into two
straight-line Python functions that perform, instruction by instruction, the
float32 operations of ``lce_core.c`` (the renderings in ``codegen/ops.py``;
math through ``fmath32``, the twin of ``lce_math.c``):

- ``batch``: on float32 arrays (one column per sample), vectorised over a batch,
  with the program's register allocation (``n_work`` live arrays at most);
- ``step``: one sample on ``np.float32`` scalars (what the closed loop uses). The
  instructions are renamed into single assignments, so the heavier math calls
  (sqrt, sin, cos, tanh, exp, atan2, floor) that do not depend on each other
  can be evaluated together in one ``fmath32`` call per dependency level; the
  cheap ones (fabs, fmin, fmax, sign) are inlined with fmath32's exact
  sequence of compares and selects. The operations on every value are the
  same as in C; only independent operations are interleaved differently,
  which cannot change a float32 result.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from ..codegen.ops import BY_NAME
from ..codegen.program import Program
from . import fmath32 as fm

F32 = np.float32

_NS_BASE = {
    "F32": F32, "ZERO": F32(0.0), "ONE": F32(1.0), "MONE": F32(-1.0), "TWO": F32(2.0), "M23": F32(2.0**23),
    "where": np.where, "logical_and": np.logical_and, "logical_or": np.logical_or,
    "array": np.array,
}
_NS_BASE.update({name: fn for name, (fn, _c, _n) in fm.FUNCTIONS.items()})
_NS_BASE["sincos"] = fm.sincos  # fuse.py's two-result sin and cos of one angle


def _const_names(prog: Program) -> tuple[dict[float, str], dict[str, object]]:
    """One global name per distinct float32 constant (by bit pattern)."""
    names: dict[int, str] = {}
    by_value: dict[float, str] = {}
    ns: dict[str, object] = {}
    for ins in prog.instrs:
        if ins.op == "const":
            with np.errstate(over="ignore"):
                f = F32(ins.value)
            bits = int(np.array(f).view(np.uint32))
            if bits not in names:
                names[bits] = f"K{len(names)}"
                ns[names[bits]] = f
            by_value[ins.value] = names[bits]
    return by_value, ns


def _render(spec_expr: str, args: list[str]) -> str:
    a, b, c = (*args, "", "")[:3]
    return spec_expr.format(a=a, b=b, c=c)


def array_source(prog: Program, consts: dict[float, str]) -> str:
    """def _batch(I0, I1, O0, O1): inputs (n, B) float32, outputs filled in place."""
    body = []
    for ins in prog.instrs:
        if ins.op == "const":
            body.append(f"w{ins.out} = {consts[ins.value]}")
        elif ins.op == "input":
            body.append(f"w{ins.out} = I{ins.port}[{ins.nz}]")
        elif ins.op == "output":
            body.append(f"O{ins.port}[{ins.nz}] = w{ins.args[0]}")
        else:
            spec = BY_NAME[ins.op]
            target = f"w{ins.out}" if ins.out2 < 0 else f"w{ins.out}, w{ins.out2}"
            body.append(f"{target} = {_render(spec.np_array, [f'w{a}' for a in ins.args])}")
    return "def _batch(I0, I1, O0, O1):\n    " + "\n    ".join(body) + "\n"


def scalar_source(prog: Program, consts: dict[float, str]) -> str:
    """def _step(I0, I1): sequences of np.float32 -> (tuple of outputs, tuple of next state)."""
    reg: dict[int, str] = {}
    level: dict[str, int] = {}
    plain: dict[int, list[str]] = defaultdict(list)  # level -> statements
    calls: dict[int, dict[str, list[tuple[str, list[str]]]]] = defaultdict(lambda: defaultdict(list))
    outputs: dict[tuple[int, int], str] = {}
    n = 0
    for ins in prog.instrs:
        if ins.op == "output":
            outputs[(ins.port, ins.nz)] = reg[ins.args[0]]
            continue
        args = [reg[a] for a in ins.args]
        lv = max((level[a] for a in args), default=0)
        name = f"v{n}"
        n += 1
        if ins.op == "const":
            stmt = f"{name} = {consts[ins.value]}"
        elif ins.op == "input":
            stmt = f"{name} = I{ins.port}[{ins.nz}]"
        else:
            spec = BY_NAME[ins.op]
            if spec.np_scalar is None:  # batched math call, result available one level later
                if ins.out2 >= 0:  # two results (sincos): both names, one batched call
                    second = f"v{n}"
                    n += 1
                    calls[lv][spec.math].append(((name, second), args))
                    level[second] = lv + 1
                    reg[ins.out2] = second
                else:
                    calls[lv][spec.math].append((name, args))
                level[name] = lv + 1
                reg[ins.out] = name
                continue
            stmt = f"{name} = {_render(spec.np_scalar, args)}"
        plain[lv].append(stmt)
        level[name] = lv
        reg[ins.out] = name
    body = []
    top = max(list(plain) + list(calls), default=0)
    for lv in range(top + 1):
        body += plain.get(lv, [])
        for fn, items in sorted(calls.get(lv, {}).items()):
            if isinstance(items[0][0], tuple):  # two results per item: (firsts,), (seconds,) = fn(...)
                results = ", ".join("(" + ", ".join(r[k] for r, _ in items) + ",)" for k in range(2))
            else:
                results = ", ".join(r for r, _ in items) + ","
            arity = len(items[0][1])
            cols = [f"array(({', '.join(a[i] for _, a in items)},), F32)" for i in range(arity)]
            body.append(f"{results} = {fn}({', '.join(cols)})")
    outs = []
    for port, size in enumerate(prog.out_sizes):
        outs.append("(" + ", ".join(outputs[(port, k)] for k in range(size)) + ",)")
    body.append(f"return {', '.join(outs)}")
    return "def _step(I0, I1):\n    " + "\n    ".join(body) + "\n"


class Replay32:
    """The compiled replay of one program."""

    def __init__(self, prog: Program) -> None:
        self.program = prog
        consts, cns = _const_names(prog)
        self._ns = dict(_NS_BASE)
        self._ns.update(cns)
        self._consts = consts
        self._batch = None
        self._step = None

    def _compile(self, src: str, fname: str):
        code = compile(src, f"<replay32 {self.program.name} {fname}>", "exec")
        ns = dict(self._ns)
        exec(code, ns)  # noqa: S102 - our own generated straight-line code
        return ns[fname]

    def step(self, inputs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sample: float32 1-D arrays in, float32 1-D arrays out."""
        if self._step is None:
            self._step = self._compile(scalar_source(self.program, self._consts), "_step")
        i0 = list(np.asarray(inputs, dtype=F32).reshape(-1))
        i1 = list(np.asarray(state, dtype=F32).reshape(-1))
        self._check(len(i0), len(i1))
        with np.errstate(all="ignore"):
            y, xn = self._step(i0, i1)
        return np.array(y, dtype=F32), np.array(xn, dtype=F32)

    def batch(self, inputs: np.ndarray, state: np.ndarray, chunk: int = 16384) -> tuple[np.ndarray, np.ndarray]:
        """(B, n_in), (B, n_state) float32 -> (B, n_out), (B, n_state) float32."""
        if self._batch is None:
            self._batch = self._compile(array_source(self.program, self._consts), "_batch")
        u = np.atleast_2d(np.asarray(inputs, dtype=F32))
        x = np.atleast_2d(np.asarray(state, dtype=F32))
        if u.shape[0] != x.shape[0]:
            raise ValueError(f"batch sizes differ: inputs {u.shape[0]}, state {x.shape[0]}")
        self._check(u.shape[1], x.shape[1])
        b = u.shape[0]
        y = np.empty((b, self.program.out_sizes[0]), dtype=F32)
        xn = np.empty((b, self.program.out_sizes[1]), dtype=F32)
        for s in range(0, b, chunk):
            e = min(b, s + chunk)
            i0 = np.ascontiguousarray(u[s:e].T)
            i1 = np.ascontiguousarray(x[s:e].T)
            o0 = np.empty((y.shape[1], e - s), dtype=F32)
            o1 = np.empty((xn.shape[1], e - s), dtype=F32)
            with np.errstate(all="ignore"):
                self._batch(i0, i1, o0, o1)
            y[s:e] = o0.T
            xn[s:e] = o1.T
        return y, xn

    def _check(self, n_in: int, n_state: int) -> None:
        if (n_in, n_state) != tuple(self.program.in_sizes):
            raise ValueError(f"{self.program.name}: expected {self.program.in_sizes[0]} inputs and "
                             f"{self.program.in_sizes[1]} state values, got {n_in} and {n_state}")
