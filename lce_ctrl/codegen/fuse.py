"""Fewer instructions, the same bits: four rewrites of CasADi's instruction list.

**One select for CasADi's ``if_else``.** CasADi has no three-operand select:
``if_else(c, a, b)`` becomes four instructions, ``n = !c``,
``x = if_else_zero(c, a)``, ``y = if_else_zero(n, b)``, ``r = x + y``.
:func:`fuse_selects` rewrites each such ``r`` whose ``x`` and ``y`` have no
other reader into one ``select`` instruction,

    r = c ? (a + 0.0f) : (b + 0.0f)

which is the same float32 value as the four: with ``c`` true (any non-zero
value, NaN included) ``x + y`` is ``a + 0``, else ``0 + b``. The ``+ 0.0f`` is
kept because it is not a no-op: it turns -0 into +0, as the sum does (and IEEE
addition is commutative, so ``0 + b`` and ``b + 0`` are the same bits). A
``!c`` that only fused selects read is dropped too.

**fmin / fmax of a constant.** C99's fmin(a, b) and fmax(a, b) ignore a NaN
operand: ``lce_math`` spells fmax as ``b >= b ? (a > b ? a : b) : a``. When
``b`` is a constant that is not NaN, ``b >= b`` is always true, and
``fmax_const`` is ``a > b ? a : b`` (``fmin_const`` likewise with ``<``): the
same result for every ``a``, NaN included (``NaN > b`` is false: ``b``).

**floor of a clipped value.** ``floor(fmin(fmax(v, c1), c2))`` with constants in [0, 2^22]
is ``floor_bounded``: ``r = (a + 2^23) - 2^23``, one less if ``r > a``: exact there, about a
third of lce_floorf's cost and no call (:func:`_bounded_floors`).

**sin and cos of one angle.** The chain's forward kinematics takes sin and cos of each
joint angle sum. ``sincos`` computes both from one argument reduction (``lce_sincosf``: the
bits of ``lce_sinf`` and ``lce_cosf``), an instruction with two results (:func:`_sin_cos_pairs`).

The rewritten list is no longer CasADi's, so its work slots are allocated
here again (a linear scan: a slot is reused after the last read of its value),
in the same instruction order. The C emitter, the float32 replay and the cost
model all walk the rewritten program, so C and replay still agree bit for
bit; the tests also compare the rewritten against CasADi's program.
"""

from __future__ import annotations

import heapq
import math
from collections import Counter
from dataclasses import dataclass, replace

from .program import Instr, Program


@dataclass(frozen=True)
class _Node:
    ins: Instr
    args: tuple[int, ...]  # node ids (outputs: the value written)


def _ssa(prog: Program) -> list[_Node]:
    slot_node: dict[int, int] = {}
    nodes: list[_Node] = []
    for ins in prog.instrs:
        nodes.append(_Node(ins, tuple(slot_node[a] for a in ins.args)))
        if ins.op != "output":
            slot_node[ins.out] = len(nodes) - 1
    return nodes


def fuse_selects(prog: Program) -> Program:
    """``prog`` with the module docstring's four rewrites: every fusable ``if_else`` pattern as one
    ``select``, fmin / fmax of a constant in their ``_const`` form, floors of clipped values as
    ``floor_bounded``, and sin / cos pairs of one value as ``sincos`` (the name is the first's)."""
    nodes = _ssa(prog)
    uses = Counter(a for nd in nodes for a in nd.args)
    for i, nd in enumerate(nodes):
        if nd.ins.op != "add":
            continue
        x, y = nd.args
        if uses[x] != 1 or uses[y] != 1 or x == y:
            continue
        nx, ny = nodes[x], nodes[y]
        if nx.ins.op != "if_else_zero" or ny.ins.op != "if_else_zero":
            continue
        cx, cy = nx.args[0], ny.args[0]
        if nodes[cy].ins.op == "not" and nodes[cy].args[0] == cx:
            cond, then, other, negation = cx, nx.args[1], ny.args[1], cy
        elif nodes[cx].ins.op == "not" and nodes[cx].args[0] == cy:
            cond, then, other, negation = cy, ny.args[1], nx.args[1], cx
        else:
            continue
        nodes[i] = _Node(Instr("select", -1), (cond, then, other))
        for dead in (x, y):
            nodes[dead] = _Node(Instr("dead", -1), ())
        uses[x] = uses[y] = 0
        uses[nx.args[0]] -= 1
        uses[ny.args[0]] -= 1
        uses[nx.args[1]] -= 1
        uses[ny.args[1]] -= 1
        uses.update((cond, then, other))
        if uses[negation] == 0:
            uses[nodes[negation].args[0]] -= 1
            nodes[negation] = _Node(Instr("dead", -1), ())
    _constant_bounds(nodes)
    _bounded_floors(nodes)
    pairs = _sin_cos_pairs(nodes)
    return _reallocate(prog, nodes, pairs)


