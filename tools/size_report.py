#!/usr/bin/env python3
"""Cortex-M4F memory footprint of the generated core (stand-in for the C28x budget).

    python tools/size_report.py [--dir firmware/generated] [--levels O2 Os O1]

Compiles lce_core.c and lce_math.c with arm-none-eabi-gcc
(-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -std=c99 -ffp-contract=off)
at each optimisation level and prints text / data / bss per object
(arm-none-eabi-size), their total, and the largest stack frames (-fstack-usage);
then what lce_core_selftest.c adds (outside the total), when the folder has it.
Without a folder it generates the default config's core in a temporary one.
"""

from __future__ import annotations

import argparse
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.interrupts import run_tool  # noqa: E402

FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-std=c99",
         "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion", "-fsingle-precision-constant",
         "-ffp-contract=off",
         "-fstack-usage"]
SOURCES = ("lce_core.c", "lce_math.c")
#: reported after the total: the start-up self-test is optional in a firmware image
SELFTEST = "lce_core_selftest.c"


def report(folder: pathlib.Path, opts: list[str]) -> int:
    missing = [n for n in (*SOURCES, "lce_core.h", "lce_math.h") if not (folder / n).is_file()]
    if missing:
        print(f"size_report: {folder}: no {', '.join(missing)} (not an lce-codegen output folder; "
              "lce-codegen --out DIR writes one)", file=sys.stderr)
        return 2
    cc, size = shutil.which("arm-none-eabi-gcc"), shutil.which("arm-none-eabi-size")
    if not cc or not size:
        print("size_report: arm-none-eabi-gcc / arm-none-eabi-size not found "
              "(apt-get install gcc-arm-none-eabi)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        t = pathlib.Path(tmp)
        for p in folder.iterdir():
            if p.suffix in (".c", ".h"):
                shutil.copy(p, t / p.name)
        extra = (SELFTEST,) if (t / SELFTEST).is_file() else ()
        for opt in opts:
            objs = []
            for src in (*SOURCES, *extra):
                obj = src[:-2] + ".o"
                r = subprocess.run([cc, *FLAGS, opt, "-c", src, "-o", obj], cwd=t, capture_output=True, text=True)
                if r.returncode != 0:
                    first = next((ln for ln in r.stderr.splitlines() if "error" in ln), r.stderr.strip()[:200])
                    print(f"size_report: {folder / src} does not compile with {opt}: {first.strip()}", file=sys.stderr)
                    return 2
                objs.append(obj)
            out = subprocess.run([size, *objs], cwd=t, check=True, capture_output=True, text=True).stdout
            rows = [line.split() for line in out.strip().splitlines()[1:]]
            core = [r for r in rows if r[5] != SELFTEST[:-2] + ".o"]
            tot = [sum(int(r[i]) for r in core) for i in range(3)]
            print(f"Cortex-M4F {opt}:")
            print(f"  {'object':20s} {'text':>8s} {'data':>6s} {'bss':>6s}")
            for r in core:
                print(f"  {r[5]:20s} {int(r[0]):8d} {int(r[1]):6d} {int(r[2]):6d}")
            print(f"  {'total':20s} {tot[0]:8d} {tot[1]:6d} {tot[2]:6d}")
            for r in rows:
                if r not in core:
                    print(f"  {'+ ' + r[5]:20s} {int(r[0]):8d} {int(r[1]):6d} {int(r[2]):6d}  (the start-up self-test)")
            frames = []
            for su in sorted(t.glob("*.su")):
                if su.name.startswith(SELFTEST[:-2]):
                    continue
                for line in su.read_text().splitlines():
                    loc, n, kind = line.rsplit("\t", 2)
                    frames.append((int(n), loc.split(":")[-1], kind))
            frames.sort(reverse=True)
            print("  largest stack frames (bytes): "
                  + ", ".join(f"{name} {n} ({kind})" for n, name, kind in frames[:4]))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", default=None, help="folder with the generated sources (default: generate now)")
    ap.add_argument("--levels", nargs="+", default=["O2", "Os"], help="optimisation levels, without the dash")
    args = ap.parse_args(argv)
    opts = ["-" + lv.lstrip("-") for lv in args.levels]
    bad = [lv for lv in args.levels if not re.fullmatch(r"-?(O[0-3sgz]?|Ofast)", lv)]
    if bad:
        ap.error(f"--levels: {', '.join(bad)} is not a gcc optimisation level (O0-O3, Os, Og, Oz, Ofast)")
    if args.dir is not None:  # (an empty --dir reported a core generated now, as if none was given)
        if not args.dir.strip():
            ap.error("--dir '': an empty path (an unset variable?); give an lce-codegen output folder")
        if not pathlib.Path(args.dir).is_dir():
            ap.error(f"--dir {args.dir}: no such folder (lce-codegen --out DIR writes one)")
        return report(pathlib.Path(args.dir), opts)
    from lce_ctrl.codegen import generate, write_files
    from lce_ctrl.config import load_controller
    from lce_ctrl.law.default import build_paper_law

    with tempfile.TemporaryDirectory() as tmp:
        write_files(pathlib.Path(tmp), generate(build_paper_law(load_controller())).files)
        return report(pathlib.Path(tmp), opts)


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
