"""``lce-bench run`` over a bus: start what is needed, run, stop everything, write the run folder.

Topology: the harness owns the controller ends of two raw pty pairs (RS485 and SCI)
and one bus; the emulators own the other ends.  ``virtual`` and ``socketcan`` run the
emulators in this process by default; ``udp`` (or ``processes=True``) starts them as
``lce-bench plant`` / ``lce-bench vision`` processes on the pty paths, with a private
UDP port, and drives them with SYNC/ACK frames under the lockstep clock
(:mod:`.sync`) or a shared monotonic epoch under the realtime clock (sent in an EPOCH frame
once both have started).

Realtime with emulator processes: a tick that finds no JointState frame waits up to
:data:`LATE_FEEDBACK_GRACE_S` for late ones (:meth:`.Harness.wait_late_feedback`) before
the core runs, so a few ms of process lateness is not taken for a feedback outage.
An emulator process that stops sending its ALIVE frames (:mod:`.sync`; stopped, e.g. by
SIGSTOP, or stuck) for ``ack_timeout_s`` ends the run, as a missing ACK does under lockstep
(:class:`_AliveWatch`).

Whatever happens (Ctrl-C, SIGTERM, an emulator that dies or stops answering), the
emulators are stopped, every file is flushed and the run folder is written with
``"aborted": reason`` in metrics.json (null for a complete run, whose emulators all stopped
with status 0 at the STOP frame: one that had to be terminated, or exited with another
status, is reported as a dead one is, :meth:`_Children.end_problem`).  The files are written
into a staging folder inside it and moved in at the end, in place of an earlier run's: a
file that cannot be written (a full disk) leaves the folder as it was.  The folder is
locked for the run (:func:`~lce_ctrl.cli.outdir.lock_out`): a second run into it is refused.
"""

from __future__ import annotations

import contextlib
import gc
import json
import math
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..cli.outdir import (ABORTED_PREFIX, check_replaceable, clear_run_files, holds_run, locked_for_run, make_stage,
                          move_into, set_aside)
from ..config import ConfigError, load_controller, load_scenario
from ..config.fit import check_scenario_fits, check_vision_range, warn_scenario
from ..core import make_core
from ..progress import redraw_interval
from ..transports.can_bus import UDP_DEFAULT_PORT, CanLink, open_bus, private_udp_port
from ..transports.serial_link import LinkClosed, LinkTimeout, link_stats, open_pty_pair
from .. import interrupts
from . import sync
from .canlog import CanLog
from .clock import BENCH_DT_S, LockstepClock, LoopTiming, RealtimeClock, normal_priority, try_realtime_priority
from .drive_model import DriveParams
from .faults import FaultProfile
from .harness import BenchStalled, Captures, Harness
from .lateness import LATE_FEEDBACK_GRACE_S
from .plant import PlantEmulator, finish_input
from .vision import VisionEmulator, VisionParams


#: realtime: bench t = 0 is this long after the loop is ready; with emulator processes, after their
#: EPOCH frame is sent (:mod:`.sync`), so that they have it before their first event (2-4 ms before t = 0)
EPOCH_MARGIN_S = 0.05
EPOCH_MARGIN_PROCESSES_S = 0.2


def exit_text(rc: int) -> str:
    """How a child process ended, for a message: "exited with status 1", or "was killed by SIGKILL" for -9."""
    if rc < 0:
        try:
            return f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"was killed by signal {-rc}"
    return f"exited with status {rc}"


class EmulatorDied(RuntimeError):
    pass


#: how long the emulator processes have to stop after the STOP frame before they are terminated
STOP_TIMEOUT_S = 3.0


@dataclass
class BenchOptions:
    scenario: str
    link: CanLink
    clock: str = "lockstep"
    faults: FaultProfile = field(default_factory=FaultProfile)
    faults_spec: str | None = None
    out: Path = Path("runs/bench")
    core: str | None = None
    config: str | None = None
    quiet: bool = True
    processes: bool | None = None  # None: only for udp
    duration_s: float | None = None
    plots: bool = True  # False: no PNGs (batch runs; runs in an emulated guest, where matplotlib takes minutes)
    ack_timeout_s: float = 10.0
    plant_args: list[str] = field(default_factory=list)  # extra arguments for the plant process (tests)
    late_feedback_grace_s: float | None = None  # None: LATE_FEEDBACK_GRACE_S (realtime, processes)


