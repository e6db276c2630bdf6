"""The operations the exporter supports: one table, read by the C emitter,
the float32 replay (``lce_ctrl.reference.replay32``) and the cost model.

Each CasADi opcode maps to one :class:`OpSpec` with three renderings of the
same float32 operation sequence:

- ``c``: a C99 expression on work-vector elements (``{a}``, ``{b}``, and ``{c}``
  for the three-operand ``select``);
- ``np_array``: a numpy expression on float32 arrays (vectorised replay);
- ``np_scalar``: the same on ``np.float32`` scalars (the fast single step),
  or ``None`` when the op is one of the heavier ``lce_math`` functions, which
  the scalar replay batches into one ``fmath32`` call per dependency level.

Selects never multiply by 0 or 1 (``c ? y : 0.0f``), so a NaN in the unused
branch cannot leak. Truth values are C's: any non-zero float, NaN included, is
true; comparisons and logic produce exactly 0.0f / 1.0f.

``primitives``: the primitive operations of the op itself at the top level
(operand loads and the result store are added by ``cost.py``); a math call adds
``call`` plus that function's ``fmath32.OP_COSTS``.

The four cheapest math functions (fabs, fmin, fmax, sign: one or two compares
and selects) are written inline in the C statement instead of calling
``lce_<name>f``: the expression is that function's body from ``lce_math.c``,
the same compares and selects in the same order (so the bits are the same),
without the call. Their cost is then ``OP_COSTS`` without ``call``. An
operand macro such as ``LCE_W(k)`` appears more than once in the expression;
it is a plain read of a work slot (the compiler loads it once).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca


@dataclass(frozen=True)
class OpSpec:
    name: str
    casadi: str
    arity: int
    c: str
    np_array: str
    np_scalar: str | None
    math: str | None = None  # fmath32 function called (lce_<math>f in C)
    primitives: dict[str, int] = field(default_factory=dict)


def _cmp(name: str, casadi: str, sym: str) -> OpSpec:
    return OpSpec(name, casadi, 2, f"({{a}} {sym} {{b}}) ? 1.0f : 0.0f",
                  f"({{a}} {sym} {{b}}).astype(F32)", f"ONE if {{a}} {sym} {{b}} else ZERO",
                  primitives={"cmp": 1, "select": 1})


def _math(name: str, casadi: str, arity: int, scalar: str | None = None, c_inline: str | None = None) -> OpSpec:
    """A math op: a call of ``lce_<name>f``, or ``c_inline`` (the function's body, no call)."""
    args = "{a}" if arity == 1 else "{a}, {b}"
    if c_inline is not None:
        return OpSpec(name, casadi, arity, c_inline, f"{name}({args})", scalar, math=name)
    return OpSpec(name, casadi, arity, f"lce_{name}f({args})", f"{name}({args})", scalar,
                  math=name, primitives={"call": 1})


_SPECS = [
    OpSpec("assign", "OP_ASSIGN", 1, "{a}", "{a}", "{a}"),
    OpSpec("add", "OP_ADD", 2, "{a} + {b}", "{a} + {b}", "{a} + {b}", primitives={"add": 1}),
    OpSpec("sub", "OP_SUB", 2, "{a} - {b}", "{a} - {b}", "{a} - {b}", primitives={"add": 1}),
    OpSpec("mul", "OP_MUL", 2, "{a} * {b}", "{a} * {b}", "{a} * {b}", primitives={"mul": 1}),
    OpSpec("div", "OP_DIV", 2, "{a} / {b}", "{a} / {b}", "{a} / {b}", primitives={"div": 1}),
    OpSpec("neg", "OP_NEG", 1, "-{a}", "-{a}", "-{a}", primitives={"add": 1}),
    OpSpec("sq", "OP_SQ", 1, "{a} * {a}", "{a} * {a}", "{a} * {a}", primitives={"mul": 1}),
    OpSpec("twice", "OP_TWICE", 1, "2.0f * {a}", "TWO * {a}", "TWO * {a}", primitives={"mul": 1}),
    OpSpec("inv", "OP_INV", 1, "1.0f / {a}", "ONE / {a}", "ONE / {a}", primitives={"div": 1}),
    _cmp("lt", "OP_LT", "<"),
    _cmp("le", "OP_LE", "<="),
    _cmp("eq", "OP_EQ", "=="),
    _cmp("ne", "OP_NE", "!="),
    OpSpec("not", "OP_NOT", 1, "({a} != 0.0f) ? 0.0f : 1.0f", "({a} == ZERO).astype(F32)",
           "ZERO if {a} else ONE", primitives={"cmp": 1, "select": 1}),
    OpSpec("and", "OP_AND", 2, "(({a} != 0.0f) && ({b} != 0.0f)) ? 1.0f : 0.0f", "logical_and({a}, {b}).astype(F32)",
           "ONE if ({a} and {b}) else ZERO", primitives={"cmp": 2, "select": 1}),
    OpSpec("or", "OP_OR", 2, "(({a} != 0.0f) || ({b} != 0.0f)) ? 1.0f : 0.0f", "logical_or({a}, {b}).astype(F32)",
           "ONE if ({a} or {b}) else ZERO", primitives={"cmp": 2, "select": 1}),
    OpSpec("if_else_zero", "OP_IF_ELSE_ZERO", 2, "({a} != 0.0f) ? {b} : 0.0f", "where({a}, {b}, ZERO)",
           "{b} if {a} else ZERO", primitives={"cmp": 1, "select": 1}),
    # Cheap lce_math functions, inline in C too (the bodies of lce_fabsf/fminf/fmaxf/signf).
    _math("fabs", "OP_FABS", 1, "(ZERO - {a}) if {a} <= ZERO else {a}",
          "({a} <= 0.0f) ? (0.0f - {a}) : {a}"),
    _math("fmin", "OP_FMIN", 2, "(({a} if {a} < {b} else {b}) if {b} >= {b} else {a})",
          "({b} >= {b}) ? (({a} < {b}) ? {a} : {b}) : {a}"),
    _math("fmax", "OP_FMAX", 2, "(({a} if {a} > {b} else {b}) if {b} >= {b} else {a})",
          "({b} >= {b}) ? (({a} > {b}) ? {a} : {b}) : {a}"),
    _math("sign", "OP_SIGN", 1, "(ONE if {a} > ZERO else (MONE if {a} < ZERO else {a}))",
          "({a} > 0.0f) ? 1.0f : (({a} < 0.0f) ? -1.0f : {a})"),
    _math("floor", "OP_FLOOR", 1),
    _math("sqrt", "OP_SQRT", 1),
    _math("sin", "OP_SIN", 1),
    _math("cos", "OP_COS", 1),
    _math("tanh", "OP_TANH", 1),
    _math("exp", "OP_EXP", 1),
    _math("atan2", "OP_ATAN2", 2),  # CasADi's atan2(y, x): a = y, b = x
    # Not CasADi opcodes: codegen/fuse.py's fmin / fmax of a constant b that is not NaN, whose
    # `b >= b` test (C99's "NaN operands are ignored") is always true: the same bits without it.
    OpSpec("fmin_const", "", 2, "({a} < {b}) ? {a} : {b}", "where({a} < {b}, {a}, {b})",
           "({a} if {a} < {b} else {b})", primitives={"cmp": 1, "select": 1}),
    OpSpec("fmax_const", "", 2, "({a} > {b}) ? {a} : {b}", "where({a} > {b}, {a}, {b})",
           "({a} if {a} > {b} else {b})", primitives={"cmp": 1, "select": 1}),
    # Not a CasADi opcode: codegen/fuse.py's floor of a value that fmin / fmax of constants in
    # [0, 2^22] keep there (never NaN or -0): rounding by adding and taking away 2^23 (exact for
    # 0 <= a <= 2^22; ties to even), one down if that rounded up; the same bits as lce_floorf.
    # The rounded value appears three times: one common subexpression, computed once.
    OpSpec("floor_bounded", "", 1,
           "((({a} + 0x1p+23f) - 0x1p+23f) > {a}) ? ((({a} + 0x1p+23f) - 0x1p+23f) - 1.0f) "
           ": (({a} + 0x1p+23f) - 0x1p+23f)",
           "where(((({a} + M23) - M23) > {a}), ((({a} + M23) - M23) - ONE), (({a} + M23) - M23))",
           "(((({a} + M23) - M23) - ONE) if ((({a} + M23) - M23) > {a}) else (({a} + M23) - M23))",
           primitives={"add": 3, "cmp": 1, "select": 1}),
    # Not a CasADi opcode: codegen/fuse.py's sin and cos of one angle as one call (two results:
    # sin in out, cos in out2, written through the pointer {d}); the bits of lce_sinf and lce_cosf.
    OpSpec("sincos", "", 1, "lce_sincosf({a}, &{d})", "sincos({a})", None, math="sincos",
           primitives={"call": 1, "store": 1}),
    # Not a CasADi opcode: codegen/fuse.py's one instruction for CasADi's if_else(a, b, c)
    # (!a, two if_else_zero and their sum); the + 0 turns -0 into +0 as that sum does.
    OpSpec("select", "", 3, "({a} != 0.0f) ? ({b} + 0.0f) : ({c} + 0.0f)", "where({a}, {b} + ZERO, {c} + ZERO)",
           "({b} + ZERO) if {a} else ({c} + ZERO)", primitives={"cmp": 1, "select": 1, "add": 1}),
]

#: CasADi opcode (int) -> spec, for the arithmetic ops
BY_CODE: dict[int, OpSpec] = {int(getattr(ca, s.casadi)): s for s in _SPECS if s.casadi}
#: short name -> spec
BY_NAME: dict[str, OpSpec] = {s.name: s for s in _SPECS}

OP_CONST = int(ca.OP_CONST)
OP_INPUT = int(ca.OP_INPUT)
OP_OUTPUT = int(ca.OP_OUTPUT)

#: every CasADi opcode name by code, for error messages
CASADI_NAMES: dict[int, str] = {int(v): k for k, v in vars(ca).items()
                                if k.startswith("OP_") and isinstance(v, int)}


def supported_names() -> list[str]:
    return ["OP_CONST", "OP_INPUT", "OP_OUTPUT"] + [s.casadi for s in _SPECS if s.casadi]