#: fmin / fmax -> the form for a second operand that is a constant, not NaN
_CONST_FORM = {"fmin": "fmin_const", "fmax": "fmax_const"}


def _constant_bounds(nodes: list[_Node]) -> None:
    """fmin / fmax whose second operand is a constant that is not NaN: their ``_const`` form, in place."""
    for i, nd in enumerate(nodes):
        if nd.ins.op in _CONST_FORM:
            b = nodes[nd.args[1]].ins
            if b.op == "const" and not math.isnan(b.value):
                nodes[i] = _Node(replace(nd.ins, op=_CONST_FORM[nd.ins.op]), nd.args)


#: the largest bound for which ``floor_bounded``'s rounding by 2^23 is exact
_FLOOR_BOUND = 2.0**22


def _nonnegative_constant(nd: _Node) -> bool:
    """A constant in [+0, 2^22] (not -0, not NaN)."""
    v = nd.ins.value
    return nd.ins.op == "const" and 0.0 <= v <= _FLOOR_BOUND and math.copysign(1.0, v) > 0


def _bounded_floors(nodes: list[_Node]) -> None:
    """floor of fmin_const(fmax_const(v, c1), c2) (or fmax_const(fmin_const(v, c2), c1)) with both
    constants in [+0, 2^22]: ``floor_bounded``, in place.

    The clip keeps its value in [min(c1, c2), max(c1, c2)] and never lets a NaN or -0 through
    (fmax_const / fmin_const of a NaN give the constant; a -0 gets through an inner fmin_const only,
    and the outer fmax_const then gives its constant, +0 or larger), which is where
    ``floor_bounded`` gives lce_floorf's bits.
    The law clips before it takes the floor where it can (the nearest critical point), for this.
    """
    pair = {"fmin_const": "fmax_const", "fmax_const": "fmin_const"}
    for i, nd in enumerate(nodes):
        if nd.ins.op != "floor":
            continue
        outer = nodes[nd.args[0]]
        if outer.ins.op not in pair or not _nonnegative_constant(nodes[outer.args[1]]):
            continue
        inner = nodes[outer.args[0]]
        if inner.ins.op == pair[outer.ins.op] and _nonnegative_constant(nodes[inner.args[1]]):
            nodes[i] = _Node(replace(nd.ins, op="floor_bounded"), nd.args)


def _sin_cos_pairs(nodes: list[_Node]) -> dict[int, tuple[int, int]]:
    """sin(a) and cos(a) of one value a: one ``sincos`` at the first of the two, in place.

    Returns {position of the sincos: (id of the sin value, id of the cos value)}; the later of
    the two nodes becomes a ``second`` placeholder (its value is the sincos's second result).
    """
    first: dict[tuple[str, int], int] = {}
    for i, nd in enumerate(nodes):
        if nd.ins.op in ("sin", "cos"):
            first.setdefault((nd.ins.op, nd.args[0]), i)
    pairs: dict[int, tuple[int, int]] = {}
    for (op, arg), s in first.items():
        if op != "sin" or ("cos", arg) not in first:
            continue
        c = first[("cos", arg)]
        at, later = min(s, c), max(s, c)
        nodes[at] = _Node(Instr("sincos", -1), (arg,))
        nodes[later] = _Node(Instr("second", -1), ())
        pairs[at] = (s, c)
    return pairs


def _reallocate(prog: Program, nodes: list[_Node], pairs: dict[int, tuple[int, int]] | None = None) -> Program:
    """The live nodes as instructions, in order, on freshly allocated work slots.

    ``pairs``: the two-result instructions (:func:`_sin_cos_pairs`), whose second value is
    written at the first's position and read under its own node id."""
    last: dict[int, int] = {}
    for i, nd in enumerate(nodes):
        for a in nd.args:
            last[a] = i
    free: list[int] = []
    n_work = 0
    slot: dict[int, int] = {}
    out: list[Instr] = []
    pairs = pairs or {}

    def take(value: int, at: int) -> int:
        nonlocal n_work
        if value not in last:  # a value nobody reads (CasADi lists none; kept so that nothing is lost)
            last[value] = at
        if free:
            s = heapq.heappop(free)
        else:
            s, n_work = n_work, n_work + 1
        slot[value] = s
        return s

    for i, nd in enumerate(nodes):
        if nd.ins.op in ("dead", "second"):
            continue
        args = tuple(slot[a] for a in nd.args)
        for a in set(nd.args):  # operands read for the last time: their slots are free for this result
            if last[a] == i:
                heapq.heappush(free, slot[a])
        if nd.ins.op == "output":
            out.append(replace(nd.ins, args=args))
            continue
        results = pairs.get(i, (i,))
        slots = [take(v, i) for v in results]
        out.append(replace(nd.ins, out=slots[0], args=args, out2=slots[1] if len(slots) > 1 else -1))
        for v, s in zip(results, slots):
            if last[v] == i:
                heapq.heappush(free, s)
    return replace(prog, n_work=n_work, instrs=tuple(out))
