"""CasADi's if_else fused into one select, fmin / fmax of a constant without their NaN test
(codegen/fuse.py): fewer instructions and cycles, the same bits."""

from __future__ import annotations

import casadi as ca
import numpy as np

from lce_ctrl.codegen.fuse import fuse_selects
from lce_ctrl.codegen.program import Program
from lce_ctrl.reference.replay32 import Replay32

from toolkit import build_program_core, outputs_three_ways


def assert_same_bits(y: np.ndarray, want: np.ndarray) -> None:
    """The same float32 bits, any NaN matching any NaN."""
    same = (y.view(np.uint32) == want.view(np.uint32)) | (np.isnan(y) & np.isnan(want))
    assert same.all(), (np.argwhere(~same)[:5], y[~same][:5], want[~same][:5])


def step_of(outputs: list[ca.SX], u: ca.SX, x: ca.SX) -> ca.Function:
    return ca.Function("f", [u, x], [ca.vertcat(*outputs), x], ["inputs", "state"], ["outputs", "next_state"])


def test_one_if_else_becomes_one_select_of_the_same_operands():
    u, x = ca.SX.sym("u", 3), ca.SX.sym("x", 1)
    f = step_of([ca.if_else(u[0], u[1], u[2])], u, x)
    raw, fused = Program.from_function(f, fuse=False), Program.from_function(f)
    assert raw.op_counts()["if_else_zero"] == 2 and raw.op_counts()["not"] == 1
    ops = [i.op for i in fused.instrs if i.op not in ("input", "output")]
    assert ops == ["select"]
    assert len(raw.instrs) - len(fused.instrs) == 3  # not, two if_else_zero and the add: one select
    sel = next(i for i in fused.instrs if i.op == "select")
    loads = {i.out: i.nz for i in fused.instrs if i.op == "input" and i.port == 0}
    assert [loads[a] for a in sel.args] == [0, 1, 2]  # condition, then, else


def test_the_negated_branch_first_in_the_sum_is_fused_with_the_same_branches():
    """if_else_zero(!c, b) + if_else_zero(c, a), the sum's operands the other way round: still
    c ? a : b, as a select of (c, a, b), and the replay gives a for c true and b for c false."""
    u, x = ca.SX.sym("u", 3), ca.SX.sym("x", 1)
    t = ca.if_else(u[0], u[1], u[2])
    f = step_of([t.dep(1) + t.dep(0)], u, x)                   # ((!c) ? b : 0) + (c ? a : 0)
    fused = Program.from_function(f)
    assert [i.op for i in fused.instrs if i.op not in ("input", "output")] == ["select"]
    sel = next(i for i in fused.instrs if i.op == "select")
    loads = {i.out: i.nz for i in fused.instrs if i.op == "input" and i.port == 0}
    assert [loads[a] for a in sel.args] == [0, 1, 2]          # condition, then, else
    rep = Replay32(fused)
    for c, want in ((1.0, 3.0), (0.0, 7.0)):
        y, _ = rep.step(np.array([c, 3.0, 7.0], np.float32), np.zeros(1, np.float32))
        assert y[0] == want

def test_a_value_read_elsewhere_is_not_fused_and_a_shared_negation_stays():
    u, x = ca.SX.sym("u", 4), ca.SX.sym("x", 1)
    c, a, b = u[0], u[1], u[2]
    t = ca.if_else(c, a, b)          # if_else_zero(c, a) + if_else_zero(!c, b)
    then_part = t.dep(0)             # if_else_zero(c, a), read again below: t stays four instructions
    t2 = ca.if_else(c, b, u[3])      # a second if_else on c: fused
    negation = t2.dep(1).dep(0)      # its !c, read by an output as well: kept
    f = step_of([t, then_part + u[3], t2, negation], u, x)
    fused = Program.from_function(f)
    counts = fused.op_counts()
    assert counts["select"] == 1
    assert counts["if_else_zero"] == 2 and counts["add"] == 2 and counts["not"] == 2  # t stays; t2's !c is read


def test_the_select_keeps_the_sums_signed_zero_and_nan_rules():
    """CasADi's sum gives +0 for a -0 branch (-0 + 0 = +0) and takes the first branch for a
    NaN condition (NaN is true, !NaN is 0). Hand-written rows, on C, batch and single step."""
    u, x = ca.SX.sym("u", 3), ca.SX.sym("x", 1)
    prog = Program.from_function(step_of([ca.if_else(u[0], u[1], u[2])], u, x))
    lib, _ = build_program_core(prog, "fuse")
    nan, inf = np.float32(np.nan), np.float32(np.inf)
    rows = [  # c, a, b -> expected
        (1.0, -0.0, 5.0, 0.0), (0.0, 5.0, -0.0, 0.0), (-0.0, 5.0, 7.0, 7.0), (nan, 3.0, 7.0, 3.0),
        (1.0, -inf, 7.0, -inf), (0.0, 3.0, nan, nan), (2.5, 1e-45, 7.0, 1e-45), (0.0, 3.0, -2.0, -2.0)]
    uu = np.array([r[:3] for r in rows], np.float32)
    xx = np.zeros((len(rows), 1), np.float32)
    want = np.array([r[3:] for r in rows], np.float32)
    for y in outputs_three_ways(prog, lib, uu, xx):
        assert_same_bits(y, want)


