"""Control flow of the Cortex-M4F code gcc made of the generated core: no loops, and its longest path.

SPEC 5's fixed cost, checked on a real compiler's output: ``arm-none-eabi-objdump``
disassembles a linked program for the M4F (the step cost's, ``m4_cost``), and
each function becomes a graph of its instructions: a branch's target, and the
next instruction unless the branch is unconditional; a return ends a path; a
conditional return, call or tail call (in an IT block) may also go on. Then

- a cycle in that graph is a loop whose trip count the inputs could set: the
  step and the functions it calls must have none (``lce_core_init``'s zeroing
  loop shows that the search finds one);
- in a graph without cycles, the longest path, with each ``bl`` counted as its
  callee's longest path, bounds the instructions any input can make one call
  execute.

Refused, because the graph could not be known: a jump through a register or a
table (``blx``, ``bx`` other than ``bx lr``, ``tbb``/``tbh``, any other write to
pc), a call or branch into another function's middle, and a function whose
listing ends where its code could run on. Calls are resolved by address, so two
static functions of one name (from two files) stay apart.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

OBJDUMP = "arm-none-eabi-objdump"
_FUNCTION = re.compile(r"^([0-9a-f]+) <([\w.]+)>:")
_INSTRUCTION = re.compile(r"^\s+([0-9a-f]+):\s+(\S+)\s*([^;@]*)")
CONDITIONS = ("eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le", "al")
#: the mnemonics (without condition and width) whose control flow the analysis follows or refuses
_FLOW = ("b", "bl", "blx", "bx", "cbz", "cbnz", "tbb", "tbh")
_TARGET = re.compile(r"\b([0-9a-f]+)\s*<([\w.]+)(\+0x[0-9a-f]+)?>")


class UnknownControlFlow(ValueError):
    """A jump whose target the disassembly does not give, or code whose end the listing does not show."""


@dataclass(frozen=True)
class Instruction:
    address: int
    mnemonic: str
    operands: str

    @property
    def base(self) -> str:
        """The mnemonic without width (``.w``/``.n``) and, for a branch, call or jump, without its condition."""
        return split_condition(self.mnemonic)[0]

    @property
    def conditional(self) -> bool:
        return split_condition(self.mnemonic)[1] not in ("", "al")

    def target(self) -> tuple[int, bool] | None:
        """(address, whether it is a function's start) of a branch or call's label, or None."""
        m = _TARGET.search(self.operands)
        return None if m is None else (int(m.group(1), 16), m.group(3) is None)


def split_condition(mnemonic: str) -> tuple[str, str]:
    """(base, condition) of an objdump mnemonic: ``bleq`` -> (bl, eq), ``bls.n`` -> (b, ls), ``blt`` -> (b, lt).

    A branch's condition is taken first (``blt`` is "branch if less than", not a ``bl``); other
    mnemonics keep their letters (``teq``, ``vmls``) unless their stem is ``pop``, ``ldm...``,
    ``ldr``, ``mov``, ``add`` or ``sub``, the instructions that can write pc.
    """
    m = mnemonic.split(".")[0]
    if m in _FLOW:
        return m, ""
    stem, cond = m[:-2], m[-2:]
    if cond in CONDITIONS and (stem in _FLOW or stem in ("pop", "ldr", "mov", "add", "sub") or stem.startswith("ldm")):
        return stem, cond
    return m, ""


def disassemble(programs: list[Path]) -> dict[str, list[Instruction]]:
    """Every function of ``programs`` (linked M4F ELF files): its instructions, in address order."""
    out = subprocess.run([OBJDUMP, "-d", "--no-show-raw-insn", *(str(o) for o in programs)],
                         capture_output=True, text=True, check=True).stdout
    return parse_disassembly(out)


def parse_disassembly(text: str) -> dict[str, list[Instruction]]:
    """:func:`disassemble` on objdump's text. A second function of a name already seen is kept as
    ``NAME@ADDRESS`` (hex): calls find it by its address."""
    functions: dict[str, list[Instruction]] = {}
    current: list[Instruction] | None = None
    for line in text.splitlines():
        if m := _FUNCTION.match(line):
            name = m.group(2) if m.group(2) not in functions else f"{m.group(2)}@{m.group(1).lstrip('0') or '0'}"
            current = functions[name] = []
        elif current is not None and (m := _INSTRUCTION.match(line)):
            current.append(Instruction(int(m.group(1), 16), m.group(2), m.group(3).strip()))
    return functions


def _writes_pc(ins: Instruction) -> bool:
    """Whether ``ins`` loads pc other than by a branch or call (a return, or a jump through memory)."""
    args = ins.operands.replace(" ", "")
    if ins.base == "pop" or ins.base.startswith("ldm"):
        return "pc}" in args or ",pc," in args or "{pc" in args
    return re.match(r"^pc\b", args) is not None and not ins.base.startswith(("str", "cmp", "cmn", "tst", "teq"))


def _is_return(ins: Instruction) -> bool:
    """``bx lr``, ``pop {..., pc}``, ``ldm sp!, {..., pc}`` or ``ldr pc, [sp], #4``, conditional or not."""
    args = ins.operands.replace(" ", "")
    return (ins.base == "bx" and args == "lr" or ins.base == "pop" and _writes_pc(ins)
            or ins.base.startswith("ldm") and args.startswith("sp!,") and _writes_pc(ins)
            or ins.base == "ldr" and args.startswith("pc,[sp],"))


def callee(ins: Instruction, entries: dict[int, str]) -> str | None:
    """The function a ``bl`` (or a branch to a function's start: gcc's tail call) enters, or None
    when ``ins`` is neither. ``entries``: the address of each function's first instruction -> its name.
    A call into a function's middle, or to an address no function starts at, is refused."""
    if ins.base not in ("bl", "b"):
        return None
    t = ins.target()
    if t is None:
        raise UnknownControlFlow(f"{ins.mnemonic} {ins.operands} at {ins.address:#x}: no target")
    address, at_start = t
    if ins.base == "b" and not at_start:
        return None  # a branch inside a function (its own, or checked by successors)
    if not at_start or address not in entries:
        raise UnknownControlFlow(f"{ins.mnemonic} {ins.operands} at {ins.address:#x}: enters no function of the "
                                 "listing at its start")
    return entries[address]


def _next(insns: list[Instruction], i: int, at: dict[int, int], starts: dict[int, str]) -> list[int]:
    """The indices that can run after instruction ``i`` (``len(insns)``: off the end of the listing)."""
    ins = insns[i]
    after = [i + 1]
    go_on = after if ins.conditional else []
    where = f"{ins.mnemonic} {ins.operands} at {ins.address:#x}"
    if ins.base in ("b", "cbz", "cbnz"):
        t = ins.target()
        if t is None:
            raise UnknownControlFlow(f"{where}: no target")
        if ins.base == "b" and t[1] and t[0] in starts and callee(ins, starts) is not None:
            return go_on  # a tail call: the callee returns for this function
        if t[0] not in at:
            raise UnknownControlFlow(f"{where}: no target in the function")
        return [at[t[0]]] + (after if ins.conditional or ins.base != "b" else [])
    if ins.base == "bl":
        return after
    if _is_return(ins):
        return go_on
    if ins.base in ("blx", "bx", "tbb", "tbh") or _writes_pc(ins):
        raise UnknownControlFlow(f"{where}: a jump through a register, memory or a table")
    return after


def successors(insns: list[Instruction], entries: dict[int, str] | None = None) -> list[list[int]]:
    """For each instruction reachable from the function's first, the indices of those that can run
    next; [] for the rest (a literal pool's words, padding: never run, so never read as code).

    ``entries`` (see :func:`callee`): for telling a tail call from a branch out of the function;
    default: only the function's own start. Raises UnknownControlFlow where a reachable
    instruction's next one is not known, or runs off the end of the listing.
    """
    at = {ins.address: i for i, ins in enumerate(insns)}
    starts = entries if entries is not None else ({insns[0].address: "self"} if insns else {})
    out: list[list[int]] = [[] for _ in insns]
    seen = [False] * len(insns)
    todo = [0] if insns else []
    while todo:
        i = todo.pop()
        if seen[i]:
            continue
        seen[i] = True
        out[i] = _next(insns, i, at, starts)
        if len(insns) in out[i]:
            raise UnknownControlFlow(f"the listing ends at {insns[i].address:#x} ({insns[i].mnemonic}) where the "
                                     "code could run on: the function's end is not known")
        todo.extend(j for j in out[i] if not seen[j])
    return out


def find_loop(insns: list[Instruction], entries: dict[int, str] | None = None) -> int | None:
    """The address where a cycle of the function's graph (from its first instruction) closes, or None."""
    closing = _depth_first(successors(insns, entries))[1]
    return None if closing is None else insns[closing].address


def entry_points(functions: dict[str, list[Instruction]]) -> dict[int, str]:
    """The address of each function's first instruction -> its name in ``functions``."""
    return {insns[0].address: name for name, insns in functions.items() if insns}


def longest_path(functions: dict[str, list[Instruction]], name: str, _memo: dict[str, int] | None = None) -> int:
    """The most instructions one call of ``name`` can execute, its calls included.

    Calls are resolved by address among ``functions`` (everything the disassembly
    holds, the C library's linked functions included). Raises ValueError when
    ``name`` or a function it calls has a loop or calls itself, UnknownControlFlow
    (a ValueError) when the graph cannot be known, KeyError when there is no ``name``.
    """
    memo = {} if _memo is None else _memo
    if memo.get(name) == -1:  # reached again while its own path is being counted
        raise ValueError(f"{name} calls itself: a loop through calls, its cost depends on how often it runs")
    if name in memo:
        return memo[name]
    memo[name] = -1
    insns = functions[name]
    entries = entry_points(functions)
    loop = find_loop(insns, entries)
    if loop is not None:
        raise ValueError(f"{name} has a loop (closing at {loop:#x}): its cost depends on how often it runs")
    succ = successors(insns, entries)
    best = [0] * len(insns)
    for i in _depth_first(succ)[0]:  # the reachable ones, each after those it leads to
        called = callee(insns[i], entries)
        cost = 1 + (longest_path(functions, called, memo) if called is not None else 0)
        best[i] = cost + max((best[j] for j in succ[i]), default=0)
    memo[name] = best[0] if insns else 0
    return memo[name]


def _depth_first(succ: list[list[int]]) -> tuple[list[int], int | None]:
    """A walk of ``succ`` from node 0: the nodes it reaches, each after all those it leads to
    (post-order), and the first node a cycle comes back to (None when there is no cycle)."""
    order: list[int] = []
    closing: int | None = None
    if not succ:
        return order, closing
    state = [0] * len(succ)  # 0 not seen, 1 on the current path, 2 done
    state[0] = 1
    stack = [(0, 0)]
    while stack:
        node, k = stack[-1]
        if k < len(succ[node]):
            stack[-1] = (node, k + 1)
            nxt = succ[node][k]
            if state[nxt] == 1 and closing is None:
                closing = nxt
            if state[nxt] == 0:
                state[nxt] = 1
                stack.append((nxt, 0))
        else:
            state[node] = 2
            order.append(node)
            stack.pop()
    return order, closing