def pick_core(name: str | None, law: Any) -> tuple[Any, str, str | None]:
    """The requested core, or by default 'c' with a documented fallback to casadi64."""
    if name:
        return make_core(name, law), name, None
    try:
        return make_core("c", law), "c", None
    except Exception as exc:  # the C core is not built / not available yet
        note = f"core 'c' unavailable ({type(exc).__name__}: {exc}); used casadi64"
        # on the terminal too: the fallback was said only in metrics.json and report.md, so a run meant to
        # have the generated C in the loop (a wrong $LCE_CC or $LCE_CACHE) ran CasADi in double unnoticed
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        print(f"lce-bench: warning: core 'c' unavailable ({reason}): running casadi64 (double) instead; "
              "--core c makes this an error", file=sys.stderr)
        return make_core("casadi64", law), "casadi64", note


class _Children:
    """Emulator processes started by this run (stopped by their own handles only)."""

    def __init__(self) -> None:
        self.procs: dict[str, subprocess.Popen] = {}
        self.files: list[Any] = []
        self.forced: list[str] = []  # those that had to be terminated or killed by stop()

    def start(self, name: str, argv: list[str], out: Path) -> None:
        err = open(out / f"{name}.stderr", "w")
        self.files.append(err)
        self.procs[name] = subprocess.Popen([sys.executable, "-m", "lce_ctrl.cli.bench", *argv],
                                            stdout=err, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def check(self) -> None:
        for name, p in self.procs.items():
            rc = p.poll()
            if rc is not None:
                raise EmulatorDied(f"{name} emulator {exit_text(rc)} (see {name}.stderr)")

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> dict[str, int | None]:
        deadline = time.monotonic() + timeout
        codes: dict[str, int | None] = {}
        for name, p in self.procs.items():
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.forced.append(name)
                p.terminate()
                try:
                    p.wait(1.0)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            codes[name] = p.returncode
        for f in self.files:
            f.close()
        return codes

    def end_problem(self, codes: dict[str, int | None], timeout: float = STOP_TIMEOUT_S) -> str | None:
        """Why the emulators' end makes a run that ran to its end fail (None if they all stopped with 0).

        An emulator that ignored the STOP frame was stopped or stuck (its statistics are lost or
        partial, and under realtime its data stopped coming while the run went on); one that
        exited with another status failed in its last steps or while writing its statistics.
        Status 130 is not one: a Ctrl-C at the terminal after the last tick reaches the emulators
        too (the run ignores it while its folder is written), and they end with their statistics.
        """
        if self.forced:
            names = " and ".join(self.forced)
            return (f"BenchStalled: the {names} emulator{'s' if len(self.forced) > 1 else ''} did not stop within "
                    f"{timeout:g} s of the end of the run: stopped or stuck (ended with status "
                    f"{', '.join(str(codes.get(n)) for n in self.forced)}; see "
                    f"{', '.join(n + '.stderr' for n in self.forced)})")
        for name, rc in codes.items():
            if rc not in (0, INTERRUPTED_STATUS):
                return f"EmulatorDied: {name} emulator {exit_text(rc)} at the end of the run (see {name}.stderr)"
        return None


class _AliveWatch:
    """Realtime over processes: when each emulator last said it was alive (its ALIVE frames, :mod:`.sync`).

    Under lockstep a stopped or stuck emulator shows as a missing ACK (:meth:`.Harness.wait_acks`,
    ``ack_timeout_s``); on the wall clock nothing waits for it, so a SIGSTOPped vision emulator
    left the run holding, without vision, to its end (where :meth:`_Children.end_problem` finds it
    only then).  :meth:`check` raises :class:`BenchStalled` once one
    has been silent for longer than ``timeout``; :meth:`silence_max` is the longest silence of each
    (metrics.json ``emulator_silence_s_max``: a stall that ended before the timeout shows there).
    """

    def __init__(self, nodes: set[int], timeout: float, now: float) -> None:
        self.timeout = timeout
        self.last = {n: now for n in nodes}
        self.gap_max = {n: 0.0 for n in nodes}

    def check(self, harness: Harness, now: float) -> None:
        for a in harness.acks:
            if a.kind == sync.KIND_ALIVE and a.node in self.last:
                self.gap_max[a.node] = max(self.gap_max[a.node], now - self.last[a.node])
                self.last[a.node] = now
        harness.acks = [a for a in harness.acks if a.kind != sync.KIND_ALIVE]
        silent = {n for n, t in self.last.items() if now - t > self.timeout}
        if silent:
            raise BenchStalled(f"no sign of life (ALIVE frame) from {sync.node_names(silent)} for {self.timeout:g} s "
                               f"(realtime): stopped or stuck (see "
                               f"{', '.join(sync.NODE_NAMES[n] + '.stderr' for n in sorted(silent))})")

    def silence_max(self, now: float) -> dict[str, float]:
        """The longest silence of each emulator in s, rounded up to the millisecond: a silence that
        passed the timeout by less than 0.5 ms must not read as the timeout itself."""
        return {sync.NODE_NAMES[n]: math.ceil(1000.0 * max(self.gap_max[n], now - self.last[n]) - 1e-9) / 1000.0
                for n in sorted(self.last)}


def run_link(link: CanLink) -> CanLink:
    """The link a run uses: udp on a private port per run, unless one was chosen (``$CAN_UDP_PORT``)."""
    if link.link == "udp" and link.port == UDP_DEFAULT_PORT and not link.port_chosen:
        return CanLink(link.link, link.channel, private_udp_port())
    return link


def check_bench_dt(dt_s: float, file: str, key: str = "control.dt_s",
                   hint: str = f"set dt_s = {BENCH_DT_S}, or run with --link direct") -> None:
    """ConfigError unless ``dt_s`` is the bench's period (the simulator, ``--link direct``, takes any)."""
    if not abs(dt_s - BENCH_DT_S) <= 1e-12:
        raise ConfigError(file, key, dt_s, f"{BENCH_DT_S} on the bench (its emulators, watchdogs and fault "
                          f"timings are built for a 20 ms period): {hint}")


#: how ``"aborted"`` starts for a run stopped by Ctrl-C or SIGTERM; the command then exits with
#: INTERRUPTED_STATUS (128 + SIGINT, as ``--link direct`` and ``compare`` do), 1 for other aborts
INTERRUPTED = "interrupted"
INTERRUPTED_STATUS = 130


def check_bench_joints(n_joints: int, file: str, key: str = "robot.link_lengths_mm") -> None:
    """ConfigError unless the CAN feedback (the DBC: one JointState frame per joint) carries ``n_joints``."""
    from ..protocols.can_feedback import MAX_JOINTS

    if not 1 <= n_joints <= MAX_JOINTS:
        raise ConfigError(file, key, f"{n_joints} joints",
                          f"at most {MAX_JOINTS} joints on the bench (the CAN feedback's DBC has a JointState "
                          f"frame for joints 1..{MAX_JOINTS}): run this robot with --link direct")


def check_options(opt: BenchOptions) -> tuple[Any, Any]:
    """Everything in ``opt`` that can be wrong before anything runs (ConfigError); (config, scenario)."""
    cfg = load_controller(opt.config)
    scenario = load_scenario(opt.scenario)
    check_scenario_fits(scenario, cfg, opt.duration_s)
    check_vision_range(scenario, scenario.duration_s if opt.duration_s is None else opt.duration_s, cfg.dt_s)
    check_bench_dt(cfg.dt_s, cfg.source)
    check_bench_joints(cfg.n_joints, cfg.source)
    if opt.processes and opt.link.in_process_only:
        raise ConfigError("(command line)", "--processes", True,
                          f"a link between processes: --processes needs udp or socketcan (link "
                          f"'{opt.link.link}' exists inside one process only)")
    return cfg, scenario


def emulator_common_args(opt: BenchOptions, link: CanLink, dt: float) -> list[str]:
    """The ``lce-bench plant`` / ``vision`` options both emulator processes of a run get.

    ``--udp-port`` only on udp: an emulator refuses it on another link (it would be ignored there),
    and socketcan runs with ``--processes`` passed it.
    """
    args = ["--scenario", opt.scenario, "--link", link.link, "--channel", link.channel,
            *(["--udp-port", str(link.port)] if link.link == "udp" else []),
            "--clock", opt.clock, "--dt", repr(dt)]
    return args + (["--faults", opt.faults_spec] if opt.faults_spec else [])


def run_bench(opt: BenchOptions) -> dict[str, Any]:
    from ..law.default import build_paper_law
    from .report import write_bench_folder

    cfg, scenario = check_options(opt)
    warn_scenario(scenario, cfg, opt.duration_s)
    for line in opt.faults.windows_after(opt.duration_s if opt.duration_s is not None else scenario.duration_s):
        print(f"lce-bench: warning: {line}", file=sys.stderr)
    law = build_paper_law(cfg)
    core, core_name, core_note = pick_core(opt.core, law)
    interrupts.check_interrupt()  # a Ctrl-C / SIGTERM that CasADi swallowed while the law was built
    dt = cfg.dt_s
    duration = opt.duration_s if opt.duration_s is not None else scenario.duration_s
    steps = int(round(duration / dt))
    processes = opt.link.link == "udp" if opt.processes is None else opt.processes
    link = run_link(opt.link)
    out = Path(opt.out)

    # everything the run holds, closed right here if setting up fails (else by the run's finally);
    # the buses first: a link that cannot be opened leaves no file behind
    with contextlib.ExitStack() as setup:
        bus = open_bus(link)
        setup.callback(_shutdown, bus)
        plant_bus = None
        if not processes:
            plant_bus = open_bus(link)
            setup.callback(_shutdown, plant_bus)
        rs485_m, rs485_s, rs485_path = open_pty_pair("rs485")
        setup.callback(rs485_m.close)
        setup.callback(rs485_s.close)
        sci_m, sci_s, sci_path = open_pty_pair("sci")
        setup.callback(sci_m.close)
        setup.callback(sci_s.close)
        out.mkdir(parents=True, exist_ok=True)
        out_lock = contextlib.ExitStack()  # held until the folder is written (another run into it: FolderBusy)
        locked_for_run(out, out_lock)
        setup.callback(out_lock.close)
        check_replaceable(out)  # (they are replaced at the end: a file that cannot be is found now)
        # the run's files are written aside and moved in at the end, in place of an earlier run's (never
        # mixed with them); a folder that cannot take them (a full disk) is left as it was
        stage = make_stage(out)
        setup.callback(shutil.rmtree, stage, True)
        canlog = CanLog(stage / "can.log", link.log_channel())
        setup.callback(canlog.close)
        captures = Captures(*(setup.enter_context(open(stage / name, "wb"))
                              for name in ("rs485_tx.bin", "rs485_rx.bin", "sci_rx.bin")))
        harness = Harness(law, core, scenario, bus, rs485_m, sci_m, canlog, captures, opt.faults)
        setup.pop_all()
    children = _Children()
    plant = cam = None
    alive: _AliveWatch | None = None
    clock = LockstepClock() if opt.clock == "lockstep" else RealtimeClock(time.monotonic() + 1e9)
    timing = LoopTiming(dt)
    grace = LATE_FEEDBACK_GRACE_S if opt.late_feedback_grace_s is None else opt.late_feedback_grace_s
    aborted: str | None = None
    emu_stats: dict[str, Any] = {}
    child_codes: dict[str, int | None] = {}
    old_handlers = {s: signal.getsignal(s) for s in interrupts.STOP_SIGNALS}

    gate = _StepGate()
    try:
        signal.signal(signal.SIGTERM, gate.handler)
        if old_handlers[signal.SIGHUP] in (signal.SIG_DFL, interrupts._raise_interrupt):  # (nohup's SIG_IGN stays)
            signal.signal(signal.SIGHUP, gate.handler)
        # Python's default, or interrupts_raise's (lce-bench run's, from before the law is built); an
        # ignored SIGINT stays ignored
        if old_handlers[signal.SIGINT] in (signal.default_int_handler, interrupts._raise_interrupt):
            signal.signal(signal.SIGINT, gate.handler)
    except ValueError:  # not the main thread (a tool's worker): signals go to the main thread anyway
        pass
    t_wall0 = time.perf_counter()
    timing_policy = "n/a"
    gc_was_enabled, gc_frozen_before = gc.isenabled(), gc.get_freeze_count()
    loop_wall = 0.0
    try:
        if processes:
            common = emulator_common_args(opt, link, dt)
            rs485_s.close()
            sci_s.close()
            # realtime: the epoch is sent once both have started (below), however long that took
            epoch_args = ["--epoch-from-bus"] if opt.clock == "realtime" else []
            children.start("plant", ["plant", *common, *epoch_args, "--rs485", rs485_path,
                                     "--stats", str(stage / "plant_stats.json"), *opt.plant_args], stage)
            children.start("vision", ["vision", *common, *epoch_args, "--sci", sci_path,
                                      "--stats", str(stage / "vision_stats.json")], stage)
            _wait_hellos(harness, children, timeout=30.0)
        else:
            plant = PlantEmulator(scenario.theta0_rad, plant_bus, rs485_s, DriveParams(), opt.faults,
                                  t_start=-dt, dt=dt)
            cam = VisionEmulator(scenario, sci_s, VisionParams(), opt.faults, t_start=-dt)
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"{scenario.name} [{link.link}/{opt.clock}/{core_name}]", unit="step",
                   delay=1.0, disable=opt.quiet, leave=False, mininterval=redraw_interval())
        if opt.clock == "realtime":
            gc.collect()
            gc.freeze()
            gc.disable()  # no collector pauses inside the 20 ms loop (re-enabled when it ends)
            timing_policy = try_realtime_priority()
            # bench t = 0 is chosen now that everything is ready: an epoch fixed before the setup (or
            # before the emulator processes started) let the first ticks start late and run back to back
            clock = RealtimeClock(time.monotonic() + (EPOCH_MARGIN_PROCESSES_S if processes else EPOCH_MARGIN_S))
            if processes:
                bus.send(sync.epoch_message(clock.epoch))
                # (from t = 0, the first tick: the emulators start on the EPOCH frame, a margin before it)
                alive = _AliveWatch({sync.NODE_PLANT, sync.NODE_VISION}, opt.ack_timeout_s, clock.epoch)
        t_loop0 = time.perf_counter()
        for k in range(steps):
            t = k * dt
            if opt.clock == "lockstep":
                w0 = time.perf_counter()
                if plant is not None and cam is not None:
                    plant.receive(rs485_s.read_until_total(rs485_m.tx_bytes), t - dt)
                    plant.advance(t)
                    cam.advance(t)
                    harness.drain_can(t, until_total=plant.frames_sent)
                    harness.read_serial(t, sci_total=sci_s.tx_bytes, rs485_total=rs485_s.tx_bytes)
                else:
                    bus.send(sync.sync_message(k, rs485_m.tx_bytes))
                    harness.bus_stats["tx_sync_frames"] += 1
                    acks = harness.wait_acks(k, {sync.NODE_PLANT, sync.NODE_VISION}, opt.ack_timeout_s,
                                             alive=children.check)
                    harness.drain_can(t, until_total=harness.emulator_can_total(acks[sync.NODE_PLANT].can_total))
                    harness.read_serial(
                        t, sci_total=sync.unwrap16(sci_m.rx_bytes, acks[sync.NODE_VISION].serial_total),
                        rs485_total=sync.unwrap16(rs485_m.rx_bytes, acks[sync.NODE_PLANT].serial_total))
                clock.wait_until(t)
                with gate.step():  # (the step and its timing record, then a held signal)
                    harness.tick(t)
                    timing.add(w0, w0, time.perf_counter())
            else:
                if plant is not None and cam is not None:
                    _service_until(clock, plant, cam, rs485_s, t, t - dt + 0.0015)
                else:
                    children.check()
                    clock.wait_until(t)
                start = clock.now()
                harness.drain_can(start)
                if processes and harness.wait_late_feedback(clock.now, t + grace):
                    start = clock.now()  # the core starts late by the wait: it shows in the jitter
                harness.read_serial(start)
                if alive is not None:
                    alive.check(harness, time.monotonic())
                with gate.step():
                    harness.tick(t)
                    timing.add(t, start, clock.now())
            bar.update(1)
        bar.close()
        loop_wall = time.perf_counter() - t_loop0
    except KeyboardInterrupt:
        aborted = f"{INTERRUPTED} (Ctrl-C, SIGTERM or SIGHUP)"
    except (BenchStalled, EmulatorDied, LinkTimeout, LinkClosed) as exc:
        aborted = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # still leave a complete run folder, then re-raise below
        aborted = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        # from here on a second Ctrl-C or a SIGTERM must not cut the run folder short (stopping
        # the emulators and writing take a few seconds): both are ignored until it is written
        _ignore_signals(old_handlers)
        silence = alive.silence_max(time.monotonic()) if alive is not None else None  # (before the stop's wait)
        moving = False
        try:
            if opt.clock == "realtime":  # only what the realtime loop changed: a caller's own settings stay
                if gc_was_enabled:
                    gc.enable()
                if not gc_frozen_before:  # else unfreeze would also release what the caller froze
                    gc.unfreeze()  # else every object alive before the loop is never collected
            if timing_policy != "n/a":
                normal_priority()
            if loop_wall == 0.0:
                loop_wall = time.perf_counter() - t_wall0
            if processes:
                try:  # (with the RS485 total: the plant takes the last command before its statistics)
                    bus.send(sync.sync_message(sync.STOP_STEP, rs485_m.tx_bytes))
                except Exception:
                    pass
                child_codes = children.stop()
                if aborted is None:  # every tick ran: the emulators must have ended well too
                    aborted = children.end_problem(child_codes)
                for name in ("plant", "vision"):
                    p = stage / f"{name}_stats.json"
                    if p.exists():
                        try:
                            emu_stats[name] = json.loads(p.read_text())
                        except ValueError:
                            pass
            else:
                if plant is not None:
                    _finish_plant(plant, rs485_m, rs485_s, (len(harness.rows) - 1) * dt)
                    emu_stats["plant"] = plant.all_stats()
                if cam is not None:
                    emu_stats["vision"] = cam.all_stats()
            for obj in (bus, plant_bus):
                if obj is not None:
                    _shutdown(obj)
            for l in (rs485_m, rs485_s, sci_m, sci_s):
                l.close()
            canlog.close()
            captures.close()
            info = {"link": link.link, "channel": link.channel, "clock": opt.clock, "core": core_name,
                    "core_note": core_note, "faults": opt.faults.name, "fault_profile": opt.faults.as_dict(),
                    "processes": processes, "udp_port": link.port if link.link == "udp" else None,
                    "bench_time_s": len(harness.rows) * dt, "loop_wall_s": loop_wall,
                    "children_exit": child_codes, "scheduler": timing_policy, "config": cfg.source,
                    # the controller's ends (the emulators report theirs: rs485_link, sci_link)
                    "serial_links": {"rs485": link_stats(rs485_m), "sci": link_stats(sci_m)}}
            if opt.clock == "realtime" and processes:
                info["late_feedback"] = {**harness.late_feedback, "grace_ms": 1e3 * grace}
                info["emulator_silence_s_max"] = silence
            metrics = write_bench_folder(stage, harness, scenario, info, emu_stats, timing, aborted,
                                         plots=opt.plots)
            moving = True
            if aborted is not None and holds_run(out):
                # an aborted run does not replace an earlier one's results: a Ctrl-C a few seconds into a
                # re-run turned a complete run of 1000 steps into one of 183; it goes beside them instead
                aside = set_aside(stage, out, ABORTED_PREFIX)
                metrics["out"] = str(aside)
            else:
                clear_run_files(out)  # (if this or the move fails, what is left stays in the staging folder)
                move_into(stage, out)
                shutil.rmtree(stage)
        finally:
            if not moving:  # a file that could not be written or flushed (a full disk): the folder stays as it was
                shutil.rmtree(stage, ignore_errors=True)
            out_lock.close()
            _restore_signals(old_handlers)
    return metrics


