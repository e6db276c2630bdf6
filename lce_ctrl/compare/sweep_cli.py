"""``lce-bench sweep``: the randomized suite once per combination of controller-file values."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from ..cli.outdir import default_run_folder, locked_for_run
from ..config import ConfigError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="sets", action="append", required=True, metavar="TABLE.KEY=V1,V2",
                   help="a controller-file key and the values it takes (TOML values, comma list; repeat --set "
                        "for more keys: every combination is run), e.g. --set control.dls_lambda_mm2=100,400")
    p.add_argument("--config", default=None, help="the controller TOML the variants start from (default: the "
                                                  "shipped planar7.toml)")
    p.add_argument("--methods", default="lce", help="the suite's methods run per variant (comma list of lce, "
                                                    "lce_route, apf, lrcm, cosine, none; default lce: about 20 s "
                                                    "per 200 scenes on 2 cores)")
    p.add_argument("--seeds", type=int, default=200, help="scenes per variant (default 200)")
    p.add_argument("--seed", type=int, default=0, help="base seed of the scenes (default 0; every variant runs "
                                                       "the same scenes)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--out", default=None, help="a new or empty folder (default runs/sweep-TIME)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _empty_or_new(out: Path) -> None:
    """A sweep writes variant-NN folders and files: into a folder of other results they would mix."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        what = "a file" if not out.is_dir() else "a folder with files in it"
        raise ConfigError("(command line)", "--out", str(out), f"a new or empty folder for the sweep (this is {what}; "
                          "leave --out out for a new runs/sweep-TIME)")


def run(args: argparse.Namespace) -> int:
    from .cli import _method_list, _writable_out, check_suite_numbers
    from .random_suite import _pct
    from .sweep import assignments, build_variants, parse_set, run_sweep

    check_suite_numbers(args.seeds, args.seed, args.workers)
    methods = _method_list(args.methods)
    axes = [parse_set(s) for s in args.sets]
    route_only = [a.key for a in axes if a.key.startswith("supervisor.")]
    if route_only and "lce_route" not in methods:
        # every variant would run the same suite: only lce_route reads [supervisor]
        raise ConfigError("(command line)", "--methods", args.methods,
                          f"lce_route among the methods: {', '.join(route_only)} is read by lce_route only, so "
                          "without it every variant runs the same suite (add --methods lce,lce_route)")
    build_variants(args.config, assignments(axes))  # every variant checked before a folder is made
    out = Path(args.out) if args.out else default_run_folder("sweep")
    _empty_or_new(out)
    _writable_out(out)
    with contextlib.ExitStack() as held:
        locked_for_run(out, held)
        doc = run_sweep(axes, out, config=args.config, seeds=args.seeds, seed=args.seed, methods=methods,
                        workers=args.workers, progress=not args.quiet)
    for r in doc["variants"]:
        rates = ", ".join(f"{k} success {_pct(r['summary'][k]['success_rate'])} collisions "
                          f"{_pct(r['summary'][k]['collision_rate'])}" for k in methods)
        values = " ".join(f"{k}={v}" for k, v in r["values"].items())
        print(f"{r['name']}{' (base)' if r['is_base'] else ''} {values}: {rates}")
    if doc["aborted"]:
        print(f"sweep: {doc['aborted']}; the finished variants are in {out / 'sweep.md'}", file=sys.stderr)
        return 130
    print(f"sweep: {len(doc['variants'])} variants x {args.seeds} scenes in {doc['wall_s']:.1f} s -> {out / 'sweep.md'}")
    return 0
