"""Firmware builds: strict host library, Cortex-M4F size build, ASan+UBSan fuzzing of the parsers."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from lce_ctrl.firmware.build import FIRMWARE_DIR

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Wconversion", "-Werror",
          "-ffp-contract=off", "-fno-fast-math"]


def _copy(tmp_path, host=True):
    for sub in ("src", "generated") + (("host",) if host else ()):
        for p in (FIRMWARE_DIR / sub).iterdir():
            if p.suffix in (".c", ".h"):
                shutil.copy(p, tmp_path / p.name)
    return sorted(p.name for p in tmp_path.glob("*.c"))


def test_host_library_builds_with_strict_flags(tmp_path):
    from lce_ctrl.firmware import FirmwareLib

    fw = FirmwareLib()  # built through cbuild with HOST_CFLAGS + -Wconversion (warnings are errors)
    assert fw.path.is_file()


def test_fuzz_in_process_quick():
    from lce_ctrl.firmware import FirmwareLib

    c = FirmwareLib().fuzz(20000, seed=11)
    assert c["streams"] == 20000 and c["vision_accepted"] > 1000 and c["modbus_accepted"] > 100
    assert c["vision_violations"] == c["modbus_violations"] == c["can_violations"] == c["resync_lost"] == 0


def test_sanitized_fuzz_one_million_streams(tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found")
    _copy(tmp_path)
    srcs = ["fw_bytes.c", "fw_can.c", "fw_modbus.c", "fw_vision.c", "fw_fuzz.c"]
    exe = tmp_path / "fw_fuzz"
    subprocess.run([gcc, *STRICT, "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                    "-fno-omit-frame-pointer", "-DFW_FUZZ_MAIN", "-o", str(exe), *srcs], cwd=tmp_path, check=True)
    r = subprocess.run([str(exe), "1000000", "2026"], capture_output=True, text=True, timeout=300,
                       env={"ASAN_OPTIONS": "abort_on_error=0:detect_leaks=1", "UBSAN_OPTIONS": "print_stacktrace=1"})
    assert r.returncode == 0, r.stdout + r.stderr
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr, r.stderr
    c = json.loads(r.stdout)
    assert c["streams"] == 1_000_000 and c["octets"] > 100_000_000
    assert c["vision_violations"] == c["modbus_violations"] == c["can_violations"] == c["resync_lost"] == 0
    assert c["vision_accepted"] > 100_000 and c["modbus_accepted"] > 10_000
    for bad in ("-5", "10x", ""):  # -5 used to wrap to 4294967291 streams (hours of fuzzing)
        r = subprocess.run([str(exe), bad, "1"], capture_output=True, text=True, timeout=10)
        assert r.returncode == 2 and "expected a whole number" in r.stderr


def test_the_fuzz_catches_a_parser_that_loses_packets(tmp_path):
    """A vision parser that drops a whole bad-CRC candidate (not its first octet) loses the packets
    that begin inside it: the fuzz counts them as lost (not as shadowed by a 2^-16 CRC match)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found")
    _copy(tmp_path)
    vision = tmp_path / "fw_vision.c"
    good = "reject(p, valid_after(p, 1u, total) != 0u ? FW_VIS_ST_TRUNCATED : FW_VIS_ST_BAD_CRC);"
    assert good in vision.read_text()
    vision.write_text(vision.read_text().replace(good, "drop(p, total);"))
    exe = tmp_path / "fw_fuzz"
    subprocess.run([gcc, *STRICT, "-O1", "-DFW_FUZZ_MAIN", "-o", str(exe), "fw_bytes.c", "fw_can.c", "fw_modbus.c",
                    "fw_vision.c", "fw_fuzz.c"], cwd=tmp_path, check=True)
    r = subprocess.run([str(exe), "20000", "5"], capture_output=True, text=True, timeout=120)
    c = json.loads(r.stdout)
    assert r.returncode == 1 and c["resync_lost"] > 100 and c["resync_lost"] > 20 * c["resync_shadowed"], c


def test_cortex_m4f_build_and_size(tmp_path):
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("make") is None:
        pytest.skip("arm-none-eabi-gcc / make not installed")
    r = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "m4", f"BUILD={tmp_path}"], capture_output=True,
                       text=True, check=True)
    total = [line for line in r.stdout.splitlines() if line.startswith("total")]
    assert total, r.stdout
    text, data, bss = (int(v) for v in total[0].split()[1:4])
    assert text > 0 and bss < 68 * 1024


