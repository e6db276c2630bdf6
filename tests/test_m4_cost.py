"""The step's fixed cost on the Cortex-M4F: the control-flow analysis on hand-made code, and the
measurement under QEMU against it (where arm-none-eabi-gcc and qemu-system-arm are installed)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from lce_ctrl.firmware import m4_cost
from lce_ctrl.firmware.m4_cost import (NoFixedCost, instructions_from_ticks, measure_many_vectors_cost_on_m4,
                                       measure_step_cost_on_m4, parse_cost_output)
from lce_ctrl.firmware.m4_paths import (UnknownControlFlow, disassemble, entry_points, find_loop, longest_path,
                                        parse_disassembly)
from lce_ctrl.firmware.qemu_m4 import M4RunError, missing_tools

ROOT = Path(__file__).resolve().parents[1]
needs_m4 = pytest.mark.skipif(missing_tools() is not None, reason=missing_tools() or "")

# A diamond (cbz picks one of two arms) with a call on the long arm, a helper of 3 instructions,
# and a tail call into the helper; in objdump's format (--no-show-raw-insn).
HELPER = """
00000100 <helper>:
 100:	movs	r1, #1
 102:	adds	r0, r0, r1
 104:	bx	lr
"""
DIAMOND = HELPER + """

00000200 <step>:
 200:	push	{r4, lr}
 202:	cbz	r0, 20c <step+0xc>
 204:	bl	100 <helper>
 208:	adds	r0, #2
 20a:	b.n	20e <step+0xe>
 20c:	movs	r0, #0
 20e:	pop	{r4, pc}

00000300 <tail>:
 300:	adds	r0, #1
 302:	b.w	100 <helper>
"""


def test_the_longest_path_takes_the_dearer_arm_and_counts_the_call():
    f = parse_disassembly(DIAMOND)
    assert longest_path(f, "helper") == 3
    # push, cbz, bl (1 + helper's 3), adds, b.n, pop = 9; the short arm: push, cbz, movs, pop = 4
    assert longest_path(f, "step") == 9
    assert longest_path(f, "tail") == 1 + 1 + 3  # the tail call's branch and the helper it enters
    assert find_loop(f["step"]) is None


def test_a_backward_branch_that_closes_a_cycle_is_a_loop_and_has_no_bound():
    looped = DIAMOND.replace(" 208:	adds	r0, #2", " 208:	bne.n	202 <step+0x2>")
    f = parse_disassembly(looped)
    assert find_loop(f["step"]) == 0x202
    with pytest.raises(ValueError, match="step has a loop"):
        longest_path(f, "step")


def test_a_backward_branch_into_straight_code_is_not_a_loop():
    """gcc moves cold code after the return and branches back: a backward edge, no cycle."""
    text = """
00000400 <f>:
 400:	cbnz	r0, 40a <f+0xa>
 402:	movs	r0, #1
 404:	adds	r0, #1
 406:	bx	lr
 408:	nop
 40a:	movs	r0, #3
 40c:	b.n	404 <f+0x4>
"""
    f = parse_disassembly(text)
    assert find_loop(f["f"]) is None
    assert longest_path(f, "f") == 5  # cbnz, movs (40a), b.n, adds, bx


@pytest.mark.parametrize("line, needle", [
    (" 208:	bx	r3", "through a register"),
    (" 208:	tbb	[pc, r1]", "through a register, memory or a table"),
    (" 208:	bxeq	r3", "through a register"),                       # conditional, in an IT block
    (" 208:	ldrne.w	pc, [r3]", "through a register, memory"),
    (" 208:	moveq	pc, r3", "through a register"),
    (" 208:	ldmia.w	r3, {r0, pc}", "memory"),                      # loads pc from another base than sp!
    (" 208:	bl	104 <helper+0x4>", "enters no function of the listing at its start"),
    (" 208:	beq.n	900 <elsewhere+0x4>", "no target in the function"),
])
def test_a_jump_the_analysis_cannot_follow_is_refused(line, needle):
    f = parse_disassembly(DIAMOND.replace(" 208:	adds	r0, #2", line))
    with pytest.raises(UnknownControlFlow, match=needle):
        longest_path(f, "step")


def test_conditional_calls_returns_and_tail_calls_keep_both_ways():
    """In an IT block: ``bleq`` is a call (its callee counted) that goes on; ``popne {pc}`` and
    ``ldmiaeq sp!, {pc}`` return or go on; ``beq.w helper`` tails into helper or goes on; ``blt`` is a
    branch ("less than"), not a call."""
    text = HELPER + """

