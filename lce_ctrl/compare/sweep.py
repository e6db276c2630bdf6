"""Parameter sweeps on the randomized suite: ``lce-bench sweep --set TABLE.KEY=V1,V2 ...``.

Tuning a setting of the controller file means running the randomized suite once per value and
reading the rates side by side. A sweep does that for the Cartesian product of the ``--set``
values: each variant is the controller file with those keys replaced, written out as
``variant-NN.toml`` (the exact file its suite ran, ready to copy as the new controller), its
suite's tables and pictures in ``variant-NN/``, and one table for all of them (``sweep.md``,
``sweep.json``, ``sweep.png``) rewritten after every variant, so a sweep stopped by Ctrl-C keeps
the variants it finished.

Every variant is built and checked (the controller schema, the suite's fit) before the first
scene runs: a bad value in the last variant is one error at once, not after an hour.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import ConfigError
from ..config.controller import (ARM_AVOID_KEYS, CLEARANCE_KEYS, CONTROL_KEYS, EE_AVOID_KEYS, NEURON_KEYS,
                                 ROBOT_KEYS, ControllerConfig, default_controller_path, parse_controller)
from ..config.errors import did_you_mean
from ..config.schema import parse_toml_text, read_toml
from ..config.supervisor import SUPERVISOR_KEYS

#: the controller file's tables and their keys (what ``--set`` may name)
TABLES = {"robot": ROBOT_KEYS, "control": CONTROL_KEYS, "neuron": NEURON_KEYS, "ee_avoid": EE_AVOID_KEYS,
          "arm_avoid": ARM_AVOID_KEYS, "clearance": CLEARANCE_KEYS, "supervisor": SUPERVISOR_KEYS}

#: Most variants one sweep may have (the product of the ``--set`` values): at about 20 s per LCE suite of
#: 200 scenes on 2 cores, 64 variants are over 20 minutes of the law alone.
MAX_VARIANTS = 64

_VALUE_TEXT = ("a comma list of TOML values (numbers, true / false, \"strings\" or [lists]), "
               "e.g. control.dls_lambda_mm2=100,400")


@dataclass(frozen=True)
class Axis:
    """One ``--set``: the dotted key (``control.dls_lambda_mm2``) and the values it takes."""

    key: str
    values: tuple[Any, ...]

    @property
    def table(self) -> str:
        return self.key.split(".", 1)[0]

    @property
    def name(self) -> str:
        return self.key.split(".", 1)[1]


def _split_top_level(text: str) -> list[str]:
    """``100,[1, 2],"a,b"`` -> ``['100', '[1, 2]', '"a,b"']``: commas inside brackets or quotes do not split."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def _as_read(value: Any) -> Any:
    """``value`` with its numbers as floats (booleans kept), to tell which values a sweep gives twice."""
    if isinstance(value, list):
        return [_as_read(v) for v in value]
    if isinstance(value, dict):
        return {k: _as_read(v) for k, v in value.items()}
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else value


def parse_set(text: str) -> Axis:
    """``TABLE.KEY=V1,V2,...`` as an :class:`Axis`; ConfigError naming ``--set`` for anything else.

    The key must be one of the controller file's (a did-you-mean for a misspelt one); each value is
    read as TOML, so ``100``, ``1e2``, ``true`` and ``[38, 74, 38, 38]`` mean what they mean in the file.
    Whether a value is allowed for its key is the controller schema's to say (:func:`build_variants`).
    """
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("(command line)", "--set", text, "TABLE.KEY=V1,V2,... (e.g. control.dls_lambda_mm2=100,400)")
    table, dot, name = key.partition(".")
    if table not in TABLES:
        raise ConfigError("(command line)", "--set", key, "a key TABLE.KEY of the controller file, TABLE one of "
                          + ", ".join(TABLES) + did_you_mean(table, TABLES))
    if not dot or name not in TABLES[table]:
        keys = TABLES[table]
        raise ConfigError("(command line)", "--set", key, f"a key of [{table}]: one of " + ", ".join(keys)
                          + did_you_mean(name, keys))
    parsed = []
    for part in _split_top_level(values):
        # read inside brackets on one line: a comment ("1 # note", which TOML would read as 1) then hides
        # the closing bracket and is refused
        doc = parse_toml_text(f"v = [{part}]") if part else None
        if doc is None or set(doc) != {"v"} or len(doc["v"]) != 1:
            shown = f"{part[:40]!r}..." if len(part) > 40 else repr(part)
            raise ConfigError("(command line)", "--set", f"{key}={values}", _VALUE_TEXT + f" ({shown} is not one)")
        parsed.append(doc["v"][0])
    # 100 and 100.0 are one value of a float key (and 1 is not true), in a list too: compared as the
    # schema reads them
    same = [json.dumps(_as_read(v), sort_keys=True) for v in parsed]
    for i, w in enumerate(same):
        if same.count(w) > 1:
            raise ConfigError("(command line)", "--set", f"{key}={values}",
                              f"each value once ({json.dumps(parsed[i])} is given twice)")
    return Axis(key, tuple(parsed))