def test_the_control_tasks_stack_fits_the_f28335s_default_stack(tmp_path):
    """port/f28335/README.md (Stack): the step spills to the stack although its work array is static; on the
    Cortex-M4F its path from the control task takes about 1.4 KB, and the F28335's default stack is 2 KB."""
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc not installed")
    frames = {}
    for src in (FIRMWARE_DIR / "generated" / "lce_core.c", FIRMWARE_DIR / "src" / "fw_app.c"):
        subprocess.run(["arm-none-eabi-gcc", *STRICT, "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16",
                        "-mfloat-abi=hard", "-O2", "-fstack-usage", f"-I{FIRMWARE_DIR / 'src'}",
                        f"-I{FIRMWARE_DIR / 'host'}", f"-I{FIRMWARE_DIR / 'generated'}", "-c", str(src),
                        "-o", str(tmp_path / (src.stem + ".o"))], check=True, capture_output=True, cwd=tmp_path)
        for line in (tmp_path / (src.stem + ".su")).read_text().splitlines():
            where, size, kind = line.split("\t")
            frames[where.rsplit(":", 1)[-1]] = (int(size), kind)
    step, task = frames["lce_core_step"], frames["fw_app_control_task"]
    assert step[1] == task[1] == "static"  # no frame that grows with the input (no VLA, no alloca)
    assert 0 < step[0] + task[0] <= 2048 - 256, frames  # room left for the receive interrupts nesting on it


def test_firmware_refuses_a_hand_edited_generated_core(tmp_path, monkeypatch):
    import lce_ctrl.firmware.build as fb
    from lce_ctrl.core.ctypes_core import CoreMismatchError

    fake = tmp_path / "firmware"
    shutil.copytree(FIRMWARE_DIR, fake, ignore=shutil.ignore_patterns("build", "*.o", "*.so"))
    core_c = fake / "generated" / "lce_core.c"
    core_c.write_text(core_c.read_text().replace("0x1p+0f", "0x1.000002p+0f", 1))
    monkeypatch.setattr(fb, "FIRMWARE_DIR", fake)
    with pytest.raises(CoreMismatchError, match=r"generated do not match their manifest \(edited: lce_core\.c\)"):
        fb.firmware_sources()
    assert "lce_core.c" in fb.firmware_sources({"lce_core.c": "/* given explicitly: not checked */"})


# -- SPEC 5 rules on the application layer --------------------------------------------------------
def _code_only(text: str) -> str:
    import re

    return re.sub(r"//[^\n]*", " ", re.sub(r"/\*.*?\*/", " ", text, flags=re.S))


def _functions(code: str) -> dict[str, str]:
    """name -> body of every function defined at file scope (brace matching)."""
    import re

    out = {}
    for m in re.finditer(r"^[A-Za-z_][\w \*]*?\b([A-Za-z_]\w*)\s*\([^;{]*\)\s*\{", code, flags=re.M):
        depth, k = 1, m.end()
        while depth and k < len(code):
            depth += {"{": 1, "}": -1}.get(code[k], 0)
            k += 1
        out[m.group(1)] = code[m.end():k - 1]
    return out


def _rule_violations(name: str, text: str) -> list[str]:
    import re

    code = _code_only(text)
    bad = []
    # anywhere, comments included (firmware/README.md)
    for pat in (r"\bdouble\b", r"\bmalloc\b", r"\bu?int8_t\b", r"\blong\s+long\b"):
        bad += [f"{name}: {m.group(0)!r}" for m in re.finditer(pat, text)]
    # in the code: octets are uint16_t (no char, no sizeof walks, no memcpy of floats), fixed-width
    # integer types only (int is 16 bits on the C28x), float literals with the f suffix, no
    # dynamic memory, no library beyond <stdint.h>
    for pat in (r"\bchar\b", r"\bsizeof\b", r"\bmem(cpy|set|move)\b", r"\b(calloc|realloc|free)\s*\(",
                r"\b(unsigned|signed|short|int|long)\b",
                r"(?<![\w.])(\d+\.\d*|\.\d+)([eE][+-]?\d+)?(?![fF\w.])", r"(?<![\w.])\d+[eE][+-]?\d+(?![fF\w])",
                r"#\s*include\s*<(?!stdint\.h>)[^>]*>"):
        bad += [f"{name}: {m.group(0)!r}" for m in re.finditer(pat, code)]
    for fn, body in _functions(code).items():
        if re.search(r"\b%s\s*\(" % re.escape(fn), body):
            bad.append(f"{name}: {fn} calls itself")
    return bad