00000200 <g>:
 200:	cmp	r0, #0
 202:	it	eq
 204:	bleq	100 <helper>
 208:	it	ne
 20a:	popne	{r4, pc}
 20c:	it	eq
 20e:	ldmiaeq.w	sp!, {r4, pc}
 212:	blt.n	218 <g+0x18>
 214:	beq.w	100 <helper>
 218:	adds	r0, #1
 21a:	bx	lr
 21c:	.word	0x20000010
"""
    f = parse_disassembly(text)
    # cmp, it, bleq (1 + 3), it, popne, it, ldmiaeq, blt, beq.w (1 + 3, then on), adds, bx lr = 17
    assert longest_path(f, "g") == 17
    assert find_loop(f["g"], entry_points(f)) is None  # the literal pool's word after the return is never run


def test_a_listing_that_ends_where_the_code_runs_on_is_refused():
    """A symbol in a function's middle cuts its listing: the first part falls into the second."""
    f = parse_disassembly(DIAMOND.replace(" 20e:	pop	{r4, pc}", " 20e:	adds	r0, #3"))
    with pytest.raises(UnknownControlFlow, match="the listing ends at 0x20e"):
        longest_path(f, "step")


def test_two_static_functions_of_one_name_are_told_apart_by_address():
    text = DIAMOND + """
00000500 <helper>:
 500:	movs	r1, #1
 502:	adds	r0, r0, r1
 504:	adds	r0, r0, r1
 506:	adds	r0, r0, r1
 508:	adds	r0, r0, r1
 50a:	bx	lr

00000600 <caller>:
 600:	bl	500 <helper>
 604:	bx	lr
"""
    f = parse_disassembly(text)
    assert set(f) >= {"helper", "helper@500"}
    assert longest_path(f, "caller") == 1 + 6 + 1
    assert longest_path(f, "step") == 9  # still the first helper's 3


def test_a_function_that_calls_itself_is_a_loop():
    f = parse_disassembly(DIAMOND.replace("b.w	100 <helper>", "b.w	300 <tail>"))
    with pytest.raises(ValueError, match="tail calls itself"):
        longest_path(f, "tail")


def test_a_call_outside_the_analysed_code_is_refused():
    f = parse_disassembly(DIAMOND.replace("bl	100 <helper>", "bl	900 <memset>"))
    with pytest.raises(UnknownControlFlow, match="memset> at 0x204: enters no function of the listing"):
        longest_path(f, "step")


def test_ticks_become_instructions_when_the_calibration_is_a_straight_line():
    per = 25.6  # 1024 ns per instruction, 40 ns per SysTick tick
    reads = 1  # what the reads add to a block of nops
    t = [int((n + reads) * per) for n in (100, 5100, 10100)]
    counts, got = instructions_from_ticks([int((25_000 + reads) * per), int((26_387 + reads) * per)], *t)
    assert counts == [25_000, 26_387] and got == pytest.approx(per, rel=1e-4)


def test_the_calibration_is_not_off_by_the_rounding_of_one_tick():
    """QEMU's SysTick rounds each reading to a tick: with 25.6 ticks per instruction, blocks 1,000
    nops apart gave 25.599, one instruction too many on every 25,000-instruction step."""
    per = 25.6
    for shift in (0.0, 0.4, 0.9):  # where between two ticks the blocks start
        t = [int((n + 1) * per + shift) for n in (100, 5100, 10100)]
        counts, _ = instructions_from_ticks([int((25_000 + 1) * per + shift)], *t)
        assert counts == [25_000]