def test_the_law_fused_and_unfused_give_the_same_bits_on_fewer_instructions_and_slots(law):
    raw = Program.from_function(law.function, fuse=False)
    fused = fuse_selects(raw)
    assert fused == Program.from_function(law.function)
    assert raw.op_counts()["not"] > 0 and fused.op_counts()["select"] > 200
    assert fused.op_counts()["fmax_const"] > 200 and fused.op_counts()["fmin_const"] > 50
    assert len(fused.instrs) <= len(raw.instrs) - 2 * fused.op_counts()["select"]
    assert fused.n_work <= raw.n_work
    rng = np.random.default_rng(11)
    n = 4000
    u = rng.normal(0.0, 300.0, (n, raw.in_sizes[0])).astype(np.float32)
    x = rng.normal(0.0, 3.0, (n, raw.in_sizes[1])).astype(np.float32)
    x[::2, 0] = 1.0                      # initialised: the law's main path
    u[::7] = 0.0
    u[::11, 13:37] = -0.0                # obstacle slots of signed zeros
    u[::13, 3] = np.nan                  # a NaN input: the hold path
    x[::17, 5] = np.inf
    for a, b in zip(Replay32(raw).batch(u, x), Replay32(fused).batch(u, x)):
        assert_same_bits(a, b)


def test_fmin_fmax_of_a_constant_drop_only_the_nan_test_the_constant_cannot_fail():
    """fmax(a, 1) and fmin(a, 0): a NaN a gives the constant, a tie gives the constant (so -0 against
    +0 gives +0); fmax(a, NaN) keeps the NaN test and gives a. Hand-written rows, C, batch and step."""
    u, x = ca.SX.sym("u", 1), ca.SX.sym("x", 1)
    a = u[0]
    f = step_of([ca.fmax(a, 1.0), ca.fmin(a, 0.0), ca.fmax(a, ca.SX(np.nan))], u, x)
    prog = Program.from_function(f)
    counts = prog.op_counts()
    assert counts["fmax_const"] == 1 and counts["fmin_const"] == 1 and counts["fmax"] == 1
    lib, _ = build_program_core(prog, "fconst")
    nan = np.nan
    rows = [  # a -> fmax(a, 1), fmin(a, 0), fmax(a, NaN)
        (nan, 1.0, 0.0, nan), (1.0, 1.0, 0.0, 1.0), (3.0, 3.0, 0.0, 3.0), (-5.0, 1.0, -5.0, -5.0),
        (0.0, 1.0, 0.0, 0.0), (-0.0, 1.0, 0.0, -0.0), (np.inf, np.inf, 0.0, np.inf), (-np.inf, 1.0, -np.inf, -np.inf)]
    uu = np.array([[r[0]] for r in rows], np.float32)
    xx = np.zeros((len(rows), 1), np.float32)
    want = np.array([r[1:] for r in rows], np.float32)
    for y in outputs_three_ways(prog, lib, uu, xx):
        assert_same_bits(y, want)


