"""``lce_core_selftest.[ch]``: the step checked on the target against the host's float32 reference.

The host tests prove that the generated C and the float32 replay agree bit for
bit on an IEEE-754 machine. A target can still differ: on the TMS320F28335
float division is a run-time routine (a reciprocal estimate refined by Newton
steps), not a correctly rounded IEEE division, and a compiler may contract a
multiply and an add. These files carry a few input/state vectors with the
outputs and next states that ``lce_ctrl.reference.replay32`` computes for
them, as float32 bit patterns, and ``lce_core_selftest()`` runs the step on
each and reports how many differ and by how many units in the last place.
Run it once on the board (at start-up, before the control timer starts, or
from the debugger): 0 failed vectors means the board computes the host's bits.

The vectors: plausible random inputs and states (``cases.random_batch`` with no
wild values, fixed seed) and a few edge cases (a zeroed state, an obstacle at
the EE, a hold request, NaN inputs). Everything is deterministic, so
regenerating gives the same bytes on every machine.
"""

from __future__ import annotations

import numpy as np

from .emit_c import MARKER
from .program import Program

HEADER = "lce_core_selftest.h"
SOURCE = "lce_core_selftest.c"
#: random plausible vectors, and the seed they are drawn from
N_RANDOM = 16
SEED = 20261214
#: edge cases (labels of ``cases.edge_cases``) added after the random vectors
EDGE_LABELS = ("all zeros [zeroed]",
               "stretched (all 0): obstacle exactly at the EE [initialised]",
               "stretched (all 0): hold requested [initialised]",
               "every input = NaN")
WORDS_PER_LINE = 6


#: the vector index is a uint16_t on the target
MAX_VECTORS = 65535


