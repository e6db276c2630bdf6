"""Control flow of the Cortex-M4F code gcc made of the generated core: no loops, and its longest path.

SPEC 5's fixed cost, checked on a real compiler's output: ``arm-none-eabi-objdump``
disassembles the objects of ``lce_core.c`` and ``lce_math.c``, each function
becomes a graph of its instructions (a branch's target, and the next
instruction unless the branch is unconditional; a return ends a path; an IT
block's conditional instructions stay in line, as the processor runs them), and

- a cycle in that graph is a loop whose trip count the inputs could set: the
  step and its math functions must have none (``lce_core_init``'s zeroing loop
  shows that the search finds one);
- in a graph without cycles, the longest path, with each ``bl`` to one of the
  core's own functions counted as that function's longest path, bounds the
  instructions any input can make the step execute.

Jumps through a register (other than a return) or a table (``tbb``/``tbh``)
are refused: the graph could not be known.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

OBJDUMP = "arm-none-eabi-objdump"
_FUNCTION = re.compile(r"^([0-9a-f]+) <([\w.]+)>:")
_INSTRUCTION = re.compile(r"^\s+([0-9a-f]+):\s+(\S+)\s*([^;@]*)")
_CONDITIONS = "eq|ne|cs|hs|cc|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le|al"
_BRANCH = re.compile(rf"^(b|b(?:{_CONDITIONS})|cbn?z)(\.[nw])?$")
_CALL = re.compile(r"^bl(\.w)?$")
_TARGET = re.compile(r"\b([0-9a-f]+)\s*<([\w.]+)(?:\+0x[0-9a-f]+)?>")


class UnknownControlFlow(ValueError):
    """A jump whose target the disassembly does not give (through a register or a table)."""


@dataclass(frozen=True)
class Instruction:
    address: int
    mnemonic: str
    operands: str


def disassemble(objects: list[Path]) -> dict[str, list[Instruction]]:
    """Every function of ``objects`` (ELF objects for the M4F): its instructions, in address order."""
    out = subprocess.run([OBJDUMP, "-d", "--no-show-raw-insn", *(str(o) for o in objects)],
                         capture_output=True, text=True, check=True).stdout
    return parse_disassembly(out)


def parse_disassembly(text: str) -> dict[str, list[Instruction]]:
    """:func:`disassemble` on objdump's text."""
    functions: dict[str, list[Instruction]] = {}
    current: list[Instruction] | None = None
    for line in text.splitlines():
        if m := _FUNCTION.match(line):
            current = functions.setdefault(m.group(2), [])
        elif current is not None and (m := _INSTRUCTION.match(line)):
            current.append(Instruction(int(m.group(1), 16), m.group(2), m.group(3).strip()))
    return functions


def _is_return(ins: Instruction) -> bool:
    op, args = ins.mnemonic.split(".")[0], ins.operands.replace(" ", "")
    return (op == "bx" and args == "lr" or op == "pop" and "pc" in args
            or op.startswith("ldm") and "pc" in args or op == "ldr" and args.startswith("pc,[sp]"))


def tail_call(ins: Instruction) -> str | None:
    """The function an unconditional branch enters at its start (gcc's tail call), or None."""
    m = _TARGET.search(ins.operands)
    if ins.mnemonic.split(".")[0] != "b" or m is None or "+" in ins.operands:
        return None
    return m.group(2)


def successors(insns: list[Instruction]) -> list[list[int]]:
    """For each instruction, the indices of the instructions that can run next in the function."""
    at = {ins.address: i for i, ins in enumerate(insns)}
    out: list[list[int]] = []
    for i, ins in enumerate(insns):
        op = ins.mnemonic.split(".")[0]
        after = [i + 1] if i + 1 < len(insns) else []
        if _BRANCH.match(ins.mnemonic):
            m = _TARGET.search(ins.operands)
            if m is not None and op == "b" and tail_call(ins) is not None:
                out.append([])  # a tail call: the callee returns for this function
            elif m is None or int(m.group(1), 16) not in at:
                raise UnknownControlFlow(f"{ins.mnemonic} {ins.operands} at {ins.address:#x}: no target in the function")
            else:
                out.append([at[int(m.group(1), 16)]] + ([] if op == "b" else after))
        elif _is_return(ins):
            out.append([])
        elif op in ("tbb", "tbh", "bx", "blx") or re.match(r"^pc\b", ins.operands) and op in ("mov", "ldr", "add"):
            raise UnknownControlFlow(f"{ins.mnemonic} {ins.operands} at {ins.address:#x}: a jump through a register "
                                     "or a table")
        else:
            out.append(after)
    return out


def find_loop(insns: list[Instruction]) -> int | None:
    """The address where a cycle of the function's graph closes, or None when it has none."""
    succ = successors(insns)
    state = [0] * len(insns)  # 0 not seen, 1 on the current path, 2 done
    for root in range(len(insns)):
        if state[root]:
            continue
        state[root] = 1
        stack = [(root, 0)]
        while stack:
            node, k = stack[-1]
            if k < len(succ[node]):
                stack[-1] = (node, k + 1)
                nxt = succ[node][k]
                if state[nxt] == 1:
                    return insns[nxt].address
                if state[nxt] == 0:
                    state[nxt] = 1
                    stack.append((nxt, 0))
            else:
                state[node] = 2
                stack.pop()
    return None


def longest_path(functions: dict[str, list[Instruction]], name: str, _memo: dict[str, int] | None = None) -> int:
    """The most instructions one call of ``name`` can execute, its calls to ``functions`` included.

    A ``bl`` to a function outside ``functions`` (a C library's) is refused: its cost is not known.
    Raises ValueError when ``name`` or a function it calls has a loop.
    """
    memo = {} if _memo is None else _memo
    if memo.get(name) == -1:  # reached again while its own path is being counted
        raise ValueError(f"{name} calls itself: a loop through calls, its cost depends on how often it runs")
    if name in memo:
        return memo[name]
    memo[name] = -1
    insns = functions[name]
    loop = find_loop(insns)
    if loop is not None:
        raise ValueError(f"{name} has a loop (closing at {loop:#x}): its cost depends on how often it runs")
    succ = successors(insns)
    cost = []
    for ins in insns:
        extra = 0
        if _CALL.match(ins.mnemonic) or tail_call(ins) is not None:
            m = _TARGET.search(ins.operands)
            callee = m.group(2) if m else None
            if callee not in functions:
                raise ValueError(f"{name} calls {callee or ins.operands}, which is not among the analysed functions")
            extra = longest_path(functions, callee, memo)
        cost.append(1 + extra)
    best = [0] * len(insns)
    for i in reversed(_topological(succ)):
        best[i] = cost[i] + max((best[j] for j in succ[i]), default=0)
    memo[name] = best[0] if insns else 0
    return memo[name]


def _topological(succ: list[list[int]]) -> list[int]:
    """An order of the nodes of the acyclic graph ``succ`` where every edge goes forward."""
    order: list[int] = []
    seen = [False] * len(succ)
    for root in range(len(succ)):
        if seen[root]:
            continue
        seen[root] = True
        stack = [(root, 0)]
        while stack:
            node, k = stack[-1]
            if k < len(succ[node]):
                stack[-1] = (node, k + 1)
                nxt = succ[node][k]
                if not seen[nxt]:
                    seen[nxt] = True
                    stack.append((nxt, 0))
            else:
                order.append(node)
                stack.pop()
    return order[::-1]
