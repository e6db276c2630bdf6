#!/usr/bin/env python3
"""The vcan check (issue 7): fig12 over real SocketCAN vcan0, checked with tools we did not write.

    tools/vcan_check.py [--out DIR] [--mode auto|native|guest] [--core NAME]

Host side (this script):

1. ``lce-bench run fig12`` on the default ``virtual`` link (lockstep): the reference
   run (``DIR/virtual``; it also builds the C core into the host's cache, which the
   guest then reads).
2. The SocketCAN part, natively where ``vcan0`` exists here (AF_CAN opens and
   ``ip link show vcan0`` works), else inside one ``tools/vcan-guest`` boot, runs this
   script again with ``--guest-phase``:

   * ``candump -L vcan0 > DIR/candump.log`` (can-utils) and
     ``python -m can.logger -i socketcan -c vcan0 -f DIR/pycan.log`` (python-can's own
     logger) record the bus; both are running (a 0x7E0 marker frame seen by candump,
     the logger's "Connected to" line) before the bench starts;
   * ``lce-bench run fig12 --link socketcan --channel vcan0 --no-plots --out DIR/socketcan``
     (lockstep, the reference run's core; no PNGs, which matplotlib takes minutes to draw under TCG);
   * once 300 steps are in its can.log, ``cansend vcan0 101#DEADBEEF``: a malformed
     JointState_1 frame (DLC 4 instead of 8) from another node;
   * after the run a 0x7E0 end marker, then both recorders are stopped (SIGINT).

3. Checks, on the host, written to ``DIR/vcan_check.json`` (one item each):

   ``socketcan_run``            the run finished: no abort, 0 collisions, 1000 steps, same core
   ``states_equal_virtual``     states.csv (and the serial captures) byte-identical to the
                                virtual run; can.log identical once the injected line is removed
   ``malformed_frame_counted``  the harness counted the injected frame (bad_length 1, one
                                foreign frame, 0x101 seen 1001 times) and carried on: 7000
                                frames accepted, no hold, no stale joint
   ``candump_records``          candump.log holds exactly the frames of the harness's can.log,
                                in order, the injected one included
   ``cantools_decodes``         ``python -m cantools decode <dbc>`` of candump.log: 7000
                                JointState frames whose Position equals states.csv's joint
                                angles within the encoder resolution; the injected frame
                                reported as "Wrong data size"
   ``python_can_logger``        can.logger's pycan.log holds the same frames as candump.log

Exit status: 0 all items pass, 1 an item failed, 77 SocketCAN cannot run here (neither
native vcan0 nor tools/vcan-guest; the reason is printed), 2 usage.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GUEST_TOOL = REPO / "tools" / "vcan-guest"
DBC = REPO / "lce_ctrl" / "protocols" / "joint_feedback.dbc"
SCENARIO = "fig12"
STEPS = 1000
JOINTS = 7
JOINT_IDS = tuple(0x101 + j for j in range(JOINTS))
MARKER_ID = 0x7E0  # recorder start/end markers: no JointState id, never seen by the harness
INJECT_AFTER_STEPS = 300
INJECT_FRAME = "101#DEADBEEF"  # JointState_1 with DLC 4: a malformed feedback frame
SKIP = 77


# -- helpers -------------------------------------------------------------------------
def _python() -> str:
    venv = REPO / ".venv" / "bin" / "python"
    return str(venv) if venv.exists() else sys.executable


def _bench_cmd(py: str) -> list[str]:
    exe = Path(py).parent / "lce-bench"
    return [str(exe)] if exe.exists() else [py, "-m", "lce_ctrl.cli.bench"]


def native_vcan() -> tuple[bool, str]:
    if not hasattr(socket, "AF_CAN"):
        return False, "no AF_CAN in this Python"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as exc:
        return False, f"AF_CAN socket: {exc}"
    ip = shutil.which("ip")
    if not ip or subprocess.run([ip, "link", "show", "vcan0"], capture_output=True).returncode != 0:
        return False, "no vcan0 (ip link show vcan0)"
    for tool in ("candump", "cansend"):
        if not shutil.which(tool):
            return False, f"vcan0 is up but can-utils ({tool}) is not installed"
    return True, "native vcan0"


def guest_available() -> tuple[bool, str]:
    if not GUEST_TOOL.exists():
        return False, "tools/vcan-guest missing"
    r = subprocess.run([str(GUEST_TOOL), "--check"], capture_output=True, text=True)
    return r.returncode == 0, " ".join((r.stdout + r.stderr).split())[-300:]


#: the guest mounts its own tmpfs/proc/... here: host files below them are hidden in the guest
GUEST_HIDDEN = tuple(Path(d) for d in ("/tmp", "/run", "/dev", "/proc", "/sys"))


def hidden_in_guest(p: Path) -> bool:
    p = p.resolve()
    return any(p == d or d in p.parents for d in GUEST_HIDDEN)


def read_candump(path: Path) -> list[tuple[int, bytes]]:
    """(id, data) of every frame in a candump -L / -l log (remote/error frames kept as raw text ids)."""
    frames = []
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) < 3 or "#" not in parts[2]:
            continue
        fid, data = parts[2].split("#", 1)
        frames.append((int(fid, 16), bytes.fromhex(data)))
    return frames


def read_pycan(path: Path) -> list[tuple[int, bytes]]:
    import can

    return [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))]


def _no_markers(frames: list[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
    return [f for f in frames if f[0] != MARKER_ID]


# -- guest phase (inside tools/vcan-guest, or natively) -------------------------------
def guest_phase(out: Path, core: str) -> int:
    t0 = time.monotonic()
    info: dict = {"uname": os.uname().release, "times_s": {}, "bench_rc": None}
    py = sys.executable
    env = dict(os.environ)
    if env.get("LCE_VCAN_GUEST") == "1":
        # matplotlib's config/cache under $HOME is read-only in the guest: a writable copy of the
        # host's font cache saves a font scan under TCG (about 5 s)
        mpl = Path("/tmp/mplconfig")
        mpl.mkdir(exist_ok=True)
        for src in (Path.home() / ".cache" / "matplotlib", Path.home() / ".config" / "matplotlib"):
            if src.is_dir():
                for f in src.glob("*.json"):
                    shutil.copy(f, mpl / f.name)
        env["MPLCONFIGDIR"] = str(mpl)
    ipd = subprocess.run(["ip", "-details", "link", "show", "vcan0"], capture_output=True, text=True)
    info["ip_link"] = ipd.stdout + ipd.stderr
    dump_f = open(out / "candump.log", "w")
    dump = subprocess.Popen(["candump", "-L", "vcan0"], stdout=dump_f, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)
    log_out = open(out / "pycan_logger.out", "w")
    penv = dict(env, PYTHONUNBUFFERED="1")
    logger = subprocess.Popen([py, "-m", "can.logger", "-i", "socketcan", "-c", "vcan0", "-f",
                               str(out / "pycan.log")], stdout=log_out, stderr=subprocess.STDOUT,
                              stdin=subprocess.DEVNULL, env=penv)
    bench = None
    try:
        # both recorders listening before the bench sends anything
        deadline = time.monotonic() + 120
        n = 0
        while True:
            dump_ok = (out / "candump.log").stat().st_size > 0
            log_ok = "Connected to" in (out / "pycan_logger.out").read_text()
            if dump_ok and log_ok:
                break
            if logger.poll() is not None or dump.poll() is not None or time.monotonic() > deadline:
                info["error"] = "recorders did not start"
                return 3
            if not dump_ok:
                subprocess.run(["cansend", "vcan0", f"{MARKER_ID:03X}#{n & 0xFF:02X}"], check=True)
                n += 1
            time.sleep(0.2)
        subprocess.run(["cansend", "vcan0", f"{MARKER_ID:03X}#5354415254"], check=True)  # "START"
        info["times_s"]["recorders_ready"] = round(time.monotonic() - t0, 2)
        run_dir = out / "socketcan"
        cmd = [*_bench_cmd(py), "run", SCENARIO, "--link", "socketcan", "--channel", "vcan0", "--quiet",
               "--core", core, "--no-plots", "--out", str(run_dir)]  # (matplotlib under TCG: about 3 minutes)
        info["bench_cmd"] = cmd
        bench_out = open(out / "socketcan.out", "w")
        bench = subprocess.Popen(cmd, stdout=bench_out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                 env=env)
        injected_at = None
        while bench.poll() is None:
            # until the run ends its files are in a staging folder inside its folder (moved in at the end)
            canlog = next(iter(sorted(run_dir.glob(".partial-*/can.log"))), None)
            if injected_at is None and canlog is not None and canlog.exists():
                try:
                    lines = canlog.read_bytes().count(b"\n")
                except FileNotFoundError:  # moved in meanwhile: the run is ending
                    lines = 0
                if lines > 0:
                    info["times_s"].setdefault("first_frames", round(time.monotonic() - t0, 2))
                if lines >= INJECT_AFTER_STEPS * JOINTS:
                    subprocess.run(["cansend", "vcan0", INJECT_FRAME], check=True)
                    injected_at = lines
                    info["times_s"]["injected"] = round(time.monotonic() - t0, 2)
            time.sleep(0.1)
        info["bench_rc"] = bench.returncode
        info["injected_after_lines"] = injected_at
        info["times_s"]["bench_done"] = round(time.monotonic() - t0, 2)
        subprocess.run(["cansend", "vcan0", f"{MARKER_ID:03X}#454E44"], check=True)  # "END"
        time.sleep(1.0)  # let both recorders read the end marker
    finally:
        if bench is not None and bench.poll() is None:
            bench.terminate()
            bench.wait(30)
        for p in (logger, dump):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (logger, dump):
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        info["recorder_exit"] = {"candump": dump.returncode, "can.logger": logger.returncode}
        dump_f.close()
        log_out.close()
        info["times_s"]["total"] = round(time.monotonic() - t0, 2)
        (out / "guest.json").write_text(json.dumps(info, indent=2))
    return 0


# -- host checks -----------------------------------------------------------------------
def _item(items: dict, name: str, ok: bool, detail: str) -> None:
    items[name] = {"ok": bool(ok), "detail": detail}


def _decode_candump(path: Path) -> tuple[list[tuple[int, float]], list[str], float]:
    """cantools' own decoder on the candump recording: [(joint 1.., position)], error lines."""
    t = time.monotonic()
    with open(path) as fh:
        res = subprocess.run([_python(), "-m", "cantools", "decode", "--single-line", str(DBC)], stdin=fh,
                             capture_output=True, text=True)
    decoded, errors = [], []
    for line in res.stdout.splitlines():
        if ":: JointState_" in line:
            body = line.split(":: JointState_", 1)[1]
            j = int(body.split("(", 1)[0])
            pos = float(body.split("Position:", 1)[1].split("rad", 1)[0])
            decoded.append((j, pos))
        elif "::" in line:
            errors.append(line)
    if res.returncode != 0:
        errors.append(f"cantools decode exit {res.returncode}: {res.stderr[-300:]}")
    return decoded, errors, time.monotonic() - t