def assignments(axes: list[Axis]) -> list[dict[str, Any]]:
    """Every combination of the axes' values (the first axis varies slowest), as {key: value}."""
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        twice = next(k for k in keys if keys.count(k) > 1)
        raise ConfigError("(command line)", "--set", twice, "each key in one --set only (give all its values there)")
    n = 1
    for a in axes:
        n *= len(a.values)
    if n > MAX_VARIANTS:
        raise ConfigError("(command line)", "--set", " x ".join(str(len(a.values)) for a in axes) + f" = {n} variants",
                          f"at most {MAX_VARIANTS} variants in one sweep (each runs the whole suite)")
    return [dict(zip(keys, combo)) for combo in itertools.product(*(a.values for a in axes))]


def assignment_text(assign: dict[str, Any]) -> str:
    return " ".join(f"{k}={json.dumps(v)}" for k, v in assign.items())


def variant_data(base: dict[str, Any], assign: dict[str, Any]) -> dict[str, Any]:
    """The base file's TOML document with the assigned keys replaced (tables made where the file has none)."""
    data = copy.deepcopy(base)
    for key, value in assign.items():
        table, name = key.split(".", 1)
        data.setdefault(table, {})[name] = value
    return data


def build_variants(base_file: str | None, assigns: list[dict[str, Any]]) -> tuple[dict[str, Any], list[ControllerConfig]]:
    """The base file's document and every variant's checked config (ConfigError for the first bad one)."""
    from .random_suite import check_config_fits

    path = base_file if base_file is not None else default_controller_path()
    base = read_toml(path)
    parse_controller(base, path)  # the base file's own mistakes are named as its own
    cfgs = []
    for assign in assigns:
        label = f"(--set {assignment_text(assign)})"
        try:
            cfg = parse_controller(variant_data(base, assign), label)
        except ConfigError as exc:
            if (exc.key == "arm_avoid.gains" and "control.max_obstacles" in assign
                    and "arm_avoid.gains" not in assign):
                # the file's gains are one per slot of its own max_obstacles: a swept slot count breaks them
                raise ConfigError(label, exc.key, exc.found,
                                  f"{exc.expected}: the gains of {path} are one per obstacle slot of its own "
                                  "max_obstacles; leave arm_avoid.gains out of a copy of the file (each count then "
                                  "takes the default gains per slot), or sweep each count on its own with "
                                  "--set arm_avoid.gains=[...] of that length") from None
            raise
        check_config_fits(cfg)
        cfgs.append(cfg)
    return base, cfgs


def base_values(base: dict[str, Any], axes: list[Axis]) -> dict[str, Any]:
    """Each swept key's value in the base file, or its default when the file leaves it out."""
    cfg_defaults = {a.key: TABLES[a.table][a.name].default for a in axes}
    return {a.key: base.get(a.table, {}).get(a.name, cfg_defaults[a.key]) for a in axes}


# ---- running ----------------------------------------------------------------------------------