class _StepGate:
    """SIGINT / SIGTERM as KeyboardInterrupt, but never in the middle of a step.

    A Ctrl-C that landed inside ``Harness.tick`` could leave the step half recorded (its time
    and angles without its clearances: the run folder then failed with an IndexError, or a
    command sent but not captured); inside a step it is held and raised when the step is done
    (a millisecond or so later).
    """

    def __init__(self) -> None:
        self.in_step = False
        self.pending = False

    def handler(self, signum: int, frame: Any) -> None:
        if self.in_step:
            self.pending = True
            return
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def step(self) -> Any:
        self.in_step = True
        try:
            yield
        finally:
            self.in_step = False
        if self.pending:
            raise KeyboardInterrupt


def _finish_plant(plant: PlantEmulator, rs485_m: Any, rs485_s: Any, t_sent: float) -> None:
    """In-process end of run (:func:`plant.finish_input` up to what the harness wrote). Never raises:
    the run folder is written whatever the links' state."""
    try:
        finish_input(plant, rs485_s, rs485_m.tx_bytes, t_sent)
    except Exception:
        pass


def _shutdown(bus: Any) -> None:
    try:
        bus.shutdown()
    except Exception:
        pass


class _WritingNotice:
    """The handler while the run folder is written: the signal is not acted on, and said so once.

    A Ctrl-C during the few seconds of plots after a run was ignored without a word (it looked
    as if the command had hung, or had not seen it).
    """

    def __init__(self) -> None:
        self.said = False

    def __call__(self, signum: int, frame: Any) -> None:
        if self.said or signum == signal.SIGHUP:  # (after a hangup there is no terminal to tell)
            return
        self.said = True
        try:
            print("lce-bench: writing the run folder first (a few seconds); the command ends then", file=sys.stderr)
        except (OSError, ValueError):  # a closed or broken stderr: the folder matters more than the line
            pass


