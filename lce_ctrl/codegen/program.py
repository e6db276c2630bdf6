"""The CasADi instruction list of a step, as a plain program.

``Program.from_function`` reads ``n_instructions`` / ``instruction_id`` /
``instruction_input`` / ``instruction_output`` / ``instruction_constant`` of an
SX Function once and checks that everything in it can be exported. By
default each CasADi ``if_else`` (four instructions) is then fused into one
``select`` with the same bits (``fuse.py``), on freshly allocated work slots;
``fuse=False`` keeps CasADi's own list and register allocation (``sz_w``
slots). The C emitter, the float32 replay and the cost model all walk the
program this returns, in its order.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import casadi as ca

from .errors import CodegenError
from .ops import BY_CODE, CASADI_NAMES, OP_CONST, OP_INPUT, OP_OUTPUT, supported_names


@dataclass(frozen=True)
class Instr:
    """One instruction: ``op`` is 'const', 'input', 'output' or an ``ops`` name.

    ``out``: work slot written (-1 for 'output'); ``args``: work slots read;
    ``port``/``nz``: function input/output index and element for 'input'/'output';
    ``value``: the double constant of 'const'; ``out2``: the second result's slot of an
    instruction with two (``fuse.py``'s ``sincos``: sin in ``out``, cos in ``out2``), else -1.
    """

    op: str
    out: int
    args: tuple[int, ...] = ()
    port: int = -1
    nz: int = -1
    value: float = 0.0
    out2: int = -1


@dataclass(frozen=True)
class Program:
    name: str
    n_work: int
    instrs: tuple[Instr, ...]
    in_names: tuple[str, ...]
    in_sizes: tuple[int, ...]
    out_names: tuple[str, ...]
    out_sizes: tuple[int, ...]

    @classmethod
    def from_function(cls, f: ca.Function, fuse: bool = True) -> "Program":
        """Read and validate ``f``; unsupported content raises :class:`CodegenError`.

        ``fuse``: fuse CasADi's ``if_else`` patterns into ``select`` (see the module docstring).
        """
        where = f"function '{f.name()}'"
        if not f.is_a("SXFunction"):
            raise CodegenError(f"{where}: only CasADi SX functions can be exported (got {f.class_name()}); "
                               "build the law from SX symbols")
        if f.has_free():
            raise CodegenError(f"{where}: has free symbols {f.get_free()}; every symbol must be a function input")
        for kind, n, sp, names in (("input", f.n_in(), f.sparsity_in, f.name_in),
                                   ("output", f.n_out(), f.sparsity_out, f.name_out)):
            for i in range(n):
                s = sp(i)
                if not (s.is_dense() and s.size2() == 1):
                    raise CodegenError(f"{where}: {kind} '{names(i)}' must be a dense column vector "
                                       f"(is {s.size1()}x{s.size2()} with {s.nnz()} nonzeros)")
        instrs = []
        for k in range(f.n_instructions()):
            code = int(f.instruction_id(k))
            ins = tuple(int(v) for v in f.instruction_input(k))
            outs = tuple(int(v) for v in f.instruction_output(k))
            if code == OP_CONST:
                instrs.append(Instr("const", outs[0], value=float(f.instruction_constant(k))))
            elif code == OP_INPUT:
                instrs.append(Instr("input", outs[0], port=ins[0], nz=ins[1]))
            elif code == OP_OUTPUT:
                instrs.append(Instr("output", -1, args=(ins[0],), port=outs[0], nz=outs[1]))
            elif code in BY_CODE:
                spec = BY_CODE[code]
                instrs.append(Instr(spec.name, outs[0], args=ins[:spec.arity]))
            else:
                name = CASADI_NAMES.get(code, f"opcode {code}")
                raise CodegenError(
                    f"{where}: cannot export CasADi operation {name} (instruction {k} of "
                    f"{f.n_instructions()}): it has no float32 implementation in lce_math. "
                    f"Rewrite the law without it; supported: {', '.join(supported_names())}")
        prog = cls(f.name(), int(f.sz_w()), tuple(instrs),
                   tuple(f.name_in(i) for i in range(f.n_in())), tuple(f.nnz_in(i) for i in range(f.n_in())),
                   tuple(f.name_out(i) for i in range(f.n_out())), tuple(f.nnz_out(i) for i in range(f.n_out())))
        prog._check_outputs(where)
        if fuse:
            from .fuse import fuse_selects  # fuse builds on Program

            return fuse_selects(prog)
        return prog

    def _check_outputs(self, where: str) -> None:
        seen = Counter((i.port, i.nz) for i in self.instrs if i.op == "output")
        for port, size in enumerate(self.out_sizes):
            missing = [nz for nz in range(size) if seen[(port, nz)] != 1]
            if missing:
                raise CodegenError(f"{where}: output '{self.out_names[port]}' elements {missing[:8]} "
                                   "are not written exactly once by the instruction list")

    def op_counts(self) -> dict[str, int]:
        """Instructions per op name, most frequent first (ties by name)."""
        c = Counter(i.op for i in self.instrs)
        return dict(sorted(c.items(), key=lambda kv: (-kv[1], kv[0])))
