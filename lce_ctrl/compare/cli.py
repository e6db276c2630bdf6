"""``lce-bench compare``: EXPERIMENT (fig8, fig9, fig9_onpath, fig10, fig11, fig12), ``random`` or ``all``."""

from __future__ import annotations

import argparse
import contextlib
import os
import stat
import sys
import tempfile
from pathlib import Path

from ..cli.outdir import (check_writable, default_run_folder, file_above, missing_above, prepare_out,
                          refuse_other_kind, remove_made, staged_out)
from ..config import ConfigError
from ..config.errors import did_you_mean
from ..interrupts import check_interrupt, interrupts_raise

#: The experiments of ``experiments.EXPERIMENTS`` (kept literal so the parser imports nothing heavy).
CHOICES = ("fig8", "fig9", "fig9_onpath", "fig10", "fig11", "fig12", "random", "all")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("experiment", help="one of " + ", ".join(CHOICES))
    p.add_argument("--out", default=None, help="output folder (default runs/compare-EXPERIMENT-TIME; "
                                                 "for 'all': runs/compare); an earlier compare run's files in "
                                                 "it are replaced, other files are kept")
    p.add_argument("--config", default=None, help="controller TOML (default: the shipped planar7.toml)")
    p.add_argument("--seeds", type=int, default=None, help="random, all: number of scenes (default 200)")
    p.add_argument("--seed", type=int, default=None, help="random, all: base seed (scene i uses rng([seed, i]); default 0)")
    p.add_argument("--workers", type=int, default=None, help="random, all: processes (default: all cores; at most 4 per core)")
    p.add_argument("--scene", type=int, default=None, help="random: run only scene I (every method, with "
                                                               "plots and failure pictures)")
    p.add_argument("--explain", default=None, help="random: methods whose failed scenes are classified and "
                                                   "drawn (failures-METHOD.md, failures-METHOD/*.png; "
                                                   "comma list, default lce, '' for none)")
    p.add_argument("--methods", default=None, help="random: the methods run (comma list of lce, lce_route, apf, "
                                                   "lrcm, cosine, none; default all six). Fewer methods take "
                                                   "less time: lce,apf is about a third of the suite's")
    p.add_argument("--results", default=None, help="all: also write this results page (e.g. docs/results.md)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


#: Most scenes ``random`` / ``all`` may be asked for (about a day on 2 cores): --seeds 10**10 built a list of
#: ten billion jobs (hundreds of GB) before the first scene and never started.
MAX_SEEDS = 100_000

#: Most ``--workers`` per core this process may run on: the scenes are CPU-bound, more processes only
#: cost memory.
WORKERS_PER_CORE = 4


#: options of the randomized suite, and the experiments they apply to
_SUITE_OPTIONS = {"--seeds": ("seeds", ("random", "all")), "--seed": ("seed", ("random", "all")),
                  "--workers": ("workers", ("random", "all")), "--scene": ("scene", ("random",)),
                  "--explain": ("explain", ("random",)), "--methods": ("methods", ("random",)),
                  "--results": ("results", ("all",))}


def _suite_keys(option: str, text: str) -> list[str]:
    """A comma list of the suite's method keys (``--methods``, ``--explain``), spaces allowed, each checked."""
    from .random_suite import DEFAULT_METHODS

    keys = [k.strip() for k in text.split(",") if k.strip()]  # ("lce, apf": ' apf' was refused)
    for k in keys:
        if k not in DEFAULT_METHODS:
            raise ConfigError("(command line)", option, k,
                              "a comma list of " + ", ".join(DEFAULT_METHODS) + did_you_mean(k, DEFAULT_METHODS))
    return keys


def _method_list(text: str | None) -> tuple[str, ...]:
    """``--methods lce,apf`` as the suite's method keys, in the suite's own order (its table's rows)."""
    from .random_suite import DEFAULT_METHODS

    if text is None:
        return DEFAULT_METHODS
    asked = _suite_keys("--methods", text)
    if not asked:
        raise ConfigError("(command line)", "--methods", text, "at least one of " + ", ".join(DEFAULT_METHODS))
    return tuple(k for k in DEFAULT_METHODS if k in asked)


def _explain_list(text: str, methods: tuple[str, ...]) -> tuple[str, ...]:
    """``--explain lce,apf`` as method keys: each a suite method that is run (``methods``)."""
    explain = tuple(_suite_keys("--explain", text))
    for k in explain:
        if k not in methods:
            raise ConfigError("(command line)", "--explain", k,
                              "one of the methods run (--methods " + ",".join(methods) + ")")
    return explain


def _check_options(args: argparse.Namespace) -> None:
    """Reject options the experiment would ignore and values out of range, then fill the defaults."""
    name = args.experiment
    if name not in CHOICES:
        raise ConfigError("(command line)", "experiment", name, "one of " + ", ".join(CHOICES) + did_you_mean(name, CHOICES))
    for option, (attr, where) in _SUITE_OPTIONS.items():
        if getattr(args, attr) is not None and name not in where:
            raise ConfigError("(command line)", option, getattr(args, attr),
                              f"only with {' or '.join(where)} (compare {name} does not use it)")
    if args.scene is not None:  # one scene, every method, pictures of every failure: nothing to choose
        for option, attr in (("--seeds", "seeds"), ("--workers", "workers"), ("--explain", "explain"),
                             ("--methods", "methods")):
            if getattr(args, attr) is not None:
                raise ConfigError("(command line)", option, getattr(args, attr),
                                  "not with --scene (it runs one scene with every method)")
    args.seeds = 200 if args.seeds is None else args.seeds
    args.seed = 0 if args.seed is None else args.seed
    args.methods = _method_list(args.methods)
    args.explain = ("lce" if "lce" in args.methods else "") if args.explain is None else args.explain
    _explain_list(args.explain, args.methods)  # refused here, before anything runs or any folder is made
    check_suite_numbers(args.seeds, args.seed, args.workers)


def check_suite_numbers(seeds: int, seed: int, workers: int | None) -> None:
    """``--seeds``, ``--seed`` and ``--workers`` of a randomized suite (``compare``, ``sweep``) in range."""
    if not 1 <= seeds <= MAX_SEEDS:
        raise ConfigError("(command line)", "--seeds", seeds,
                          f"a positive number of scenes, at most {MAX_SEEDS:,} (200 take about 4 min on 2 cores)")
    if seed < 0:
        raise ConfigError("(command line)", "--seed", seed, "a base seed, 0 or more")
    if workers is not None and workers < 1:
        raise ConfigError("(command line)", "--workers", workers, "at least 1 process")
    from .random_suite import usable_cores

    cores = usable_cores()
    if workers is not None and workers > WORKERS_PER_CORE * cores:
        # each worker is a process with its own CasADi law (about 90 MB): --workers 100000 started one per
        # scene, 200 of them (about 18 GB) on a 2-core machine, for no speed-up
        raise ConfigError("(command line)", "--workers", workers,
                          f"at most {WORKERS_PER_CORE * cores} processes ({WORKERS_PER_CORE} per core, {cores} "
                          f"core(s) here; more only cost memory, about 90 MB each); leave it out to use every core")


def _check_config(args: argparse.Namespace) -> None:
    """Load the controller file and check that every scenario the experiment runs fits it (one-line
    ConfigError, before any output folder is made)."""
    from ..config import load_controller, load_scenario
    from ..config.fit import check_scenario_fits
    from .experiments import EXPERIMENTS
    from .random_suite import check_config_fits
    from .run import tuning_notes

    cfg = load_controller(args.config)
    name = args.experiment
    for exp in (EXPERIMENTS.values() if name == "all" else [EXPERIMENTS[name]] if name in EXPERIMENTS else []):
        check_scenario_fits(load_scenario(exp.scenario), cfg)
        tuning_notes(cfg, exp)  # fig8's baselines must be tunable to the paper's first step on this robot
    if name in ("random", "all"):
        check_config_fits(cfg)


def _check_results(path: str) -> None:
    """The results page of ``all`` must be writable before the run, not after it.

    Checked by making it (and the folders above it) and removing what was made: a run refused
    next (a bad ``--out``) or interrupted left the new folders of ``--results new/dir/r.md``
    behind, empty. :func:`_write_page` makes them again at the end.
    """
    p = Path(path)
    if p.is_dir():
        raise ConfigError("(command line)", "--results", path, "a file for the results page (this path is a folder)")
    blocked = file_above(p)
    if blocked is not None:
        raise ConfigError("(command line)", "--results", path, f"a file that can be written ({blocked} is a file, "
                          "not a folder)")
    existed = p.exists()
    made_above = [d for d in p.absolute().parents if not d.exists()]  # innermost first
    try:
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            with open(p, "a"):
                pass
        except OSError as exc:
            raise ConfigError("(command line)", "--results", path,
                              f"a file that can be written ({exc.strerror or exc})") from None
    finally:
        if not existed:
            with contextlib.suppress(OSError):
                p.unlink()
        for d in made_above:
            with contextlib.suppress(OSError):
                d.rmdir()  # (only if empty)


def _write_page(path: Path, text: str) -> None:
    """Write the results page through a temporary file beside it and ``os.replace``.

    ``Path.write_text`` truncates first: a full disk at the end of a 5-minute
    ``compare all --results docs/results.md`` left the committed page empty or cut.
    The page keeps the earlier page's permissions (a new one gets the umask's).
    """
    path.parent.mkdir(parents=True, exist_ok=True)  # (_check_results made and removed it before the run)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        if path.exists():
            mode = stat.S_IMODE(path.stat().st_mode)
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _writable_out(path: Path) -> Path:
    """Make the folder of ``random`` / ``all`` and check that files can be made in it (ConfigError).

    Both write into it as they go and their tables only after the last scene: a folder that could
    not take them (read-only, immutable) ran the whole suite, then failed with exit 1 and the
    results lost. A folder made here that is refused is removed again.
    """
    existed, made_above = path.exists(), missing_above(path)
    prepare_out(path)
    try:
        check_writable(path)
    except ConfigError:
        if not existed:
            remove_made(path, made_above)
        raise
    return path


def _run_random_staged(args: argparse.Namespace, out: Path, explain: tuple[str, ...],
                       progress: bool) -> tuple[dict, bool]:
    return run_random_staged(out, seeds=args.seeds, seed=args.seed, config=args.config, workers=args.workers,
                             progress=progress, explain=explain, methods=args.methods)


def run_random_staged(out: Path, seeds: int, seed: int, config: str | None, workers: int | None,
                      progress: bool, explain: tuple[str, ...],
                      methods: tuple[str, ...] | None = None) -> tuple[dict, bool]:
    """Run the suite into a staging folder inside ``out``, then put its files in place of an earlier run's.

    ``run_random`` removed an earlier run's tables and pictures from ``out`` before the first scene:
    Ctrl-C before any scene finished, or a scene that raised, left the folder without the earlier
    (complete) results and with nothing in their place. Now the earlier files are replaced only by
    what this run wrote: an interrupted run's finished scenes (marked incomplete), or, when no scene
    finished and an earlier run's results are there, nothing (they stay; the second value is True).
    """
    import shutil

    from ..cli.outdir import locked_for_run, make_stage, move_into
    from ..interrupts import interrupts_held
    from .random_suite import DEFAULT_METHODS, run_random
    from .run import check_compare_replaceable, clear_compare_files

    with contextlib.ExitStack() as held:
        locked_for_run(out, held)  # (another run into it meanwhile: FolderBusy; a killed run's stage: kept as killed-run-*)
        check_compare_replaceable(out)  # (replaced only after the last scene: a file that cannot be is found now)
        stage = make_stage(out)
        held.callback(shutil.rmtree, stage, True)
        doc = run_random(seeds, seed=seed, out=stage, config=config, workers=workers, progress=progress,
                         explain=explain, methods=methods or DEFAULT_METHODS)
        kept = bool(doc["aborted"]) and not doc["scenes_done"] and (
            (out / "comparison.json").exists() or (out / "comparison.md").exists())
        if not kept:
            with interrupts_held():  # (a Ctrl-C now waits for the move: never half the old files, half the new)
                clear_compare_files(out)
                move_into(stage, out)
    return doc, kept


def _command_line(args: argparse.Namespace, out: Path) -> str:
    """``lce-bench compare all ...`` with the options that change the page (for its header)."""
    import shlex

    parts = ["lce-bench", "compare", "all", "--out", str(out)]
    if args.config:
        parts += ["--config", args.config]
    if args.seeds != 200:
        parts += ["--seeds", str(args.seeds)]
    if args.seed:
        parts += ["--seed", str(args.seed)]
    if args.results:
        parts += ["--results", args.results]
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    from .run import clear_compare_files

    _check_options(args)
    _check_config(args)
    if args.results:
        _check_results(args.results)
    name = args.experiment
    progress = not args.quiet
    if name == "all":
        from .results import run_all

        from .experiments import EXPERIMENTS

        out = Path(args.out or "runs/compare")
        for exp in EXPERIMENTS:  # as for compare NAME: a run's plots in OUT/NAME would be replaced by the overlays
            refuse_other_kind(out / exp, "compare")
        out = _writable_out(out)
        with interrupts_raise():  # a Ctrl-C that CasADi swallowed in an experiment stops the run (interrupts.py)
            page = run_all(out, config=args.config, seeds=args.seeds, seed=args.seed, workers=args.workers,
                           progress=progress, command=_command_line(args, out))
            check_interrupt()
        if args.results:
            try:
                _write_page(Path(args.results), page)
            except OSError as exc:  # e.g. a full disk: say where the work is and that the old page is whole
                print(f"lce-bench: error: {args.results}: not written ({exc.strerror or exc}); an earlier page there "
                      f"is unchanged, the experiments are in {out}", file=sys.stderr)
                return 1
        print(f"compare all -> {out}" + (f", {args.results}" if args.results else ""))
        return 0
    out = Path(args.out) if args.out else default_run_folder(f"compare-{name}")
    if name != "random" or args.scene is not None:  # (they draw errors.png and joints.png; the suite does not)
        refuse_other_kind(out, "compare")
    if name == "random" and args.scene is not None:
        from .replay import replay_scene

        if args.scene < 0:
            raise ConfigError("(command line)", "--scene", args.scene, "a scene index, 0 or more")
        out = Path(args.out) if args.out else default_run_folder(f"compare-random-scene{args.scene}")
        with staged_out(out, clear_compare_files) as stage:  # Ctrl-C leaves the folder as it was, or none
            doc = replay_scene(args.scene, seed=args.seed, out=stage, config=args.config, progress=progress)
        print(doc["markdown"].split("\n![")[0].rstrip())
        print(f"random scene {args.scene} -> {out}")
        return 0
    if name == "random":
        from .failures import tally_text
        from .methods import ALL
        explain = _explain_list(args.explain, args.methods)
        existed, made_above = out.exists(), missing_above(out)
        try:
            doc, kept = _run_random_staged(args, _writable_out(out), explain, progress)
        except KeyboardInterrupt:  # before the suite's own handler (its law, its pool): the folder made is empty
            if not existed:
                remove_made(out, made_above)
            raise
        if doc["aborted"] and not doc["scenes_done"] and not existed:  # (it would hold an empty table)
            remove_made(out, made_above)
            print(f"random: {doc['aborted']} ({doc['wall_s']:.1f} s); no scene finished: nothing written",
                  file=sys.stderr)
            return 130
        from .random_suite import _pct

        for s in doc["summary"].values():   # rates are None when no scene finished (Ctrl-C at once)
            print(f"{s['method']}: success {_pct(s['success_rate'])} collisions {_pct(s['collision_rate'])}")
        for k, f in doc["failures"].items():
            t = f["tally"]
            noun = "scene" if t["failed"] == 1 else "scenes"
            print(f"{ALL[k].label} failed {t['failed']} {noun}: {tally_text(t)} -> {out / f'failures-{k}.md'}")
        if doc["aborted"]:
            where = (f"no scene finished: the earlier results in {out} are left as they were" if kept else
                     f"the finished scenes are in {out}")
            print(f"random: {doc['aborted']} ({doc['wall_s']:.1f} s); {where}", file=sys.stderr)
            return 130
        print(f"random: {args.seeds} scenes in {doc['wall_s']:.1f} s -> {out}")
        return 0
    from ..sim.runner import fmt_metric
    from .run import run_experiment

    with staged_out(out, clear_compare_files) as stage:  # Ctrl-C leaves the folder as it was, or none
        doc = run_experiment(name, stage, config=args.config, progress=progress)
    for r in doc["rows"]:
        print(f"{r['method']}: converged={r['converged']} t_converge_s={fmt_metric(r['t_converge_s'])} "
              f"collisions={r['collisions']}")
    for c in doc["claims"]:
        print(f"[{c['verdict']}] {c['claim']}: {c['evidence']}")
    print(f"{name} -> {out}")
    return 0