def _ignore_signals(handlers: dict[int, Any]) -> None:
    notice = _WritingNotice()
    for sig in handlers:
        try:
            # (SIG_IGN for a signal that was ignored before: nohup's SIGHUP, a background job's SIGINT)
            signal.signal(sig, signal.SIG_IGN if handlers[sig] is signal.SIG_IGN else notice)
        except ValueError:  # not the main thread: signals go to the main thread anyway
            pass


def _restore_signals(handlers: dict[int, Any]) -> None:
    for sig, handler in handlers.items():
        if handler is None:  # installed outside Python: cannot be restored from here
            continue
        try:
            signal.signal(sig, handler)
        except ValueError:
            pass


def _wait_hellos(harness: Harness, children: _Children, timeout: float) -> None:
    need = {sync.NODE_PLANT, sync.NODE_VISION}
    deadline = time.monotonic() + timeout
    while True:
        got = {a.node for a in harness.acks if a.kind == sync.KIND_HELLO}
        if need <= got:
            harness.acks = [a for a in harness.acks if a.kind != sync.KIND_HELLO]
            return
        children.check()
        if time.monotonic() > deadline:
            raise BenchStalled(f"{sync.node_names(need - got)} did not start within {timeout} s (no HELLO frame; "
                               f"see {', '.join(sync.NODE_NAMES[n] + '.stderr' for n in sorted(need - got))})")
        msg = harness.bus.recv(0.05)
        if msg is not None:
            harness._on_frame(0.0, msg)


def _service_until(clock: RealtimeClock, plant: PlantEmulator, cam: VisionEmulator, rs485_s: Any,
                   t_tick: float, t_poll: float) -> None:
    """Realtime, in-process: run the emulators' events on the wall clock until the tick."""
    polled = False
    while True:
        te = min(plant.next_event(), cam.next_event(), t_tick)
        if not polled and t_poll < te:
            te = t_poll
        if te >= t_tick:
            clock.wait_until(t_tick)
            return
        clock.wait_until(te)
        now = clock.now()
        if te == t_poll:
            polled = True
        plant.receive(rs485_s.read(0.0), now - plant.wire_s)
        plant.advance(now)
        cam.advance(now)
