"""``lce-bench``: closed-loop runs, calibration, scenario listing.

User mistakes (bad config, unknown scenario) print one line and exit 2; no traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..bench import cli as bench_cli
from ..config import ConfigError, default_controller_path, list_scenarios, load_controller, load_scenario
from ..config.scenario import load_shipped_scenario
from ..config.fit import check_scenario_fits, warn_scenario
from .outdir import (clear_run_files, default_run_folder, folder_name, refuse_foreign_run_files, refuse_other_kind,
                     refuse_unusable_path, staged_out)
from ..core import CORE_NAMES
from ..interrupts import is_mangled_interrupt
from ..plan import kernels
from ..transports.can_bus import LINKS, LinkError, resolve_link

if TYPE_CHECKING:  # (the parser imports nothing heavy: --help stays fast)
    import numpy as np

    from ..config.scenario import Scenario
    from ..core import Core
    from ..law.step import Law
    from ..sim.runner import RunResult


def _default_out(scenario: str, core: str) -> Path:
    return default_run_folder(f"{folder_name(scenario)}-{core}")  # (the name is free text in the user's file)


def cmd_run(args: argparse.Namespace) -> int:
    from ..core import make_core
    from ..law.default import build_paper_law
    from ..sim.runner import fmt_metric, simulate, write_run_folder

    link = resolve_link(args.link, args.channel)  # a bad --link / $CAN_INTERFACE is a LinkError naming it
    if args.supervisor and link.link != "direct":
        raise ConfigError("(command line)", "--supervisor", True,
                          f"--link direct (the route supervisor runs in the simulator; the bench's harness has no "
                          f"joint-target input for it yet, and this run's link is '{link.link}')")
    if link.link != "direct":
        from ..bench.cli import cmd_run_bench

        return cmd_run_bench(args, link)
    _refuse_bench_options(args)
    args.core = args.core or "casadi64"
    cfg = load_controller(args.config)
    scenario = load_scenario(args.scenario)
    check_scenario_fits(scenario, cfg, args.duration)
    warn_scenario(scenario, cfg, args.duration)
    if args.duration is not None:  # --duration cuts or extends the run as on the bench
        scenario = dataclasses.replace(scenario, duration_s=args.duration)
    law = build_paper_law(cfg)
    core = make_core(args.core, law)
    out = Path(args.out) if args.out else _default_out(scenario.name + ("-route" if args.supervisor else ""),
                                                       args.core)
    refuse_other_kind(out, "run")
    refuse_foreign_run_files(out)  # (files of a run's names that no run wrote: the user's, not replaced)
    # written aside, then moved in place of an earlier run's files (clear_run_files): Ctrl-C or an error
    # leaves the folder as it was, or none
    try:
        with staged_out(out, clear_run_files) as stage:
            extra: dict[str, Any] = {}
            routed = None
            if args.supervisor:
                result, extra, routed = _supervised_run(law, core, scenario, progress=not args.quiet)
            else:
                result = simulate(law, core, scenario, progress=not args.quiet)
            write_run_folder(result, stage, scenario, {"core": args.core, "link": link.link,
                                                       "config": cfg.source, "wall_s": round(result.wall_s, 3),
                                                       **extra},
                             plots=args.plots, routed=routed)
    except OSError as exc:  # a full disk shows when a buffered file is flushed, without a file name: name the folder
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), f"{out} (the run folder)") from exc
        raise
    m = result.metrics
    final = m["final_position_error_mm"]  # None when the last error was not finite (metrics.json has no NaN)
    routed = (f" supervisor: {extra['supervisor_routes']} route(s), {extra['supervisor_routed_steps']} steps routed"
              if args.supervisor else "")
    print(f"{scenario.name}: converged={m['converged']} t_converge_s={fmt_metric(m['t_converge_s'])} "
          f"final_position_error_mm={'None' if final is None else f'{final:.3f}'} collisions={m['collisions']} "
          f"min_clearance_mm={fmt_metric(m['min_clearance_mm'])} fault_steps={m.get('fault_steps')}{routed} -> {out}")
    return 0


#: the route supervisor's search generator seed in a single run (the suite seeds it per scene)
SUPERVISOR_SEED = 0


def _supervised_run(law: Law, core: Core, scenario: Scenario,
                    progress: bool) -> tuple[RunResult, dict[str, Any], np.ndarray]:
    """The run with the route supervisor beside the law (``--supervisor``: ``lce_route`` of the suite on
    this scenario, its settings the controller file's ``[supervisor]``); the run, its log's metrics, and
    per step whether the route's command was sent."""
    import numpy as np

    from ..compare.methods import retreats_for, rollout_core_for
    from ..plan.supervisor import log_metrics, routed_mask, simulate_supervised

    result, log = simulate_supervised(law, core, scenario, law.cfg.supervisor, np.random.default_rng(SUPERVISOR_SEED),
                                      retreats_for(law.cfg), rollout_core_for(law), progress=progress)
    return result, log_metrics(log), routed_mask(log, len(result.recorder.t), law.cfg.dt_s)


def _refuse_bench_options(args: argparse.Namespace) -> None:
    """On ``direct`` (the simulator: no bus, no emulators) the bench's options would be ignored: refuse them."""
    from ..bench.faults import load_profile

    faults = load_profile(args.faults)  # a bad profile is an error on any link
    where = ("--link direct" if args.link else
             f"link 'direct' (from $CAN_INTERFACE={os.environ.get('CAN_INTERFACE', '')})")
    use = "run on the bench (--link virtual, udp or socketcan) or leave it out"
    if faults.active:
        raise ConfigError("(command line)", "--faults", args.faults,
                          f"no fault profile with {where}: the simulator has no bus or serial links to inject "
                          f"faults into; {use}")
    if args.clock != "lockstep":
        raise ConfigError("(command line)", "--clock", args.clock,
                          f"lockstep with {where} (the simulator does not run on the wall clock); {use}")
    if args.processes:
        raise ConfigError("(command line)", "--processes", True, f"not with {where} (there are no emulators); {use}")
    if args.channel:
        raise ConfigError("(command line)", "--channel", args.channel, f"no channel with {where} (there is no bus); "
                          f"{use}")


#: Most training episodes ``calibrate`` takes (about an hour with the default search on 2 cores).
MAX_EPISODES = 1000
#: Most search rounds ``calibrate`` takes (each about 30 s with the default 6 episodes; a round that moves no
#: knob ends the search anyway, so more would only be a slip of the keyboard: --rounds 100000 showed 190 h)
MAX_ROUNDS = 100


def cmd_calibrate(args: argparse.Namespace) -> int:
    from ..calibrate import (calibrate, check_same_arm, check_writable, neuron_table, neuron_table_spliced,
                             write_neuron_table)

    for flag, value, low, what in (("--episodes", args.episodes, 1, "training episodes: 1 or more"),
                                   ("--rounds", args.rounds, 0, "search rounds: 0 (keep the start values) or more"),
                                   ("--seed", args.seed, 0, "a seed: 0 or more")):
        if value < low:
            raise ConfigError("(command line)", flag, value, what)
    if args.rounds > MAX_ROUNDS:
        raise ConfigError("(command line)", "--rounds", args.rounds,
                          f"at most {MAX_ROUNDS} search rounds (each about 30 s with 6 episodes; the search stops "
                          "by itself after a round that moves no knob)")
    if args.episodes > MAX_EPISODES:  # all are drawn before the search, with no progress: it looked hung
        raise ConfigError("(command line)", "--episodes", args.episodes,
                          f"at most {MAX_EPISODES:,} training episodes (the default 6 take about 1 min with --rounds 2)")
    if args.write is not None and not args.write.strip():  # e.g. --write "$OUT" with OUT unset: never a silent no-write
        raise ConfigError("(command line)", "--write", args.write, "the path of an existing controller TOML file")
    cfg = load_controller(args.config)
    if args.write is not None:  # before the work: a result with nowhere to go would be lost
        target = Path(args.write)
        if not target.exists():
            raise ConfigError(args.write, "(file)", "no such file",
                              "an existing controller TOML whose [neuron] table is replaced "
                              f"(copy one first, e.g. cp {args.config or default_controller_path()} {args.write})")
        neuron_table_spliced(target, cfg.neuron, "layout check")  # the same splice, dry: ConfigError if unsafe
        check_same_arm(cfg, load_controller(args.write),  # the result is for --config's arm: never another's
                       f"--config {args.config}" if args.config else "the shipped planar7.toml (no --config)")
        check_writable(target)
    from ..interrupts import check_interrupt, interrupts_raise

    with interrupts_raise():  # SIGTERM as Ctrl-C (at its default it killed the search: status 143, no line)
        params, knobs, cost = calibrate(cfg, episodes=args.episodes, seed=args.seed, rounds=args.rounds)
        check_interrupt()  # (one CasADi swallowed)
    if not math.isfinite(cost):  # nothing learned: never write such a table
        raise ConfigError(args.config or default_controller_path(), "[neuron]", f"mean cost {cost}",
                          "a finite training cost (every training episode failed: check the start values)")
    # the note is the command that redoes it: a path with a space or a quote is quoted as a shell needs it
    config_arg = f" --config {shlex.quote(args.config)}" if args.config else ""
    note = (f"lce-bench calibrate{config_arg} --episodes {args.episodes} --seed {args.seed} --rounds {args.rounds} "
            f"(mean cost {cost:.3f} s)").encode("utf-8", "replace").decode("utf-8")  # a non-UTF-8 path: still text
    if args.write is not None:
        try:
            write_neuron_table(Path(args.write), params, note)
        except ConfigError:
            print(neuron_table(params, note))  # the result is not lost
            raise
        except OSError as exc:  # e.g. the disk filled up or the file became read-only during the search
            print(neuron_table(params, note))
            raise ConfigError(args.write, "(file)", f"not written ({exc.strerror or exc})",
                              "a writable file: the table printed above is the result, paste it by hand") from None
        print(f"wrote the [neuron] table of {args.write}")
    else:
        print(neuron_table(params, note))
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    for name in list_scenarios():
        sc = load_shipped_scenario(name)  # never a file or folder of that name in the working directory
        tag = f" (variant of {sc.variant_of})" if sc.variant_of else ""
        print(f"{name:16s} {sc.paper:10s}{tag} {sc.description}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from ..compare.cli import run

    return run(args)


def build_parser() -> argparse.ArgumentParser:
    # (the module docstring showed its ``markup`` and named only run, calibrate and list)
    ap = argparse.ArgumentParser(prog="lce-bench", description=(
        "Closed-loop runs of a scenario (run), the paper's comparisons with the baselines (compare), "
        "parameter sweeps on the randomized suite (sweep), "
        "pre-learning of the neuron parameters (calibrate), the shipped scenarios (list) and the bench's "
        "emulators on their own (plant, vision). A mistake in an option's value or a file is one line and "
        "exit status 2 (argparse's own, such as an unknown option or --duration abc, print the usage "
        "first); Ctrl-C or SIGTERM is exit status 130. lce-bench COMMAND --help for each command."))
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario in closed loop and write a run folder")
    run.add_argument("scenario", help="scenario name (see `lce-bench list`) or a .toml path")
    run.add_argument("--link", default=None, help="bus link: " + ", ".join(LINKS)
                     + " (default $CAN_INTERFACE, else virtual)")
    run.add_argument("--core", default=None, choices=CORE_NAMES,
                     help="casadi64 (double), ref32 (numpy float32), c (the generated C), firmware (the "
                          "firmware application around it, raw frames and octets), f28335 (the same through the "
                          "F28335 board port on its register model); default: c on the bus links (casadi64 if c "
                          "is unavailable), casadi64 on direct")
    run.add_argument("--config", default=None, help="controller TOML (default: the shipped planar7.toml)")
    run.add_argument("--out", default=None,
                     help="run folder (default runs/SCENARIO-LINK-CORE-TIME, direct runs runs/SCENARIO-CORE-TIME); "
                          "an earlier run's files in it are replaced, other files are kept")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--supervisor", action="store_true",
                     help="--link direct: the route supervisor beside the law (the suite's lce_route: it rolls the "
                          "law forward on the obstacles' learned motion and sends a timed route where that is unsafe; "
                          "settings: the controller file's [supervisor]); its counts and events go to metrics.json")
    run.add_argument("--no-plots", dest="plots", action="store_false",
                     help="write no PNGs (metrics, states.csv, report.md and the bench's logs as usual): faster "
                          "batch runs, and runs inside tools/vcan-guest, where matplotlib takes minutes")
    bench_cli.add_run_options(run)
    run.set_defaults(func=cmd_run)
    cal = sub.add_parser("calibrate", help="pre-learning: produce the neuron parameter set")
    cal.add_argument("--config", default=None,
                     help="controller file (default: the shipped planar7.toml): its robot and limits are used, "
                          "and the search starts from its [neuron] alpha and initial weights k_p, k_i, k_d "
                          "(Table II's in both shipped files; the x axis takes the y axis's weights, "
                          "lce_ctrl/calibrate.py says why)")
    cal.add_argument("--episodes", type=int, default=6,
                     help=f"training episodes (random start and target, 10 s each; default 6, 1 .. {MAX_EPISODES:,})")
    cal.add_argument("--seed", type=int, default=2026, help="seed of the training episodes (default 2026, 0 or more)")
    cal.add_argument("--rounds", type=int, default=2,
                     help="coordinate-descent rounds over the grid (default 2, at most 100; it stops after a round "
                          "that moves no knob; 0 scores the search's fixed start values, "
                          "not the file's table, and --write would then replace the table with them); "
                          "the default search takes about 1 min (one core)")
    cal.add_argument("--write", default=None, help="replace the [neuron] table of this TOML file")
    cal.set_defaults(func=cmd_calibrate)
    cmp = sub.add_parser("compare", help="the paper's comparisons with the baselines (fig8-fig12, random, all)")
    from ..compare.cli import add_arguments

    add_arguments(cmp)
    cmp.set_defaults(func=cmd_compare)
    sw = sub.add_parser("sweep", help="the randomized suite once per combination of controller-file values "
                                      "(--set TABLE.KEY=V1,V2): one table of their rates")
    from ..compare import sweep_cli

    sweep_cli.add_arguments(sw)
    sw.set_defaults(func=sweep_cli.run)
    ls = sub.add_parser("list", help="list the shipped scenarios")
    ls.set_defaults(func=cmd_list)
    bench_cli.add_emulator_commands(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        refuse_unusable_path(getattr(args, "out", None), "--out", "a folder path")  # run and compare
        refuse_unusable_path(getattr(args, "results", None), "--results", "a file path for the results page")
        kernels.numpy_requested()  # a misspelt LCE_ROUTE_KERNELS is refused before the work, not in a worker
        status = int(args.func(args))
        sys.stdout.flush()  # inside the try: a closed pipe shows here, not at exit
        return status
    except BrokenPipeError:
        # the reader of stdout went away (``lce-bench list | head -1``): stop quietly, as a Unix tool
        # does (the bench's own links are datagram sockets and ptys, which never raise EPIPE)
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's last flush is quiet too
        except (OSError, ValueError):  # a stdout without a file descriptor (called in-process)
            pass
        return 141  # 128 + SIGPIPE, what the shell reports for a tool killed by it
    except (ConfigError, LinkError) as exc:
        print(f"lce-bench: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        from ..codegen import CodegenError
        from ..core.cbuild import CoreBuildError

        if not isinstance(exc, (CodegenError, CoreBuildError)):
            raise
        print(f"lce-bench: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemError) as exc:  # a SystemError only when it is an interrupt CasADi mangled
        if not isinstance(exc, KeyboardInterrupt) and not is_mangled_interrupt(exc):
            raise
        print("lce-bench: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the disk filled up, a file vanished or became unwritable during the work
        # (a run folder this command created is removed: run_bench's caller and staged_out see to it)
        where = f" {exc.filename}" if exc.filename else ""
        print(f"lce-bench: error: cannot read or write a file{where}: {exc.strerror or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
