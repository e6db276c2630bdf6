"""The target self-test (lce_core_selftest.[ch]): vectors from the float32 reference, checked in C."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from lce_ctrl.codegen import generate
from lce_ctrl.codegen.selftest import EDGE_LABELS, N_RANDOM, selftest_vectors
from lce_ctrl.core.cbuild import HOST_CFLAGS

MAIN = r"""
#include <stdio.h>
#include "lce_core_selftest.h"
int main(void)
{
    lce_core_selftest_result r;
    lce_core_selftest(&r);
    printf("%u %u %lu %u %u\n", (unsigned)r.vectors, (unsigned)r.failed, (unsigned long)r.worst_ulp,
           (unsigned)r.worst_vector, (unsigned)r.worst_word);
    return 0;
}
"""


@pytest.fixture(scope="module")
def gen(law):
    return generate(law)


def _run_selftest(files: dict[str, str], folder, main: str = MAIN, libs: tuple[str, ...] = ()) -> tuple[int, ...]:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not installed (the C self-test needs a host C compiler)")
    for name, text in files.items():
        (folder / name).write_text(text)
    (folder / "main.c").write_text(main)
    flags = [f for f in HOST_CFLAGS if f not in ("-shared", "-fPIC")]
    exe = folder / "selftest"
    r = subprocess.run([gcc, *flags, "main.c", "lce_core.c", "lce_math.c", "lce_core_selftest.c", "-o", str(exe), *libs],
                       cwd=folder, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    return tuple(int(v) for v in out)


def test_vectors_are_the_reference_results(law, gen):
    u, x, y, xn, labels = selftest_vectors(law, gen.program)
    assert len(labels) == N_RANDOM + len(EDGE_LABELS) and labels[-1] == "every input = NaN"
    assert u.dtype == y.dtype == np.float32 and y.shape == (len(labels), law.outputs.size)
    # the hold request and the NaN inputs hold the command: a fault bit is raised
    flags = y[:, law.outputs.slice("fault_flags")][:, 0]
    assert flags[labels.index("every input = NaN")] > 0
    assert f"#define LCE_CORE_SELFTEST_N_VECTORS {len(labels)}\n" in gen.files["lce_core_selftest.h"]


def test_the_host_computes_the_reference_bits(gen, tmp_path):
    vectors, failed, worst, _, _ = _run_selftest(gen.files, tmp_path)
    assert (vectors, failed, worst) == (N_RANDOM + len(EDGE_LABELS), 0, 0)


def test_a_differing_word_is_found_and_measured_in_ulp(gen, tmp_path):
    src = gen.files["lce_core_selftest.c"]
    table = src.index("lce_selftest_out[")
    m = re.compile(r"0x([0-9A-F]{8})UL").search(src, table)
    assert m is not None
    word = int(m.group(1), 16)
    if word & 0x7F800000 == 0x7F800000:
        pytest.fail("the first expected output is not a finite number; pick another word")
    tampered = src[:m.start(1)] + f"{word + 3:08X}" + src[m.end(1):]   # 3 units in the last place off
    files = dict(gen.files, **{"lce_core_selftest.c": tampered})
    vectors, failed, worst, v, w = _run_selftest(files, tmp_path)
    assert (failed, worst, v, w) == (1, 3, 0, 0) and vectors == N_RANDOM + len(EDGE_LABELS)


@pytest.mark.parametrize("mode", ["FE_TOWARDZERO", "FE_UPWARD"])
def test_a_target_that_does_not_round_to_nearest_fails_the_selftest(gen, tmp_path, mode):
    """The C28x FPU truncates unless RND32 is set: the start-up self-test is what tells.

    The same vectors on the host with the FPU switched to another rounding mode
    before the self-test must report failed vectors (here as on a target whose
    start-up code left RND32 clear).
    """
    main = MAIN.replace("#include <stdio.h>", "#include <fenv.h>\n#include <stdio.h>").replace(
        "    lce_core_selftest(&r);", f"    if (fesetround({mode}) != 0) return 3;\n    lce_core_selftest(&r);")
    vectors, failed, worst, _, _ = _run_selftest(gen.files, tmp_path, main, libs=("-lm",))  # fesetround
    assert vectors == N_RANDOM + len(EDGE_LABELS)
    assert failed >= vectors // 2 and worst >= 1, (failed, worst)