def host_checks(out: Path, core: str) -> dict:
    items: dict = {}
    virt, sock = out / "virtual", out / "socketcan"
    g = json.loads((out / "guest.json").read_text()) if (out / "guest.json").exists() else {}
    mpath = sock / "metrics.json"
    m = json.loads(mpath.read_text()) if mpath.exists() else None
    if m is None:
        _item(items, "socketcan_run", False, f"no metrics.json; bench exit {g.get('bench_rc')}; "
              + ((out / "socketcan.out").read_text()[-800:] if (out / "socketcan.out").exists() else ""))
        return items
    b = m["bench"]
    ok = (g.get("bench_rc") == 0 and m["aborted"] is None and m["collisions"] == 0 and m["steps"] == STEPS
          and b["link"] == "socketcan" and b["channel"] == "vcan0" and b["clock"] == "lockstep"
          and b["core"] == core)
    _item(items, "socketcan_run", ok, f"exit {g.get('bench_rc')}, aborted {m['aborted']}, collisions "
          f"{m['collisions']}, steps {m['steps']}, converged {m.get('converged')}, link {b['link']}/{b['channel']}, "
          f"clock {b['clock']}, core {b['core']} (virtual run: {core}), loop {b['loop_wall_s']:.1f} s")

    # states (and serial captures) identical to the lockstep virtual run
    same = {f: (virt / f).read_bytes() == (sock / f).read_bytes()
            for f in ("states.csv", "rs485_tx.bin", "rs485_rx.bin", "sci_rx.bin")}
    vlog = (virt / "can.log").read_text().splitlines()
    slog = (sock / "can.log").read_text().splitlines()
    injected = [ln for ln in slog if ln.split()[-1] == INJECT_FRAME]
    slog_clean = [ln for ln in slog if ln.split()[-1] != INJECT_FRAME]
    same["can.log (without the injected line)"] = vlog == slog_clean
    detail = ", ".join(f"{k} {'identical' if v else 'DIFFERENT'}" for k, v in same.items())
    if not same["states.csv"]:
        detail += "; " + _states_diff(virt / "states.csv", sock / "states.csv")
    _item(items, "states_equal_virtual", all(same.values()), detail)

    # the malformed frame: counted, survived
    cf, h, bus = b["parser_stats"]["can_feedback"], b["parser_stats"]["harness"], b["bus_stats"]
    ok = (g.get("injected_after_lines") is not None and len(injected) == 1 and cf["bad_length"] == 1
          and bus.get("rx_foreign_frames") == 1 and bus["rx_by_id"].get("0x101") == STEPS + 1
          and cf["accepted"] == STEPS * JOINTS and h["stale_joint_ticks"] == 0
          and b["watchdog"]["hold_steps"] == 0 and m["aborted"] is None)
    _item(items, "malformed_frame_counted", ok,
          f"cansend {INJECT_FRAME} after {g.get('injected_after_lines')} can.log lines; in can.log "
          f"{len(injected)}x; bad_length {cf['bad_length']}, rx_foreign_frames {bus.get('rx_foreign_frames')}, "
          f"0x101 frames {bus['rx_by_id'].get('0x101')}, accepted {cf['accepted']}, stale_joint_ticks "
          f"{h['stale_joint_ticks']}, hold_steps {b['watchdog']['hold_steps']}")

    # candump (can-utils) recorded the bench's traffic
    dump_all = read_candump(out / "candump.log")
    dump = _no_markers(dump_all)
    harness_frames = read_candump(sock / "can.log")
    markers = [f for f in dump_all if f[0] == MARKER_ID]
    ok = dump == harness_frames and len(dump) == STEPS * JOINTS + 1 and markers[-1:] == [(MARKER_ID, b"END")]
    _item(items, "candump_records", ok,
          f"candump.log {len(dump)} bus frames (+{len(markers)} markers), harness can.log {len(harness_frames)}: "
          f"{'same frames, same order' if dump == harness_frames else 'DIFFERENT'}; end marker "
          f"{'seen' if markers[-1:] == [(MARKER_ID, b'END')] else 'MISSING'}")

    # cantools decodes candump.log to states.csv's joint angles
    decoded, errors, dt_dec = _decode_candump(out / "candump.log")
    from lce_ctrl.bench.drive_model import DriveParams

    lsb = DriveParams().lsb_rad
    with open(sock / "states.csv") as fh:
        rows = list(csv.DictReader(fh))
    per_joint: dict[int, list[float]] = {j: [] for j in range(1, JOINTS + 1)}
    for j, pos in decoded:
        per_joint.setdefault(j, []).append(pos)
    worst, compared, bad = 0.0, 0, []
    for j in range(1, JOINTS + 1):
        # lockstep: the k-th frame of a joint is the one the harness used at step k
        for k, (pos, row) in enumerate(zip(per_joint[j], rows)):
            d = abs(pos - float(row[f"theta{j}_rad"]))
            worst = max(worst, d)
            compared += 1
            if not d <= lsb or math.isnan(d):
                bad.append((j, k, pos, row[f"theta{j}_rad"]))
    wrong_size = [e for e in errors if "Wrong data size" in e and "101#DEADBEEF" in e]
    other_err = [e for e in errors if "Unknown frame id 2016" not in e and e not in wrong_size]
    ok = (len(decoded) == STEPS * JOINTS and all(len(v) == STEPS for v in per_joint.values())
          and len(rows) == STEPS and not bad and len(wrong_size) == 1 and not other_err)
    _item(items, "cantools_decodes", ok,
          f"cantools decoded {len(decoded)} JointState frames ({compared} compared with states.csv), worst "
          f"|Position - theta| {worst:.2e} rad <= encoder lsb {lsb:.2e} rad: {not bad}; injected frame: "
          f"{wrong_size[0].split('::', 1)[1].strip() if wrong_size else 'NOT REPORTED'}; other errors "
          f"{other_err[:3]}; decode {dt_dec:.1f} s" + (f"; first mismatches {bad[:3]}" if bad else ""))

    # python-can's logger captured the same run
    try:
        py_all = read_pycan(out / "pycan.log")
    except Exception as exc:  # a missing/truncated file
        py_all, err = [], f"{type(exc).__name__}: {exc}"
    else:
        err = ""
    py = _no_markers(py_all)
    py_end = (MARKER_ID, b"END") in py_all
    ok = py == dump and len(py) == STEPS * JOINTS + 1 and py_end
    _item(items, "python_can_logger", ok,
          f"can.logger pycan.log {len(py)} bus frames: {'same as candump.log' if py == dump else 'DIFFERENT'}; "
          f"end marker {'seen' if py_end else 'MISSING'}; exit {g.get('recorder_exit', {}).get('can.logger')} {err}")
    return items