def test_floor_of_a_clip_by_nonnegative_constants_is_the_bounded_floor_with_lce_floorfs_bits():
    """floor(fmin(fmax(a, 1), 5)) and floor(fmax(fmin(a, 4.5), 0)) become floor_bounded; a floor of
    an unclipped value, of a clip with a negative bound, or of one beyond 2^22 stays lce_floorf
    (CasADi stores a -0 constant as +0, so a -0 bound cannot reach the rewrite). Every row: C,
    batch and single step against fmath32.floor of the clipped value."""
    from lce_ctrl.reference import fmath32 as fm

    u, x = ca.SX.sym("u", 1), ca.SX.sym("x", 1)
    a = u[0]
    fused_forms = [ca.floor(ca.fmin(ca.fmax(a, 1.0), 5.0)), ca.floor(ca.fmax(ca.fmin(a, 4.5), 0.0))]
    kept_forms = [ca.floor(a), ca.floor(ca.fmin(ca.fmax(a, -1.0), 5.0)), ca.floor(ca.fmin(ca.fmax(a, 0.0), 2.0**23))]
    prog = Program.from_function(step_of(fused_forms + kept_forms, u, x))
    counts = prog.op_counts()
    assert counts["floor_bounded"] == 2 and counts["floor"] == 3
    lib, _ = build_program_core(prog, "floorb")
    f32 = np.float32
    vals = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 0.49999997, 0.5, 1.0, 1.5, 2.5, 2.9999998, 3.0,
                     3.5, 4.4999995, 4.5, 4.5000005, 5.0, 7.0, -3.5, 1e-45, 8388607.0, 1e30, -1e30], f32)
    rng = np.random.default_rng(5)
    vals = np.concatenate([vals, rng.uniform(-2, 8, 2000).astype(f32)])
    uu, xx = vals[:, None], np.zeros((len(vals), 1), f32)
    fmax, fmin = fm.fmax, fm.fmin
    want = np.stack([fm.floor(fmin(fmax(vals, f32(1)), f32(5))), fm.floor(fmax(fmin(vals, f32(4.5)), f32(0))),
                     fm.floor(vals), fm.floor(fmin(fmax(vals, f32(-1)), f32(5))),
                     fm.floor(fmin(fmax(vals, f32(0)), f32(2**23)))], 1)
    for y in outputs_three_ways(prog, lib, uu, xx):
        assert_same_bits(y, want)


def test_the_law_takes_every_nearest_point_floor_bounded(law):
    """The nearest critical point's k = floor(clip(P t* + 1/2, 1, P)): one bounded floor per obstacle
    slot and link, and no lce_floorf call left there (the degenerate case's generator keeps its own)."""
    counts = Program.from_function(law.function).op_counts()
    assert counts["floor_bounded"] == law.cfg.max_obstacles * law.cfg.n_joints
    assert counts.get("floor", 0) == 1


def test_sin_and_cos_of_one_value_are_one_sincos_with_the_bits_of_both():
    """sin(a) with cos(a) (in either order) become one two-result sincos; sin(b) alone and cos(a + b)
    stay calls. C, batch and single step against fmath32's sin and cos, on special values."""
    from lce_ctrl.reference import fmath32 as fm

    u, x = ca.SX.sym("u", 2), ca.SX.sym("x", 1)
    a, b = u[0], u[1]
    ca_, sa = ca.cos(a), ca.sin(a)  # one node each (the law is built with CasADi's cse)
    outs = [ca_ * 2.0, sa, ca.sin(b), ca.cos(a + b), ca_ + sa]
    prog = Program.from_function(step_of(outs, u, x))
    counts = prog.op_counts()
    assert counts["sincos"] == 1 and counts["sin"] == 1 and counts["cos"] == 1
    sc = next(i for i in prog.instrs if i.op == "sincos")
    assert sc.out2 >= 0 and sc.out2 != sc.out
    lib, srcs = build_program_core(prog, "sincos")
    assert srcs["lce_core.c"].count("lce_sincosf(") == 1
    f32 = np.float32
    special = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 1e-45, np.pi / 2, -np.pi, 1e4, -3e5, 7.0, 1e30], f32)
    rng = np.random.default_rng(3)
    aa = np.concatenate([special, rng.uniform(-40, 40, 3000).astype(f32)])
    bb = np.concatenate([special[::-1], rng.uniform(-40, 40, 3000).astype(f32)])
    uu, xx = np.stack([aa, bb], 1), np.zeros((len(aa), 1), f32)
    want = np.stack([fm.cos(aa) * f32(2), fm.sin(aa), fm.sin(bb), fm.cos(aa + bb), fm.cos(aa) + fm.sin(aa)], 1)
    for y in outputs_three_ways(prog, lib, uu, xx):
        assert_same_bits(y, want)


def test_the_law_takes_each_joint_angle_sum_as_one_sincos(law):
    counts = Program.from_function(law.function).op_counts()
    assert counts["sincos"] == law.cfg.n_joints + 1 and "sin" not in counts and "cos" not in counts


def test_a_minus_zero_bound_keeps_the_floor_a_call():
    """CasADi stores -0 as +0, but the rewrite's own rule excludes it: fmax(v, -0) lets -0 through
    (+0 > -0 is false: -0), where floor_bounded's (a + 2^23) - 2^23 gives +0 and lce_floorf -0. A list
    built by hand with a -0 bound keeps lce_floorf; the same list with +0 takes floor_bounded."""
    from lce_ctrl.codegen.program import Instr

    def clipped_floor(low: float) -> dict[str, int]:
        instrs = (Instr("input", 0, port=0, nz=0), Instr("const", 1, value=low), Instr("fmax", 2, args=(0, 1)),
                  Instr("const", 3, value=5.0), Instr("fmin", 4, args=(2, 3)), Instr("floor", 5, args=(4,)),
                  Instr("output", -1, args=(5,), port=0, nz=0))
        return fuse_selects(Program("p", 6, instrs, ("x",), (1,), ("y",), (1,))).op_counts()

    assert clipped_floor(-0.0).get("floor") == 1 and "floor_bounded" not in clipped_floor(-0.0)
    assert clipped_floor(0.0).get("floor_bounded") == 1 and "floor" not in clipped_floor(0.0)


