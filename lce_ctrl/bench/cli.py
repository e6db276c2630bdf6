"""Command-line pieces of ``lce-bench`` for the bench: run options, ``plant`` and ``vision``.

``lce_ctrl/cli/bench.py`` calls :func:`add_run_options`, :func:`add_emulator_commands`
and, for any link but ``direct``, :func:`cmd_run_bench`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from ..cli.outdir import (FolderBusy, folder_name, missing_above, prepare_out, refuse_foreign_run_files,
                          refuse_other_kind, refuse_unusable_path, remove_made)
from ..config import ConfigError
from ..transports.can_bus import LinkError
from .clock import BENCH_DT_S, CLOCKS
from .lateness import late_emulators
from .report import no_step_text

#: how long ago an emulator's --epoch may be (it catches up on everything since at once)
EPOCH_PAST_S = 10.0
#: how far ahead ``--epoch`` may lie: an emulator given one a million seconds ahead waited 11 days, silent
EPOCH_AHEAD_S = 60.0


def add_run_options(run: argparse.ArgumentParser) -> None:
    # --link direct (the simulator: no bus, no emulators) refuses these four: --help said nothing of it
    bench = run.add_argument_group("bench options", "on the bus links only (virtual, udp, socketcan); "
                                   "--link direct refuses them (--faults none excepted)")
    bench.add_argument("--channel", default=None, help="bus channel (default $CAN_CHANNEL, or per link: "
                       "virtual 'lce-bench', udp the python-can IPv6 group, socketcan 'vcan0')")
    bench.add_argument("--clock", default="lockstep", choices=CLOCKS,
                       help="lockstep: deterministic, faster than real time (default); realtime: wall clock")
    bench.add_argument("--faults", default=None,
                       help="fault profile: a built-in name (none, can_drop10_sci_corrupt1, feedback_outage_200ms, "
                            "vision_outage_200ms, can_mixed, serial_noise, all) or a TOML file")
    bench.add_argument("--processes", action="store_true",
                       help="run the emulators as separate processes (udp and socketcan only: virtual is in-process; "
                            "always for udp)")
    run.add_argument("--duration", type=float, default=None,
                     help="time to run (s; default: the scenario's; shorter cuts the run, longer extends it; any link)")


def _emulator_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True, help="scenario name or .toml (theta0 / trajectories)")
    p.add_argument("--link", default=None, help="virtual | udp | socketcan (default $CAN_INTERFACE; one is needed: virtual reaches this process only)")
    p.add_argument("--channel", default=None,
                   help="bus channel (default $CAN_CHANNEL, or the link's default: python-can's udp_multicast "
                        "group for udp); the controller side must use the same")
    p.add_argument("--udp-port", type=int, default=None,
                   help="udp: port (default $CAN_UDP_PORT, else python-can's 43113; `lce-bench run --link udp` "
                        "picks a private port for its own emulators, so give both sides the same one)")
    # alone (a real controller on the other end) only the wall clock makes sense: under lockstep an
    # emulator does nothing until SYNC frames come, and only lce-bench run sends them (it passes --clock)
    p.add_argument("--clock", default="realtime", choices=CLOCKS,
                   help="realtime (default): on the wall clock, bench t = 0 at start (or --epoch); lockstep: "
                        "one step per SYNC frame of lce-bench run, which starts its emulators so")
    p.add_argument("--epoch", type=float, default=None, help="realtime: time.monotonic() of bench t = 0")
    # lce-bench run's emulator processes: the epoch comes in an EPOCH frame once all have started (sync.py)
    p.add_argument("--epoch-from-bus", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--dt", type=float, default=BENCH_DT_S,
                   help=f"control period in s: only {BENCH_DT_S}, the bench's (its drives, watchdogs and fault "
                        "timings are built for it); another value is refused")
    p.add_argument("--faults", default=None, help="fault profile: a built-in name or a .toml file (as for run)")
    p.add_argument("--stats", default=None, help="write the emulator's statistics (JSON) here on exit")


def add_emulator_commands(sub: argparse._SubParsersAction) -> None:
    from .plant import plant_main
    from .vision import vision_main

    pl = sub.add_parser("plant", help="plant emulator: Modbus commands on RS485 in, CAN joint state out")
    _emulator_common(pl)
    pl.add_argument("--rs485", required=True, help="serial port, pty path or pyserial URL of the RS485 link")
    pl.add_argument("--die-at-step", type=int, default=None, help=argparse.SUPPRESS)
    pl.add_argument("--start-delay", type=float, default=0.0, help=argparse.SUPPRESS)
    pl.set_defaults(func=_guard(plant_main))
    vi = sub.add_parser("vision", help="vision-PC emulator: scenario trajectories as SCI packets")
    _emulator_common(vi)
    vi.add_argument("--sci", required=True, help="serial port, pty path or pyserial URL of the SCI link")
    vi.set_defaults(func=_guard(vision_main))


def check_emulator_link(args: argparse.Namespace) -> None:
    """An emulator needs a bus, and ``--udp-port`` means something only on udp: ConfigError otherwise.

    ``plant --link direct`` opened its serial port and then stopped with "link 'direct' has no bus"
    (no option named, nothing to do said); ``--udp-port`` on a virtual or socketcan link was ignored.
    """
    import os

    from ..transports.can_bus import resolve_link

    link = resolve_link(args.link, args.channel, args.udp_port)  # (a bad value: LinkError naming it)
    option = "--link" if args.link else f"$CAN_INTERFACE (={os.environ.get('CAN_INTERFACE', '')})"
    if link.link == "virtual" and not args.link and not os.environ.get("CAN_INTERFACE", "").strip():
        # the default bus: started alone, it sent its frames onto a bus that exists inside this
        # process only, where no controller could see them, and said nothing
        raise ConfigError("(command line)", "--link", "(none: the default, virtual)",
                          "a bus another process can reach: --link udp or --link socketcan (python-can's "
                          "virtual bus exists inside one process only; give --link virtual for that)")
    if link.link == "direct":
        raise ConfigError("(command line)", option, link.link,
                          "a bus for the emulator: --link virtual, udp or socketcan ('direct' is the simulator "
                          "of lce-bench run, with no bus and no emulators)")
    if args.udp_port is not None and link.link != "udp":
        raise ConfigError("(command line)", "--udp-port", args.udp_port,
                          f"no --udp-port on link '{link.link}' (only udp has a port): use --link udp, or leave it out")


def _guard(fn):  # type: ignore[no-untyped-def]
    def run(args: argparse.Namespace) -> int:
        from .run import check_bench_dt

        check_bench_dt(args.dt, "(command line)", "--dt", "leave --dt at its default")
        check_emulator_link(args)
        for option in ("rs485", "sci"):  # --rs485 "$PORT" with PORT unset: "could not open port : [Errno 2] ..."
            refuse_unusable_path(getattr(args, option, None), f"--{option}", "a serial port, pty path or pyserial URL")
        if args.stats is not None:  # written on exit: a path that cannot take it would fail only then
            stats = Path(args.stats)
            if stats.is_dir() or not stats.parent.is_dir():
                raise ConfigError("(command line)", "--stats", args.stats,
                                  "a file path in an existing folder (the statistics are written there on exit)")
        delay = getattr(args, "start_delay", 0.0)  # the plant's test hook (a process slow to start)
        if not (math.isfinite(delay) and 0.0 <= delay <= 60.0):
            raise ConfigError("(command line)", "--start-delay", delay, "a delay between 0 and 60 s")
        if args.epoch is not None and args.clock != "realtime":
            # lockstep steps on the controller's SYNC frames: an epoch there was accepted and did nothing
            raise ConfigError("(command line)", "--epoch", args.epoch,
                              "no --epoch under --clock lockstep (the steps follow the controller's SYNC frames): "
                              "add --clock realtime, or leave --epoch out")
        if args.epoch is not None:
            # the emulator runs every event from bench t = 0 to now at once: an epoch long past (--epoch 0,
            # i.e. the boot) flooded the bus with the feedback of the whole uptime, NaN without end
            now = time.monotonic()
            if not (math.isfinite(args.epoch) and now - EPOCH_PAST_S <= args.epoch <= now + EPOCH_AHEAD_S):
                raise ConfigError("(command line)", "--epoch", args.epoch,
                                  f"the time.monotonic() of bench t = 0, at most {EPOCH_PAST_S:g} s ago or "
                                  f"{EPOCH_AHEAD_S:g} s ahead (now {now:.3f}); leave it out to start at once")
        elif args.clock == "realtime" and not args.epoch_from_bus:
            args.epoch = time.monotonic()
        return int(fn(args))

    return run


def cmd_run_bench(args: argparse.Namespace, link) -> int:  # type: ignore[no-untyped-def]
    from ..cli.outdir import default_run_folder
    from ..sim.runner import fmt_metric
    from .faults import load_profile
    from .run import INTERRUPTED, INTERRUPTED_STATUS, BenchOptions, check_options, run_bench

    faults = load_profile(args.faults)
    core_tag = args.core or "c"
    named_at = time.time()  # (a rename after a fallback keeps the folder's time stamp)
    out = Path(args.out) if args.out else default_run_folder(f"{folder_name(Path(args.scenario).stem)}-{link.link}-{core_tag}",
                                                             now=named_at)
    opt = BenchOptions(scenario=args.scenario, link=link, clock=args.clock, faults=faults, faults_spec=args.faults,
                       out=out, core=args.core, config=args.config, quiet=args.quiet,
                       processes=True if args.processes else None, duration_s=args.duration,
                       plots=args.plots)
    check_options(opt)  # before the run folder exists
    refuse_other_kind(out, "run")
    refuse_foreign_run_files(out)  # (files of a run's names that no run wrote: the user's, not replaced)
    from ..codegen import CodegenError
    from ..core.cbuild import CoreBuildError
    from ..interrupts import interrupts_raise

    # SIGTERM as Ctrl-C from before the folder is made: at its default it killed a run still building its
    # law (the first second or two) and left an empty run folder (run_bench's own handler comes later)
    with interrupts_raise():
        existed = out.exists()
        made_above = missing_above(out)  # (--out new/dir/run: new and new/dir go too if nothing ran)
        try:
            prepare_out(out)
            m = run_bench(opt)
        except FolderBusy:  # another run is writing into it (and may have made it): its folder, left alone
            raise
        except OSError as exc:
            # a full disk shows when a buffered file is flushed, without a file name: name the folder
            if not existed:
                remove_made(out, made_above)
            if exc.filename is None:
                raise OSError(exc.errno, exc.strerror or str(exc), f"{out} (the run folder)") from exc
            raise
        except (ConfigError, LinkError, CoreBuildError, CodegenError, KeyboardInterrupt):
            # nothing ran (a bad option, no compiler, or Ctrl-C / SIGTERM while the law or the links were
            # being set up: once the loop runs, run_bench writes the folder itself): leave no run folder
            if not existed:
                remove_made(out, made_above)
            raise
    b = m["bench"]
    if "out" in m:  # aborted, beside the earlier run's results it did not replace
        print(f"lce-bench: the earlier run's results in {out} are kept; this aborted run's files are in {m['out']}",
              file=sys.stderr)
        out = Path(m["out"])
    elif args.out is None and b["core"] != core_tag:  # the fallback to casadi64: a '-c-' folder held no C run
        out = _renamed_for_core(out, f"{folder_name(Path(args.scenario).stem)}-{link.link}-{b['core']}", named_at)
    lt = b["loop_timing"]
    tail = (f"jitter_ms_p99={lt.get('jitter_ms_p99', 0):.3f} deadline_misses={lt.get('deadline_misses')}"
            if args.clock == "realtime" else f"realtime_factor={m.get('realtime_factor')}")
    print(f"{m['scenario']}: link={link.link} clock={args.clock} core={b['core']} faults={b['faults']} "
          f"converged={m.get('converged')} t_converge_s={fmt_metric(m.get('t_converge_s'))} "
          f"collisions={m.get('collisions')} "
          f"min_clearance_mm={fmt_metric(m.get('min_clearance_mm'))} hold_steps={b['watchdog']['hold_steps']} "
          f"fault_steps={m.get('fault_steps')} "
          f"wall_s={b['loop_wall_s']:.2f} {tail} aborted={m['aborted']} -> {out}")
    if not m.get("steps"):
        why = no_step_text(b["watchdog"]["steps_before_first_feedback"])
        print(f"lce-bench: warning: {why[0].lower()}{why[1:]}", file=sys.stderr)
    for late in late_emulators(b.get("emulators") or {}):
        print(f"lce-bench: warning: {late} (the host was too busy for the emulator processes: a quieter host, "
              "root for SCHED_FIFO, or --clock lockstep gives faithful timing)", file=sys.stderr)
    if not m["aborted"]:
        return 0
    return INTERRUPTED_STATUS if m["aborted"].startswith(INTERRUPTED) else 1


def _renamed_for_core(out: Path, name: str, named_at: float) -> Path:
    """The default run folder ``out`` moved to the default folder ``name`` (the core that ran); ``out`` if it cannot be.

    A default folder is named before the run, from the core asked for (``c`` without ``--core``); after the
    fallback to casadi64 a folder ``fig12-virtual-c-...`` held a run in double. The new name keeps the time
    stamp (``-2``, ... if taken); a failed rename leaves the run where it is.
    """
    from ..cli.outdir import default_run_folder

    target = default_run_folder(name, out.parent, named_at)
    try:
        out.rename(target)
    except OSError:
        return out
    return target