def test_the_application_layer_follows_the_firmware_c_rules():
    """SPEC 5 on firmware/src, checked (it was only written down): no double, malloc, 8-bit types or
    long long (in comments neither), no char / sizeof / memcpy, fixed-width integers, f-suffixed
    float literals, <stdint.h> the only library header, no recursion."""
    files = {p.name: p.read_text() for p in sorted((FIRMWARE_DIR / "src").iterdir()) if p.suffix in (".c", ".h")}
    assert len(files) >= 11
    bad = [v for name, text in files.items() for v in _rule_violations(name, text)]
    assert bad == []
    assert sum(len(_functions(_code_only(t))) for t in files.values()) > 50  # the scan does see the functions
    # and it does catch each kind of violation
    for snippet in ("uint8_t b;", "/* a double */", "float x = 0.5;", "int k;", "char c;", "n = sizeof(x);",
                    "#include <string.h>", "static uint16_t f(uint16_t n)\n{\n    return n ? f(n - 1u) : 0u;\n}\n",
                    "p = malloc(4u);", "memcpy(a, b, 4u);"):
        assert _rule_violations("probe.c", snippet), snippet


def _int16_cc() -> str | None:
    """A clang that targets MSP430 (16-bit int, 32-bit long, like the C28x's), or None."""
    import tempfile
    from pathlib import Path

    for cc in ("clang", "clang-20", "clang-19", "clang-18", "clang-17", "clang-16", "clang-15", "clang-14"):
        path = shutil.which(cc)
        if path is None:
            continue
        with tempfile.TemporaryDirectory() as d:
            probe = Path(d) / "probe.c"
            probe.write_text("typedef char int_is_16_bits[(sizeof(int) == 2 && sizeof(long) == 4) ? 1 : -1];\n")
            r = subprocess.run([path, "--target=msp430", "-ffreestanding", "-fsyntax-only", str(probe)],
                               capture_output=True, text=True)
            if r.returncode == 0:
                return path
    return None


INT16_FLAGS = ["--target=msp430", "-ffreestanding", "-fsyntax-only", *STRICT]


def test_make_int16_finds_a_versioned_clang_by_itself(tmp_path):
    """``make -C firmware int16`` / ``port`` ran plain ``clang``: with only clang-14 on PATH (Debian
    bookworm's clang package) they stopped with 'clang: No such file or directory'."""
    cc = _int16_cc()
    if cc is None or shutil.which("make") is None:
        pytest.skip("no clang with the MSP430 target, or no make (Debian: apt-get install clang make)")
    r = subprocess.run(["make", "--no-print-directory", "-C", str(FIRMWARE_DIR), "int16"], capture_output=True,
                       text=True, timeout=300, env={k: v for k, v in os.environ.items() if k != "CLANG"})
    assert r.returncode == 0, r.stdout + r.stderr
    assert "--target=msp430" in r.stdout and r.stdout.split()[0] == shutil.which(Path(cc).name), r.stdout