def test_a_floor_of_two_upper_bounds_keeps_the_call():
    """floor(fmin(fmin(a, 2), 5)) bounds a from above only: a = -0 passes both (-0 < 2: -0), and
    floor_bounded would give +0 where lce_floorf gives -0. Only an fmin inside an fmax (or the
    reverse) is a clip; two of one kind keep lce_floorf, in either order."""
    u, x = ca.SX.sym("u", 1), ca.SX.sym("x", 1)
    a = u[0]
    forms = [ca.floor(ca.fmin(ca.fmin(a, 2.0), 5.0)), ca.floor(ca.fmax(ca.fmax(a, 1.0), 3.0))]
    counts = Program.from_function(step_of(forms, u, x)).op_counts()
    assert counts["floor"] == 2 and "floor_bounded" not in counts, counts


def test_a_result_nobody_reads_gives_its_slot_back_at_once():
    """sincos of a whose cos is never read (a list built by hand: CasADi drops such a value): the
    cos's slot is free again after the instruction, so 2 * sin(a) needs 2 slots (a / sin, then the
    constant 2 in the cos's), not 3."""
    from lce_ctrl.codegen.program import Instr

    instrs = (Instr("input", 0, port=0, nz=0), Instr("sin", 1, args=(0,)), Instr("cos", 2, args=(0,)),
              Instr("const", 3, value=2.0), Instr("mul", 4, args=(1, 3)), Instr("output", -1, args=(4,), port=0, nz=0))
    prog = fuse_selects(Program("p", 5, instrs, ("x",), (1,), ("y",), (1,)))
    assert [i.op for i in prog.instrs] == ["input", "sincos", "const", "mul", "output"]
    assert prog.n_work == 2
    sincos, const = prog.instrs[1], prog.instrs[2]
    assert (sincos.out, sincos.out2, const.out) == (0, 1, 1)


def test_two_branches_of_different_conditions_are_not_a_select():
    """(c1 ? a : 0) + (!c2 ? b : 0) is no if_else: with c1 true and c2 false it is a + b, which one
    select of c1 cannot give. Built by hand (four inputs c1, c2, a, b): nothing is fused."""
    from lce_ctrl.codegen.program import Instr

    instrs = tuple(Instr("input", k, port=0, nz=k) for k in range(4)) + (
        Instr("not", 4, args=(1,)), Instr("if_else_zero", 5, args=(0, 2)), Instr("if_else_zero", 6, args=(4, 3)),
        Instr("add", 7, args=(5, 6)), Instr("output", -1, args=(7,), port=0, nz=0))
    prog = fuse_selects(Program("p", 8, instrs, ("x",), (4,), ("y",), (1,)))
    assert [i.op for i in prog.instrs][4:] == ["not", "if_else_zero", "if_else_zero", "add", "output"]


def test_a_branch_of_a_fused_select_still_counts_as_read_by_it():
    """a = (c2 ? t : 0) is the then-branch of r1 = if_else(c, a, b) and a term of r2 = a + (!c2 ? u : 0).
    Fusing r1 moves the read of a from its if_else_zero to the select: a is still read twice, so r2
    (whose a has another reader) must stay an add; fused, a would be gone while r1's select reads it."""
    from lce_ctrl.codegen.program import Instr

    c, c2, t, u, b = range(5)
    instrs = tuple(Instr("input", k, port=0, nz=k) for k in range(5)) + (
        Instr("not", 5, args=(c2,)), Instr("if_else_zero", 6, args=(c2, t)), Instr("if_else_zero", 7, args=(5, u)),
        Instr("not", 8, args=(c,)), Instr("if_else_zero", 9, args=(c, 6)), Instr("if_else_zero", 10, args=(8, b)),
        Instr("add", 11, args=(9, 10)), Instr("add", 12, args=(6, 7)),
        Instr("output", -1, args=(11,), port=0, nz=0), Instr("output", -1, args=(12,), port=0, nz=1))
    prog = fuse_selects(Program("p", 13, instrs, ("x",), (5,), ("y",), (2,)))
    counts = prog.op_counts()
    assert {op: counts.get(op, 0) for op in ("select", "add", "if_else_zero", "not")} == \
        {"select": 1, "add": 1, "if_else_zero": 2, "not": 1}, counts