def _write_atomic(path: Path, text: str | bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    if isinstance(text, bytes):
        tmp.write_bytes(text)
    else:
        tmp.write_text(text)
    os.replace(tmp, path)


def run_sweep(axes: list[Axis], out: Path, config: str | None = None, seeds: int = 200, seed: int = 0,
              methods: tuple[str, ...] = ("lce",), workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Run the suite once per variant into ``out`` (an empty or new folder); the sweep's document.

    ``aborted`` in the document says when Ctrl-C or SIGTERM stopped it: the variants finished up to
    then are in the tables, an interrupted variant's finished scenes in its folder (marked incomplete).
    """
    import tomli_w

    from .random_suite import run_random

    assigns = assignments(axes)
    base, _ = build_variants(config, assigns)
    at_base = base_values(base, axes)
    doc: dict[str, Any] = {"config": config or "planar7.toml (shipped)", "seeds": seeds, "seed": seed,
                           "methods": list(methods), "axes": {a.key: list(a.values) for a in axes},
                           "base_values": at_base, "variants": [], "planned": len(assigns), "aborted": None}
    t0 = time.perf_counter()
    try:
        for i, assign in enumerate(assigns):
            name = f"variant-{i:02d}"
            _write_atomic(out / f"{name}.toml", f"# lce-bench sweep: {config or 'planar7.toml'} with "
                          f"{assignment_text(assign)}\n" + tomli_w.dumps(variant_data(base, assign)))
            if progress:
                print(f"sweep {i + 1}/{len(assigns)}: {assignment_text(assign)}", file=sys.stderr, flush=True)
            suite = run_random(seeds, seed=seed, out=out / name, config=str(out / f"{name}.toml"), methods=methods,
                               workers=workers, progress=progress)
            row = {"name": name, "values": assign, "is_base": assign == at_base, "wall_s": suite["wall_s"],
                   "scenes_done": suite["scenes_done"], "aborted": suite["aborted"], "summary": suite["summary"]}
            doc["variants"].append(row)
            if suite["aborted"]:
                doc["aborted"] = f"variant {i + 1} of {len(assigns)}: {suite['aborted']}"
            write_report(doc, out, time.perf_counter() - t0)
            if suite["aborted"]:
                break
    except KeyboardInterrupt:  # between two variants (the suite handles its own): keep what is done
        doc["aborted"] = f"interrupted after {len(doc['variants'])} of {len(assigns)} variants"
        write_report(doc, out, time.perf_counter() - t0)
    return doc


# ---- the report -------------------------------------------------------------------------------


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _cell(v: Any) -> str:
    return json.dumps(v) if not isinstance(v, str) else v


def markdown(doc: dict[str, Any]) -> str:
    from .methods import ALL

    keys = list(doc["axes"])
    lines = [f"# Parameter sweep: {doc['seeds']} scenes from seed {doc['seed']} per variant", "",
             f"Base file: {doc['config']}. Each row is that file with the values shown (`variant-NN.toml`, the "
             "file its suite ran; its tables and suite picture in `variant-NN/`). Success = converged (held "
             "to the end) and no collision, as in `lce-bench compare random`. The base file's own values are "
             "marked (base); the best success of each method is in bold.", ""]
    if doc.get("aborted"):
        lines += [f"**Incomplete: {doc['aborted']}.** {len(doc['variants'])} of {doc['planned']} variants are in the "
                  "table (a row marked incomplete is over the scenes that finished).", ""]
    head = ["variant", *keys]
    for k in doc["methods"]:
        label = ALL[k].label
        head += [f"{label} success", f"{label} collisions", f"{label} converged", f"{label} median t (s)",
                 f"{label} median clearance (mm)"]
    head.append("wall (s)")
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    best = {k: max((r["summary"][k]["success_rate"] or 0.0 for r in doc["variants"]), default=None)
            for k in doc["methods"]}
    for r in doc["variants"]:
        name = r["name"] + (" (base)" if r["is_base"] else "") + (" (incomplete)" if r["aborted"] else "")
        cells = [name, *(_cell(r["values"][k]) for k in keys)]
        for k in doc["methods"]:
            s = r["summary"][k]
            ok = _pct(s["success_rate"])
            cells += [f"**{ok}**" if s["success_rate"] is not None and s["success_rate"] == best[k] else ok,
                      _pct(s["collision_rate"]), _pct(s["converged_rate"]), _num(s["median_t_converge_s"]),
                      _num(s["median_min_clearance_mm"])]
        cells.append(f"{r['wall_s']:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Wall time {doc.get('wall_s', 0.0):.1f} s.", ""]
    return "\n".join(lines)


def plot(doc: dict[str, Any], path: Path) -> None:
    """Success and collision rate of each variant, one group of bars per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .methods import ALL

    rows = doc["variants"]
    labels = ["\n".join([f"{k.split('.', 1)[1]}={_cell(v)}" for k, v in r["values"].items()]
                        + (["(base)"] if r["is_base"] else [])) for r in rows]
    n_lines = max(label.count("\n") + 1 for label in labels)
    methods = doc["methods"]
    x = np.arange(len(rows))
    width = 0.8 / max(1, len(methods))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.7 * len(rows) + 1.5), 3.6 + 0.18 * n_lines))
    for j, k in enumerate(methods):
        ok = [100 * (r["summary"][k]["success_rate"] or 0.0) for r in rows]
        hit = [100 * (r["summary"][k]["collision_rate"] or 0.0) for r in rows]
        at = x + j * width
        ax.bar(at, ok, width * 0.9, label=f"{ALL[k].label} success", color=f"C{2 * j}")
        ax.bar(at, hit, width * 0.4, label=f"{ALL[k].label} collisions", color=f"C{2 * j + 1}")
        for xi, v in zip(at, ok):
            ax.annotate(f"{v:.1f}", (xi, v), ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x + width * (len(methods) - 1) / 2)
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_ylabel("% of scenes")
    ax.set_ylim(0, 100)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=2 * len(methods), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.suptitle(f"sweep: {doc['seeds']} scenes from seed {doc['seed']} per variant", fontsize=9)
    fig.subplots_adjust(left=0.09, right=0.99, top=0.84, bottom=0.08 + 0.04 * n_lines)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(doc: dict[str, Any], out: Path, wall_s: float) -> None:
    """sweep.json, sweep.md and sweep.png, each replaced whole (a sweep stopped meanwhile keeps the last)."""
    doc["wall_s"] = wall_s
    _write_atomic(out / "sweep.json", json.dumps(doc, indent=1) + "\n")
    if doc["variants"]:
        tmp = out / ".sweep.png.tmp.png"
        plot(doc, tmp)
        os.replace(tmp, out / "sweep.png")
    _write_atomic(out / "sweep.md", markdown(doc) + ("\n![sweep.png](sweep.png)\n" if doc["variants"] else ""))