def test_the_application_layer_is_warning_free_with_a_16_bit_int(tmp_path):
    """int is 16 bits on the C28x: the host's strict gcc build (32-bit int) cannot see a uint16_t
    shifted by 16 before its cast to uint32_t, or an int constant that needs 32 bits.  clang's
    MSP430 target has the C28x's int and long widths; firmware/src must be warning-free there too
    (CHAR_BIT is still 8 there: the octet rules are the scan above)."""
    cc = _int16_cc()
    if cc is None:
        pytest.skip("no clang with the MSP430 target (Debian: apt-get install clang)")
    inc = ["-I" + str(FIRMWARE_DIR / "src"), "-I" + str(FIRMWARE_DIR / "generated")]
    srcs = sorted(str(p) for p in (FIRMWARE_DIR / "src").glob("*.c"))
    r = subprocess.run([cc, *INT16_FLAGS, *inc, *srcs], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    # what it is there for: a shift that is fine with a 32-bit int and undefined with a 16-bit one
    good = "((uint32_t)FW_OCTET(b[2]) << 16)"
    text = (FIRMWARE_DIR / "src" / "fw_bytes.c").read_text()
    assert good in text
    broken = tmp_path / "fw_bytes.c"
    broken.write_text(text.replace(good, "(uint32_t)(FW_OCTET(b[2]) << 16)", 1))
    r = subprocess.run([cc, *INT16_FLAGS, *inc, str(broken)], capture_output=True, text=True)
    assert r.returncode != 0 and "shift count >= width of type" in r.stderr
    if shutil.which("gcc") is not None:
        host = subprocess.run(["gcc", *STRICT, "-fsyntax-only", *inc, str(broken)], capture_output=True, text=True)
        assert host.returncode == 0  # the host build does not see it


def test_a_core_of_more_joints_than_the_firmware_carries_is_one_line(tmp_path, cfg):
    """A 9-joint core in the firmware stopped the build with out-of-bounds loop warnings deep in
    fw_app.c (and ``--core firmware --link direct`` printed that page): the header says why at once,
    and the firmware core refuses the config before building."""
    import math

    from lce_ctrl.config import ConfigError
    from lce_ctrl.firmware.binding import FirmwareCore
    from lce_ctrl.law.default import build_paper_law

    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found")
    _copy(tmp_path)
    header = tmp_path / "lce_core.h"
    text = header.read_text()
    assert "#define LCE_CORE_IN_THETA_MEAS_SIZE 7\n" in text
    header.write_text(text.replace("#define LCE_CORE_IN_THETA_MEAS_SIZE 7\n", "#define LCE_CORE_IN_THETA_MEAS_SIZE 9\n"))
    r = subprocess.run([gcc, *STRICT, "-fsyntax-only", "fw_app.c"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode != 0 and "more joints than the firmware carries (8)" in r.stderr, r.stderr
    nine = cfg.with_overrides(link_lengths_mm=(88.0,) * 9, joint_min_rad=(-math.pi / 2,) * 9,
                              joint_max_rad=(math.pi / 2,) * 9, joint_speed_max_rad_s=(3.0,) * 9,
                              source="nine.toml")
    with pytest.raises(ConfigError, match=r"nine\.toml: key 'robot\.link_lengths_mm': found '9 joints'; "
                                          r"expected at most 8 joints with --core firmware.*--core c, ref32 or casadi64"):
        FirmwareCore(build_paper_law(nine))


def test_the_firmware_builds_against_an_export_of_another_robot(tmp_path, cfg):
    """``lce-codegen --config my_robot.toml --out DIR`` and then ``make -C firmware ... GENERATED=DIR``:
    the Makefile named ``generated/`` itself, so a user's own export could only be built by
    overwriting the committed one (which a test then reports as stale) or by copying the tree."""
    import math

    from lce_ctrl.codegen import generate
    from lce_ctrl.law.default import build_paper_law

    if shutil.which("make") is None or shutil.which("gcc") is None:
        pytest.skip("make / gcc not installed")
    four = cfg.with_overrides(link_lengths_mm=(200.0, 150.0, 120.0, 80.0), joint_min_rad=(-math.pi / 2,) * 4,
                              joint_max_rad=(math.pi / 2,) * 4, joint_speed_max_rad_s=(3.0,) * 4,
                              source="four.toml")
    export = tmp_path / "my_core"
    export.mkdir()
    for name, text in generate(build_paper_law(four)).files.items():
        (export / name).write_text(text)
    assert "#define LCE_CORE_IN_THETA_MEAS_SIZE 4\n" in (export / "lce_core.h").read_text()
    build = tmp_path / "build"
    r = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "host", f"GENERATED={export}", f"BUILD={build}"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and (build / "liblce_firmware.so").is_file(), r.stderr
    # ... and it is that export that was compiled: a marker in its header stops the build
    (export / "lce_core.h").write_text("#error this is my_core\n" + (export / "lce_core.h").read_text())
    r = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "host", f"GENERATED={export}", f"BUILD={build}"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "this is my_core" in r.stderr, r.stderr


def test_make_help_lists_every_target():
    if shutil.which("make") is None:
        pytest.skip("make not installed")
    import re

    phony = re.search(r"^\.PHONY: (.+)$", (FIRMWARE_DIR / "Makefile").read_text(), re.M)[1].split()
    listed = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "help"], capture_output=True, text=True,
                            check=True).stdout
    shown = {line.split()[1] for line in listed.splitlines() if line.startswith("  make ")}
    assert shown == set(phony) - {"all", "clean"}, (shown, phony)
