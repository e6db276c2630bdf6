"""The generated core on an emulated Cortex-M4F (QEMU mps2-an386): the same bits as the host.

Runs where arm-none-eabi-gcc and qemu-system-arm are installed (.ci/run installs
both from Debian); elsewhere the tests that need them skip with one line.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from lce_ctrl.firmware import qemu_m4
from lce_ctrl.firmware.qemu_m4 import (FPSCR_FLUSH_TO_ZERO, FPSCR_ROUND_TOWARD_ZERO, M4RunError, M4ToolMissing,
                                       missing_tools, run_many_vectors_on_m4,
                                       run_selftest_on_m4)
from lce_ctrl.reference.cases import edge_cases

ROOT = Path(__file__).resolve().parents[1]
needs_m4 = pytest.mark.skipif(missing_tools() is not None, reason=missing_tools() or "")


@needs_m4
def test_the_shipped_selftest_passes_on_the_m4f():
    r = run_selftest_on_m4()
    assert (r.vectors, r.failed, r.worst_ulp) == (20, 0, 0)


@needs_m4
def test_a_target_that_rounds_toward_zero_fails_it():
    """What a C28x whose start-up code leaves RND32 clear would report."""
    r = run_selftest_on_m4(fpscr_set=FPSCR_ROUND_TOWARD_ZERO)
    assert r.vectors == 20 and r.failed >= 10 and r.worst_ulp > 0


@needs_m4
def test_hundreds_of_random_vectors_and_every_edge_case_give_the_host_bits(law):
    n_edges = len(edge_cases(law)[2])
    r = run_many_vectors_on_m4(law, 300, opt="-Os")
    assert r.vectors == 300 + n_edges and n_edges > 500
    assert (r.failed, r.worst_ulp) == (0, 0), r


@needs_m4
def test_flushing_subnormals_changes_only_edge_cases(law, tmp_path):
    """The C28x FPU flushes subnormals to zero; on plausible inputs that must not change a bit.

    The M4F's FZ mode does the same flushing: plausible random vectors keep the
    host's bits, while the denormal edge cases do not (so the check can fail).
    """
    from lce_ctrl.codegen.generate import generate
    from lce_ctrl.codegen.selftest import emit_selftest

    gen = generate(law)
    for name, kw in (("plain", dict(n_random=300, edge_labels=(), wild_fraction=0.0)),
                     ("edges", dict(n_random=1, edge_labels=None))):
        folder = tmp_path / name
        folder.mkdir()
        for k, v in {**gen.sources, **emit_selftest(law, gen.program, **kw)}.items():
            (folder / k).write_text(v)
        r = run_selftest_on_m4(folder, fpscr_set=FPSCR_FLUSH_TO_ZERO)
        if name == "plain":
            assert (r.vectors, r.failed) == (300, 0), r
        else:
            assert r.failed > 0, r


def test_a_folder_without_the_generated_files_is_one_clear_error(tmp_path):
    with pytest.raises(M4RunError, match="lce-codegen --out"):
        run_selftest_on_m4(tmp_path)


def test_missing_tools_name_their_debian_packages(monkeypatch):
    monkeypatch.setattr(qemu_m4.shutil, "which", lambda tool: None)
    why = missing_tools()
    assert why is not None and "gcc-arm-none-eabi" in why and "qemu-system-arm" in why
    with pytest.raises(M4ToolMissing, match="apt-get install gcc-arm-none-eabi qemu-system-arm"):
        run_selftest_on_m4()


@needs_m4
def test_the_tool_reports_each_level_and_exits_1_on_different_bits():
    tool = [sys.executable, str(ROOT / "tools" / "m4_selftest.py"), "--levels", "O1"]
    ok = subprocess.run([*tool, "--fuzz", "500"], capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0 and "Cortex-M4F -O1: 20 vectors, 0 failed" in ok.stdout, ok.stderr
    assert "parser fuzz, 500 streams (seed 1): the same 13 counters on the M4F and the host" in ok.stdout
    bad = subprocess.run([*tool, "--round-toward-zero"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 1 and "DIFFERENT BITS" in bad.stdout, bad.stderr


@needs_m4
def test_make_qemu_selftest_runs_it_without_python(tmp_path):
    """firmware/Makefile's target, for firmware users who do not use the Python package."""
    import shutil

    if shutil.which("make") is None:
        pytest.skip("make not installed")
    r = subprocess.run(["make", "-s", "-C", str(ROOT / "firmware"), "qemu-selftest", f"BUILD={tmp_path}"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "LCE_SELFTEST vectors=20 failed=0 worst_ulp=0" in r.stdout + r.stderr


@needs_m4
def test_the_parsers_take_the_same_octets_the_same_way_on_the_m4f():
    """fw_fuzz's streams, on the emulated M4F and in the host library: all 13 counters equal.

    (They did not before: a call drew two random numbers in its argument list,
    whose order C leaves open, and the two compilers took them in opposite orders.)
    """
    from lce_ctrl.firmware import FirmwareLib
    from lce_ctrl.firmware.qemu_m4 import run_fuzz_on_m4

    m4 = run_fuzz_on_m4(3000, seed=11)
    assert m4 == FirmwareLib().fuzz(3000, seed=11)
    assert m4["modbus_accepted"] > 100 and m4["vision_accepted"] > 1000 and m4["can_accepted"] > 10000
    assert m4["vision_violations"] == m4["modbus_violations"] == m4["can_violations"] == m4["resync_lost"] == 0


@needs_m4
def test_lce_codegen_verify_m4_checks_the_folder_it_wrote(tmp_path, capsys):
    from lce_ctrl.cli.codegen import main as codegen_main

    assert codegen_main(["--out", str(tmp_path / "gen"), "--verify-m4"]) == 0
    assert "--verify-m4: the Cortex-M4F computes the host's bits (20 vectors, 0 ULP)" in capsys.readouterr().out


@pytest.mark.parametrize("outcome, status, needle", [
    (qemu_m4.M4SelftestResult(20, 3, 7, 1, 2), 1, "3 of 20 self-test vectors give other bits on the Cortex-M4F"),
    (M4ToolMissing("qemu-system-arm not installed (Debian: apt-get install qemu-system-arm)"), 2,
     "--verify-m4: qemu-system-arm not installed"),
])
def test_lce_codegen_verify_m4_reports_other_bits_and_missing_tools(tmp_path, capsys, monkeypatch, outcome,
                                                                    status, needle):
    from lce_ctrl.cli.codegen import verify_on_m4

    def fake(folder):
        assert folder == tmp_path
        if isinstance(outcome, Exception):
            raise outcome
        return outcome

    monkeypatch.setattr(qemu_m4, "run_selftest_on_m4", fake)
    assert verify_on_m4(tmp_path) == status
    assert needle in capsys.readouterr().err