def selftest_vectors(law, prog: Program, n_random: int = N_RANDOM, edge_labels: tuple[str, ...] | None = EDGE_LABELS,
                     wild_fraction: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(inputs, states, outputs, next states) as float32 rows, and a label per row.

    The defaults are the shipped self-test's few plausible vectors (a board's
    memory is small). A host-side check with room to spare, such as the emulated
    Cortex-M4F run (``lce_ctrl.firmware.qemu_m4``), takes many more:
    ``edge_labels=None`` is every edge case of ``cases.edge_cases`` (NaN and
    inf in each element, denormals, singular arms), ``wild_fraction`` the share
    of random rows with mixed magnitudes 1e-30 .. 1e30.
    """
    from ..reference.cases import edge_cases, random_batch
    from ..reference.replay32 import Replay32

    u, x = random_batch(law, n_random, seed=SEED, wild_fraction=wild_fraction)
    eu, ex, elabels = edge_cases(law)
    labels = selftest_labels(n_random, elabels, edge_labels)
    for label in labels[n_random:]:
        k = elabels.index(label)
        u = np.vstack([u, eu[k:k + 1]])
        x = np.vstack([x, ex[k:k + 1]])
    y, xn = Replay32(prog).batch(u, x)
    return u, x, y, xn, labels


def selftest_labels(n_random: int, all_edge_labels: list[str], edge_labels: tuple[str, ...] | None) -> list[str]:
    """The label of each vector :func:`selftest_vectors` draws, in its order: the random rows, then
    ``edge_labels`` (None: every one of ``all_edge_labels``, ``cases.edge_cases``'s)."""
    return [f"random {i}" for i in range(n_random)] + list(all_edge_labels if edge_labels is None else edge_labels)


def _table(name: str, rows: np.ndarray, labels: list[str], width: str) -> list[str]:
    bits = np.ascontiguousarray(rows, dtype=np.float32).view(np.uint32)
    lines = [f"static const uint32_t {name}[LCE_CORE_SELFTEST_N_VECTORS][{width}] = {{"]
    for label, row in zip(labels, bits):
        lines.append(f"    {{ /* {label.replace('*/', '* /')} */")
        words = [f"0x{int(v):08X}UL" for v in row]
        for i in range(0, len(words), WORDS_PER_LINE):
            lines.append("        " + ", ".join(words[i:i + WORDS_PER_LINE]) + ",")
        lines.append("    },")
    lines.append("};")
    return lines


def emit_selftest(law, prog: Program, **vectors) -> dict[str, str]:
    """The two files, for ``prog`` (the law's step) and its layouts in ``lce_core.h``.

    ``vectors``: :func:`selftest_vectors`'s options (default: the shipped self-test's).
    """
    u, x, y, xn, labels = selftest_vectors(law, prog, **vectors)
    n = len(labels)
    if not 1 <= n <= MAX_VECTORS:
        raise ValueError(f"a self-test holds 1 .. {MAX_VECTORS} vectors, not {n}")
    header = "\n".join([
        MARKER,
        "/*",
        " * lce_core_selftest.h - run the step on vectors whose results the host's",
        " * float32 reference computed, and compare the bits (lce_ctrl/codegen/selftest.py).",
        " *",
        " *   lce_core_selftest(&r)   r.failed == 0: this target computes the host's bits",
        " *",
        " * It uses the step's static work: call it when the control task is not",
        " * running (at start-up, or from the debugger).",
        " */",
        "#ifndef LCE_CORE_SELFTEST_H",
        "#define LCE_CORE_SELFTEST_H",
        "",
        "#include <stdint.h>",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"#define LCE_CORE_SELFTEST_N_VECTORS {n}",
        "",
        "typedef struct {",
        "    uint16_t vectors;      /* vectors run */",
        "    uint16_t failed;       /* vectors with an output or next-state word that differs */",
        "    uint32_t worst_ulp;    /* largest difference in units in the last place",
        "                              (0xFFFFFFFF: a NaN where a number was expected, or the reverse) */",
        "    uint16_t worst_vector; /* the vector it was found in */",
        "    uint16_t worst_word;   /* the output index, or LCE_CORE_N_OUTPUTS + the state index */",
        "} lce_core_selftest_result;",
        "",
        "void lce_core_selftest(lce_core_selftest_result *result);",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        "#endif /* LCE_CORE_SELFTEST_H */",
        "",
    ])
    source = [
        MARKER,
        "/*",
        " * lce_core_selftest.c - vectors of the step, as float32 bit patterns: inputs",
        " * and states drawn on the host, outputs and next states from its float32",
        " * reference (bit-identical to lce_core.c on an IEEE-754 machine).",
        " */",
        '#include "lce_core.h"',
        '#include "lce_core_selftest.h"',
        "",
    ]
    source += _table("lce_selftest_in", u, labels, "LCE_CORE_N_INPUTS")
    source += _table("lce_selftest_state", x, labels, "LCE_CORE_N_STATE")
    source += _table("lce_selftest_out", y, labels, "LCE_CORE_N_OUTPUTS")
    source += _table("lce_selftest_next", xn, labels, "LCE_CORE_N_STATE")
    source += [
        "",
        "static float lce_selftest_u[LCE_CORE_N_INPUTS];",
        "static float lce_selftest_x[LCE_CORE_N_STATE];",
        "static float lce_selftest_y[LCE_CORE_N_OUTPUTS];",
        "static float lce_selftest_xn[LCE_CORE_N_STATE];",
        "",
        "typedef union { uint32_t u; float f; } lce_selftest_word;",
        "",
        "static float lce_selftest_float(uint32_t bits)",
        "{",
        "    lce_selftest_word w;",
        "    w.u = bits;",
        "    return w.f;",
        "}",
        "",
        "static uint32_t lce_selftest_bits(float value)",
        "{",
        "    lce_selftest_word w;",
        "    w.f = value;",
        "    return w.u;",
        "}",
        "",
        "/* float bits -> an unsigned key in the floats' order (-0 and +0 are adjacent) */",
        "static uint32_t lce_selftest_key(uint32_t bits)",
        "{",
        "    return ((bits & 0x80000000UL) != 0UL) ? ~bits : (bits | 0x80000000UL);",
        "}",
        "",
        "static int lce_selftest_is_nan(uint32_t bits)",
        "{",
        "    return ((bits & 0x7F800000UL) == 0x7F800000UL) && ((bits & 0x007FFFFFUL) != 0UL);",
        "}",
        "",
        "/* 0 for the same bits, else the distance in units in the last place */",
        "static uint32_t lce_selftest_ulp(uint32_t got, uint32_t want)",
        "{",
        "    uint32_t a, b;",
        "    if (got == want) {",
        "        return 0UL;",
        "    }",
        "    if (lce_selftest_is_nan(got) || lce_selftest_is_nan(want)) {",
        "        return 0xFFFFFFFFUL;",
        "    }",
        "    a = lce_selftest_key(got);",
        "    b = lce_selftest_key(want);",
        "    return (a > b) ? (a - b) : (b - a);",
        "}",
        "",
        "static void lce_selftest_note(lce_core_selftest_result *r, uint32_t ulp, uint16_t v, uint16_t word,",
        "                              int *differs)",
        "{",
        "    if (ulp != 0UL) {",
        "        *differs = 1;",
        "        if (ulp > r->worst_ulp) {",
        "            r->worst_ulp = ulp;",
        "            r->worst_vector = v;",
        "            r->worst_word = word;",
        "        }",
        "    }",
        "}",
        "",
        "void lce_core_selftest(lce_core_selftest_result *result)",
        "{",
        "    uint16_t v, i;",
        "    int differs;",
        "    result->vectors = 0u;",
        "    result->failed = 0u;",
        "    result->worst_ulp = 0UL;",
        "    result->worst_vector = 0u;",
        "    result->worst_word = 0u;",
        "    for (v = 0u; v < (uint16_t)LCE_CORE_SELFTEST_N_VECTORS; ++v) {",
        "        for (i = 0u; i < (uint16_t)LCE_CORE_N_INPUTS; ++i) {",
        "            lce_selftest_u[i] = lce_selftest_float(lce_selftest_in[v][i]);",
        "        }",
        "        for (i = 0u; i < (uint16_t)LCE_CORE_N_STATE; ++i) {",
        "            lce_selftest_x[i] = lce_selftest_float(lce_selftest_state[v][i]);",
        "        }",
        "        lce_core_step(lce_selftest_u, lce_selftest_x, lce_selftest_y, lce_selftest_xn);",
        "        differs = 0;",
        "        for (i = 0u; i < (uint16_t)LCE_CORE_N_OUTPUTS; ++i) {",
        "            lce_selftest_note(result, lce_selftest_ulp(lce_selftest_bits(lce_selftest_y[i]),",
        "                                                       lce_selftest_out[v][i]), v, i, &differs);",
        "        }",
        "        for (i = 0u; i < (uint16_t)LCE_CORE_N_STATE; ++i) {",
        "            lce_selftest_note(result, lce_selftest_ulp(lce_selftest_bits(lce_selftest_xn[i]),",
        "                                                       lce_selftest_next[v][i]), v,",
        "                              (uint16_t)(LCE_CORE_N_OUTPUTS + i), &differs);",
        "        }",
        "        result->vectors = (uint16_t)(result->vectors + 1u);",
        "        if (differs) {",
        "            result->failed = (uint16_t)(result->failed + 1u);",
        "        }",
        "    }",
        "}",
        "",
    ]
    return {HEADER: header, SOURCE: "\n".join(source)}