def test_a_calibration_that_is_not_a_straight_line_is_an_error():
    """Without -icount, SysTick follows the host's clock: the three blocks do not line up."""
    with pytest.raises(M4RunError, match="not exact"):
        instructions_from_ticks([1000], 2586, 90000, 258586)
    with pytest.raises(M4RunError, match="not exact"):
        instructions_from_ticks([1000], 0, 0, 0)  # a timer that did not move


def test_output_that_misses_a_vector_is_an_error():
    head = "LCE_COST_CAL nop100=2586 nop5100=130586 nop10100=258586\n"
    ok = head + "LCE_COST v=0 ticks=640000\nLCE_COST v=1 ticks=650000\nLCE_COST_END vectors=2\n"
    assert parse_cost_output(ok)[0] == [24_999, 25_390]
    with pytest.raises(M4RunError, match="every vector"):
        parse_cost_output(ok.replace("LCE_COST v=1 ticks=650000\n", ""))


@needs_m4
def test_the_shipped_core_has_no_loop_and_every_measured_step_is_within_its_longest_path():
    for opt in ("-O2", "-Os"):
        r = measure_step_cost_on_m4(opt=opt)
        assert r.ticks_per_instruction == pytest.approx(25.6, abs=0.01)  # 2**10 ns / 40 ns (25 MHz)
        assert len(r.instructions) == 20
        # the measurement adds the call's few instructions (arguments, bl) to the step's own (and
        # measure_step_cost_on_m4 refuses a measurement beyond that)
        assert r.most <= r.longest_path + m4_cost.CALL_OVERHEAD, r
        # a bound that is not vacuous: the dearest input comes within 10 % of it
        assert r.longest_path < 1.10 * r.most, r
        assert r.spread < 0.10, r


@needs_m4
@pytest.mark.parametrize("bound, needle", [
    (20_000, "more than the longest path through its code (20,000) and the call"),  # the analysis undercounts
    (700_000, "more than SysTick's 24 bits hold"),
])
def test_a_measurement_beyond_the_bound_or_beyond_systick_is_an_error(monkeypatch, bound, needle):
    from lce_ctrl.firmware import m4_cost

    monkeypatch.setattr(m4_cost, "longest_path", lambda functions, name: bound)
    with pytest.raises(M4RunError, match=re.escape(needle)):
        measure_step_cost_on_m4(opt="-O2")


@needs_m4
def test_the_edge_cases_stay_within_the_bound_too(law):
    r = measure_many_vectors_cost_on_m4(law, 50, opt="-O2")
    assert len(r.instructions) > 500
    assert r.most <= r.longest_path + m4_cost.CALL_OVERHEAD, (r.most, r.longest_path, r.label_of(r.most))
    assert r.spread < 0.15, (r.least, r.label_of(r.least), r.most, r.label_of(r.most))


@needs_m4
def test_a_core_with_a_loop_on_data_is_refused(tmp_path):
    """What the analysis is for: a math function that iterates (here lce_sqrtf) has no fixed cost."""
    gen = ROOT / "firmware" / "generated"
    for p in gen.iterdir():
        shutil.copy(p, tmp_path / p.name)
    math = (tmp_path / "lce_math.c").read_text()
    head = "float lce_sqrtf(float x)\n{\n"
    assert head in math
    (tmp_path / "lce_math.c").write_text(math.replace(
        head, head + "    while (x > 4.0f) {\n        x = x * 0.25f;\n    }\n", 1))
    with pytest.raises(NoFixedCost, match="lce_sqrtf has a loop"):
        measure_step_cost_on_m4(tmp_path, opt="-O2")


@needs_m4
def test_the_firmware_inits_zeroing_loop_is_found_in_a_real_build(tmp_path):
    """The search finds gcc's loops, not only hand-made ones: lce_core_init zeroes the state in one."""
    import subprocess

    from lce_ctrl.firmware.qemu_m4 import ARM_CC, M4_FLAGS

    gen = ROOT / "firmware" / "generated"
    obj = tmp_path / "lce_core.o"
    subprocess.run([ARM_CC, *M4_FLAGS, "-O2", f"-I{gen}", "-c", str(gen / "lce_core.c"), "-o", str(obj)], check=True)
    f = disassemble([obj])
    assert find_loop(f["lce_core_init"]) is not None
