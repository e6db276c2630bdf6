#!/usr/bin/env python3
"""Cortex-M4F memory footprint of the generated core (stand-in for the C28x budget).

    python tools/size_report.py [--dir firmware/generated] [--levels O2 Os O1]

Compiles lce_core.c and lce_math.c with arm-none-eabi-gcc
(-mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard -std=c99 -ffp-contract=off)
at each optimisation level and prints text / data / bss per object
(arm-none-eabi-size) and the stack frame of every function (-fstack-usage).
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

FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-std=c99",
         "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion", "-ffp-contract=off",
         "-fstack-usage"]
SOURCES = ("lce_core.c", "lce_math.c")


def report(folder: pathlib.Path, opts: list[str]) -> int:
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
        for opt in opts:
            objs = []
            for src in SOURCES:
                obj = src[:-2] + ".o"
                subprocess.run([cc, *FLAGS, opt, "-c", src, "-o", obj], cwd=t, check=True)
                objs.append(obj)
            out = subprocess.run([size, *objs], cwd=t, check=True, capture_output=True, text=True).stdout
            rows = [line.split() for line in out.strip().splitlines()[1:]]
            tot = [sum(int(r[i]) for r in rows) for i in range(3)]
            print(f"Cortex-M4F {opt}:")
            print(f"  {'object':14s} {'text':>8s} {'data':>6s} {'bss':>6s}")
            for r in rows:
                print(f"  {r[5]:14s} {int(r[0]):8d} {int(r[1]):6d} {int(r[2]):6d}")
            print(f"  {'total':14s} {tot[0]:8d} {tot[1]:6d} {tot[2]:6d}")
            frames = []
            for su in sorted(t.glob("*.su")):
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
    if args.dir:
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
    sys.exit(main())
