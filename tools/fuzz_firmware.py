#!/usr/bin/env python3
"""Long fuzz runs of the firmware parsers (vision, Modbus, CAN) under ASan + UBSan.

    python tools/fuzz_firmware.py [--streams 20000000] [--seeds 1 2 3]

Builds firmware/host/fw_fuzz.c with the parsers (make -C firmware fuzz does one run) and
runs one process per seed; prints the counts of every run and exits 1 on any violation or
sanitizer report.  The test suite runs 1,000,000 streams (tests/test_firmware_build.py).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--streams", type=int, default=20_000_000,
                    help="random streams per seed, 1 .. 2**32 - 1 (default 20,000,000)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2],
                    help="one fuzzer process per seed, each 0 .. 2**32 - 1 (default: 1 2)")
    args = ap.parse_args()
    # a seed of 2**32 or more was refused by the fuzzer itself, after the build, and counted as a failed run
    if not 1 <= args.streams < 2**32 or any(not 0 <= s < 2**32 for s in args.seeds):
        ap.error(f"--streams must be 1 .. 2**32 - 1 and seeds 0 .. 2**32 - 1 (got {args.streams}, {args.seeds})")
    procs: list[tuple[int, subprocess.Popen]] = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            exe = pathlib.Path(tmp) / "fw_fuzz"
            try:
                subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Werror", "-O1",
                                "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-DFW_FUZZ_MAIN",
                                "-Ifirmware/src", "-Ifirmware/host", "-o", str(exe),
                                *[f"firmware/src/{n}" for n in ("fw_bytes.c", "fw_can.c", "fw_modbus.c", "fw_vision.c")],
                                "firmware/host/fw_fuzz.c"], cwd=ROOT, check=True)
            except FileNotFoundError:  # (was a traceback)
                print("fuzz_firmware.py: error: gcc not found (the fuzzer is built with gcc's ASan + UBSan)",
                      file=sys.stderr)
                return 2
            except subprocess.CalledProcessError as exc:  # gcc printed why above
                print(f"fuzz_firmware.py: error: building the fuzzer failed (gcc status {exc.returncode})",
                      file=sys.stderr)
                return 1
            print(f"fuzzing {args.streams:,} streams per seed, seeds {args.seeds} ...", flush=True)
            for s in args.seeds:  # one by one: a Ctrl-C while they start must still find those started
                procs.append((s, subprocess.Popen([str(exe), str(args.streams), str(s)], stdout=subprocess.PIPE,
                                                  stderr=subprocess.PIPE, text=True)))
            bad = 0
            for seed, p in procs:
                out, err = p.communicate()
                print(f"seed {seed}: rc={p.returncode} {out.strip()}", flush=True)
                if p.returncode != 0 or err.strip():
                    bad += 1
                    print(err, file=sys.stderr)
                else:
                    json.loads(out)
    except KeyboardInterrupt:  # a traceback, and a kill -INT of this script left the fuzzers running
        print("fuzz_firmware.py: interrupted", file=sys.stderr)
        return 130
    finally:  # also on the way out of a closed pipe (| head), which left the other fuzzers running
        for _, p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    return 1 if bad else 0


if __name__ == "__main__":
    try:
        status = main()
        sys.stdout.flush()  # inside the try: a closed pipe shows here, not in the interpreter's last flush
    except BrokenPipeError:  # | head: quiet, 128 + SIGPIPE, as the other tools (was a traceback and status 1)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # (the interpreter's last flush)
        sys.exit(141)
    sys.exit(status)
