"""The CasADi step evaluated in double precision: the reference the float32 cores are measured against.

The step runs CasADi's own evaluation of the law's Function through ``Function.buffer()``: the
arguments and results are numpy arrays CasADi reads and writes in place, so a step pays CasADi's
virtual machine and not the Python call's conversions (about 50 us against 160 us for the
shipped law). It is the same evaluation as ``law.function(u, x)``, bit for bit
(``tests/test_casadi64_core.py``); ``tools/bench_cores.py`` times both.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..interrupts import is_mangled_interrupt
from ..law.step import Law


class CasadiCore:
    name = "casadi64"
    dtype = np.float64

    def __init__(self, law: Law) -> None:
        self.law = law
        self._f = law.function
        f = self._f
        if f.n_in() != 2 or f.n_out() != 2:
            raise ValueError(f"the law's Function {f.name()!r} has {f.n_in()} inputs and {f.n_out()} outputs; "
                             "a step Function takes (inputs, state) and returns (outputs, next state)")
        dense = all(f.sparsity_in(i).is_dense() and f.sparsity_out(i).is_dense() for i in range(2))
        if not dense:  # the buffer holds the nonzeros only: give it the Function with every entry stored
            kind = ca.MX if f.is_a("MXFunction") else ca.SX
            sym = [kind.sym(f"in{i}", *f.size_in(i)) for i in range(2)]
            f = ca.Function(f.name(), sym, [ca.densify(o) for o in f.call([ca.densify(v) for v in sym])])
        self._args = [np.zeros(f.nnz_in(i)) for i in range(2)]
        self._res = [np.zeros(f.nnz_out(i)) for i in range(2)]
        self._buffer, self._eval = f.buffer()
        for i in range(2):  # the buffer keeps pointers into these arrays: they live as long as the core
            self._buffer.set_arg(i, memoryview(self._args[i]))
            self._buffer.set_res(i, memoryview(self._res[i]))

    def step(self, inputs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One step on copies: the returned arrays are the caller's to keep."""
        for arg, value, what in zip(self._args, (inputs, state), ("inputs", "state")):
            value = np.asarray(value, dtype=float).ravel()
            if value.shape != arg.shape:
                raise ValueError(f"casadi64 core: {what} has {value.size} values, the law takes {arg.size}")
            arg[:] = value
        try:
            self._eval()
        except SystemError as exc:  # Ctrl-C / SIGTERM inside CasADi's code, come back as another error
            if is_mangled_interrupt(exc):
                raise KeyboardInterrupt from exc
            raise
        return self._res[0].copy(), self._res[1].copy()