def _states_diff(a: Path, b: Path) -> str:
    ra = a.read_text().splitlines()
    rb = b.read_text().splitlines()
    if len(ra) != len(rb):
        return f"{len(ra)} vs {len(rb)} lines"
    head = ra[0].split(",")
    worst = 0.0
    first = None
    for i, (x, y) in enumerate(zip(ra[1:], rb[1:]), 1):
        if x == y:
            continue
        first = first or i
        for u, v in zip(x.split(","), y.split(",")):
            try:
                worst = max(worst, abs(float(u) - float(v)))
            except ValueError:
                pass
    return f"first different row {first} (t={ra[first].split(',')[0] if first else ''}), max abs diff {worst:.3g} " \
           f"over {len(head)} columns"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None, help="check folder (default runs/vcan-check-<time>)")
    ap.add_argument("--mode", default="auto", choices=("auto", "native", "guest"),
                    help="where SocketCAN runs: native vcan0, a tools/vcan-guest boot, or auto (native if it can)")
    ap.add_argument("--core", default=None, help="core of both runs (default: the virtual run's default, c)")
    ap.add_argument("--guest-phase", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    venv_py = REPO / ".venv" / "bin" / "python"
    if not args.guest_phase and venv_py.exists() and Path(sys.prefix).resolve() != venv_py.parent.parent.resolve():
        try:
            import can  # noqa: F401
            import lce_ctrl  # noqa: F401
        except ImportError:  # started with a python that lacks the package: use the repo's venv
            os.execv(str(venv_py), [str(venv_py), str(Path(__file__).resolve()), *sys.argv[1:]])
    out = Path(args.out or f"runs/vcan-check-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    if args.guest_phase:
        return guest_phase(out, args.core)
    from lce_ctrl.core import CORE_NAMES  # (after the venv switch above: this python has the package)

    # before the SocketCAN probes and the reference run: a bad --core only showed in the JSON report of a
    # failed virtual run (status 1), an --out that is a file was a FileExistsError traceback
    if args.core is not None and args.core not in CORE_NAMES:
        ap.error(f"--core {args.core!r}: choose one of {', '.join(CORE_NAMES)}")
    if args.out is not None and not args.out.strip():
        ap.error("--out '': an empty path (an unset variable?); give a folder")
    if out.exists() and not out.is_dir():
        ap.error(f"--out {args.out}: is a file; give a folder")
    # a file on the way (README.md/x) was found only when the folder was made: after the SocketCAN probes,
    # and where SocketCAN cannot run, reported as that (77) instead
    above = next(p for p in out.parents if p.exists())
    if not above.is_dir():
        ap.error(f"--out {args.out}: {above} is a file; give a folder")

    t0 = time.monotonic()
    times: dict = {}
    if args.mode in ("auto", "native"):
        native, why_native = native_vcan()
    else:
        native, why_native = False, "not tried (--mode guest)"
    mode = "native" if native else None
    why_guest = "not tried"
    if mode is None and args.mode != "native":
        ok, why_guest = guest_available()
        mode = "guest" if ok else None
    if mode is None:
        print(f"vcan_check: SocketCAN cannot run here: native: {why_native}; tools/vcan-guest: {why_guest}")
        return SKIP
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        ap.error(f"--out {out}: cannot create the folder ({exc.strerror or exc})")
    report: dict = {"mode": mode, "items": {}, "times_s": times}

    # 1. the reference: lockstep virtual run of the same scenario (builds the C core on the host)
    py = _python()
    vcmd = [*_bench_cmd(py), "run", SCENARIO, "--quiet", "--out", str(out / "virtual")]
    if args.core:
        vcmd += ["--core", args.core]
    t = time.monotonic()
    r = subprocess.run(vcmd, capture_output=True, text=True, cwd=REPO)
    times["virtual_run"] = round(time.monotonic() - t, 2)
    vm = json.loads((out / "virtual" / "metrics.json").read_text()) if (out / "virtual" / "metrics.json").exists() \
        else None
    vok = r.returncode == 0 and vm is not None and vm["aborted"] is None and vm["collisions"] == 0
    report["items"]["virtual_run"] = {"ok": vok, "detail": (r.stdout.strip().splitlines() or [""])[-1][-400:]
                                      if vok else (r.stdout + r.stderr)[-800:]}
    if vm is None:
        (out / "vcan_check.json").write_text(json.dumps(report, indent=2))
        print(json.dumps(report, indent=2))
        return 1
    core = vm["bench"]["core"]

    # 2. the SocketCAN part: one guest boot (or natively)
    phase = [py, str(Path(__file__).resolve()), "--guest-phase", "--out", str(out), "--core", core]
    env = dict(os.environ)
    t = time.monotonic()
    if mode == "guest":
        env.setdefault("LCE_VCAN_TIMEOUT", "600")
        env["LCE_VCAN_TIMES"] = "1"
        cwd, work = out, out
        if hidden_in_guest(REPO):
            # a clone under /tmp (CI) is hidden by the guest's own /tmp: share the repo itself as the
            # guest's read-write folder and let the guest write inside it, then move the results out
            cwd = REPO
            if REPO.resolve() not in out.parents:
                work = REPO / f".vcan-check-{os.getpid()}"
                work.mkdir()
            phase[phase.index("--out") + 1] = str(work)
            report["guest_cwd"] = str(cwd)
        r = subprocess.run([str(GUEST_TOOL), *phase], cwd=cwd, capture_output=True, text=True, env=env)
        if work != out:
            for f in work.iterdir():
                shutil.move(str(f), str(out / f.name))
            shutil.rmtree(work, ignore_errors=True)
        if r.returncode == 125 and "cannot prepare the guest" in r.stderr:
            print("vcan_check: SocketCAN cannot run here: tools/vcan-guest could not prepare its guest: "
                  + (r.stderr.strip().splitlines() or [""])[-1][:300])
            return SKIP
    else:
        r = subprocess.run(phase, cwd=out, capture_output=True, text=True, env=env)
    times["socketcan_phase"] = round(time.monotonic() - t, 2)
    report["socketcan_phase"] = {"exit": r.returncode, "stdout": r.stdout[-1500:], "stderr": r.stderr[-1500:]}
    if (out / "guest.json").exists():
        g = json.loads((out / "guest.json").read_text())
        report["guest"] = {k: g.get(k) for k in ("uname", "times_s", "recorder_exit", "bench_rc", "error")}

    # 3. checks
    t = time.monotonic()
    try:
        report["items"].update(host_checks(out, core))
    except Exception as exc:  # a missing file: report it as a failed item
        report["items"]["checks"] = {"ok": False, "detail": f"{type(exc).__name__}: {exc}"}
    times["checks"] = round(time.monotonic() - t, 2)
    times["total"] = round(time.monotonic() - t0, 2)
    (out / "vcan_check.json").write_text(json.dumps(report, indent=2))
    for name, it in report["items"].items():
        print(f"{'PASS' if it['ok'] else 'FAIL'} {name}: {it['detail']}")
    print(f"vcan_check: mode {mode}, times {times} -> {out}")
    return 0 if report["items"] and all(it["ok"] for it in report["items"].values()) else 1


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from lce_ctrl.interrupts import run_tool

    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
