"""The bench's run folder: the simulator's folder plus the bus, parser and timing records.

Files (on top of ``sim.runner.write_run_folder``'s metrics.json, states.csv,
errors.png, path.png, joints.png, report.md):

* ``can.log`` -- every JointState frame the controller received, candump ``-l`` format;
* ``rs485_tx.bin`` / ``rs485_rx.bin`` -- the controller's RS485 bytes out (Modbus
  requests, with any injected noise) and in (echoes); ``sci_rx.bin`` -- vision bytes in;
* ``bench.csv`` -- per tick: hold, watchdog flags, data ages, counts, compute time;
* ``bench.png`` -- hold / watchdog flags and data ages over time;
* ``metrics.json`` gains ``aborted`` (null or the reason) and ``bench``: link, clock,
  core, fault profile, injected faults, parser statistics, bus statistics, emulator
  statistics, serial link counters (``serial_links`` for the controller's ends, the
  emulators' ``rs485_link`` / ``sci_link``: bytes written, read, dropped), loop timing.  It is written first, and atomically (temporary file and
  rename), so it is whole even if the rest of the folder is not.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..config.scenario import Scenario
from ..sim.metrics import compute_metrics
from ..sim.runner import RunResult, tracking_metrics, write_run_folder
from ..sim.summary import count_text
from .clock import LoopTiming
from .faults import emulator_injected_keys
from .harness import BENCH_COLUMNS, Harness
from .watchdog import FLAG_BITS


def _injected(harness: Harness, emu: dict[str, Any], processes: bool = False) -> dict[str, int | None]:
    """The faults injected in the run: the harness's (RS485) and each emulator's.

    An emulator process that died before writing its statistics leaves its counters unknown
    (None): they were left out, so a run killed under ``can_mixed`` showed no CAN row at all, as if
    none had been injected.
    """
    out: dict[str, int | None] = dict(harness.injected())
    for part in emu.values():
        for k, v in part.get("injected", {}).items():
            out[k] = (out.get(k) or 0) + v
    if processes:
        for name in ("plant", "vision"):
            if name not in emu:
                out.update({k: None for k in emulator_injected_keys(name)})
    return out


def _count_cell(key: str, value: int | None) -> str:
    """A count of the injected-fault table; unknown when its emulator wrote no statistics."""
    if value is not None:
        return str(value)
    return f"unknown (the {'plant' if key.startswith(('can_', 'feedback_')) else 'vision'} emulator wrote no statistics)"


def write_bench_folder(out: Path, harness: Harness, scenario: Scenario, info: dict[str, Any],
                       emu: dict[str, Any], timing: LoopTiming, aborted: str | None,
                       plots: bool = True) -> dict[str, Any]:
    rec = harness.rec
    dt = harness.dt
    timing_summary = timing.summary()
    timing_summary["clock"] = info["clock"]
    flat = {"link": info["link"], "clock": info["clock"], "core": info["core"], "faults": info["faults"],
            "config": info["config"], "wall_s": round(info["loop_wall_s"], 3),
            "aborted": aborted, "hold_steps": harness.holds}
    if info["clock"] == "realtime":
        flat.update({"jitter_ms_p50": timing_summary.get("jitter_ms_p50"),
                     "jitter_ms_p99": timing_summary.get("jitter_ms_p99"),
                     "deadline_misses": timing_summary.get("deadline_misses")})
    else:
        flat["realtime_factor"] = round(info["bench_time_s"] / max(info["loop_wall_s"], 1e-9), 2)
    sim_metrics: dict[str, Any] = {}
    if rec.t:
        sim_metrics = compute_metrics(rec, scenario.name, dt)
        sim_metrics.update(tracking_metrics(rec, scenario))
        metrics = {**sim_metrics, **flat}
    else:
        metrics = {"scenario": scenario.name, "steps": 0, **flat}
    bench = {
        **info,
        "injected_faults": _injected(harness, emu, bool(info.get("processes"))),
        "parser_stats": harness.parser_stats(),
        # foreign frames are told apart by the emulator's frame totals, which only the lockstep clock
        # exchanges: under realtime the count is not known (null), not 0
        "bus_stats": {**harness.bus_stats, **({"rx_foreign_frames": None} if info["clock"] == "realtime" else {})},
        "emulators": emu,
        "loop_timing": timing_summary,
        "watchdog": {"hold_steps": harness.holds, "steps_before_first_feedback": harness.no_feedback_ticks,
                     "flag_steps": _flag_counts(harness)},
        "can_log_lines": harness.canlog.lines,
    }
    metrics["aborted"] = aborted
    metrics["bench"] = bench
    # metrics.json first (the run's result, small) and atomically: a run stopped while the
    # rest is written (plots take most of the time) still leaves a whole metrics.json
    text = json.dumps(metrics, indent=2, sort_keys=True, default=str) + "\n"
    write_atomic(out / "metrics.json", text)
    metrics = json.loads(text)
    if rec.t:
        write_run_folder(RunResult(rec, sim_metrics, info["loop_wall_s"]), out, scenario, flat, metrics_json=False,
                         plots=plots)
    else:
        rec.write_csv(out / "states.csv")
        (out / "report.md").write_text(f"# Run: {scenario.name}\n\n{no_step_text(harness.no_feedback_ticks)}\n")
    with open(out / "bench.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(BENCH_COLUMNS)
        for row in harness.rows:
            w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in row])
    drawn = []
    if plots and harness.rows:
        _plot_bench(harness, out / "bench.png", scenario.name)
        drawn.append("bench.png")
    if plots and info["clock"] == "realtime" and timing.starts:
        _plot_timing(timing, out / "timing.png")
        drawn.append("timing.png")
    _append_report(out / "report.md", metrics, bench, drawn)
    return metrics


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file next to ``path``, then rename it over ``path``."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _serial_links(bench: dict[str, Any]) -> dict[str, dict[str, int]]:
    """Every serial link end of the run with its counters: the controller's and the emulators'."""
    out = {f"controller {k}": v for k, v in bench.get("serial_links", {}).items()}
    for name, key in (("plant", "rs485_link"), ("vision", "sci_link")):
        st = bench.get("emulators", {}).get(name, {}).get(key)
        if st is not None:
            out[f"{name} {key.split('_')[0]}"] = st
    return out


def _flag_counts(h: Harness) -> dict[str, int]:
    """Ticks with each flag bit set, over every tick of bench.csv: the ticks before the first feedback too
    (held, no law step), so ``hold`` here is ``hold_steps`` + ``steps_before_first_feedback``."""
    flags = np.array([r[2] for r in h.rows], dtype=int) if h.rows else np.zeros(0, dtype=int)
    return {name: int(np.sum((flags >> bit) & 1)) for name, bit in FLAG_BITS.items()}


def bench_series(rows: list[tuple]) -> dict[str, np.ndarray]:
    """``bench.csv``'s columns by name (an empty cell, a value not known yet, is NaN)."""
    return {name: np.array([np.nan if r[i] == "" else r[i] for r in rows], dtype=float)
            for i, name in enumerate(BENCH_COLUMNS)}


def hold_spans(t: np.ndarray, hold: np.ndarray, period_s: float | None = None) -> list[tuple[float, float]]:
    """The time intervals [start, end) during which the watchdogs held the arm (a tick's hold
    lasts until the next tick; the last one for one median tick, or ``period_s`` in a run of one
    tick, whose hold would otherwise be a span of no width)."""
    if len(t) == 0:
        return []
    dt = float(np.median(np.diff(t))) if len(t) > 1 else float(period_s or 0.0)
    ends = np.append(t[1:], t[-1] + dt)
    spans: list[tuple[float, float]] = []
    for ti, te, hi in zip(t, ends, hold):
        if not hi:
            continue
        if spans and spans[-1][1] == ti:
            spans[-1] = (spans[-1][0], float(te))
        else:
            spans.append((float(ti), float(te)))
    return spans


def no_step_text(n_waiting: int) -> str:
    """Why a bench run recorded no step: report.md's sentence and the command's warning.

    A run whose drives never reported (a fault profile dropping every CAN frame, a plant that
    sends nothing) said only "No step was recorded." and exited 0; the cause was one number deep in
    metrics.json (``steps_before_first_feedback``).
    """
    if not n_waiting:
        return "No step was recorded."
    return (f"No step was recorded: no joint feedback arrived in the run's {count_text(n_waiting, 'tick')}, so "
            "the controller never ran its law (it waits for every joint's first CAN feedback frame; see "
            "metrics.json bench.injected_faults and bench.parser_stats.can_feedback).")


def bench_title(title: str, n_hold: int, n_waiting: int = 0) -> str:
    """bench.png's title: the hold steps it shades, or that there were none (not "0 hold steps, shaded").

    ``n_hold`` counts as metrics.json's ``hold_steps`` does (steps the law ran held); the steps
    before the drives first reported (``steps_before_first_feedback``: held, no law step) are
    shaded too and named apart, so the title and the run's summary give the same count.
    """
    parts = [count_text(n_hold, "hold step")] if n_hold else []
    if n_waiting:
        parts.append(f"{n_waiting} before the first feedback")
    return f"{title}: watchdogs ({' + '.join(parts) + ', shaded' if parts else 'no hold step'})"


def _plot_bench(h: Harness, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    col = bench_series(h.rows)
    t, hold = col["t_s"], col["hold"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True, height_ratios=(3, 1))
    a1.plot(t, col["feedback_min_age_ms"], label="feedback, newest joint")
    a1.plot(t, col["feedback_max_age_ms"], label="feedback, oldest joint")
    a1.plot(t, col["vision_age_ms"], label="vision")
    # the ages at which the watchdogs step in, so a reader sees how close the link came
    wd = h.watchdog
    a1.axhline(wd.feedback_outage_s * 1e3, color="C0", ls=":", lw=1, label="feedback outage (all joints)")
    a1.axhline(wd.feedback_timeout_s * 1e3, color="C1", ls="--", lw=1, label="feedback timeout (any joint)")
    if wd.vision_timeout_s != wd.feedback_timeout_s:
        a1.axhline(wd.vision_timeout_s * 1e3, color="C2", ls="--", lw=1, label="vision timeout")
    else:
        a1.lines[-1].set_label("feedback / vision timeout")
    for a in (a1, a2):
        for t0, t1 in hold_spans(t, hold, h.dt):
            a.axvspan(t0, t1, color="C3", alpha=0.15, lw=0)
    a1.set_ylabel("data age (ms)")
    a1.legend(fontsize=7, loc="upper right")
    a1.set_title(bench_title(title, h.holds, h.no_feedback_ticks))
    a2.step(t, hold, where="post", color="C3", label="hold")
    a2.set_ylim(-0.15, 1.15)
    a2.set_yticks([0, 1], ["run", "hold"])
    a2.set_xlabel("time (s)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_timing(timing: LoopTiming, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    late = np.asarray(timing.late) * 1e3
    fig, ax = plt.subplots(figsize=(6, 3.5))
    # ticks all as late, up to rounding (k dT + x - k dT): numpy cannot cut a range of a few ULP into
    # 60 bins ("Too many bins for data range") and the run folder was left without report.md
    ax.hist(late, bins=60 if np.ptp(late) > 1e-6 else 1)
    ax.set_xlabel("tick start after deadline (ms)")
    ax.set_ylabel("ticks")
    ax.set_title(f"loop jitter: p50 {np.percentile(late, 50):.3f} ms, p99 {np.percentile(late, 99):.3f} ms")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _append_report(path: Path, metrics: dict[str, Any], bench: dict[str, Any], plots: list[str]) -> None:
    lines = ["", "## Bench", ""]
    if metrics.get("aborted"):
        lines += [f"**Aborted:** {metrics['aborted']}", ""]
    lines += [f"link `{bench['link']}` (channel `{bench['channel']}`), clock `{bench['clock']}`, core "
              f"`{bench['core']}`, faults `{bench['faults']}`, emulators in "
              f"{'separate processes' if bench['processes'] else 'this process'}.", ""]
    if bench.get("core_note"):
        lines += [f"Note: {bench['core_note']}.", ""]
    lines += ["| injected fault | count |", "|---|---|"]
    lines += [f"| {k} | {_count_cell(k, v)} |" for k, v in sorted(bench["injected_faults"].items())]
    lines += ["", "| parser | counter | value |", "|---|---|---|"]
    for p, st in bench["parser_stats"].items():
        lines += [f"| {p} | {k} | {v} |" for k, v in st.items() if v]
    links = _serial_links(bench)
    if any(st["tx_overflow"] for st in links.values()):
        lines += ["", "| serial link end | bytes written | bytes dropped (the reader stopped) |", "|---|---|---|"]
        lines += [f"| {name} | {st['tx_bytes']} | {st['tx_overflow']} |" for name, st in links.items()]
    lt = bench["loop_timing"]
    lines += ["", "| loop timing | value |", "|---|---|"]
    lines += [f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in lt.items()]
    lines += ["", "Files: `can.log` (candump; `python -m cantools decode lce_ctrl/protocols/joint_feedback.dbc "
              "< can.log`), `rs485_tx.bin`, `rs485_rx.bin`, `sci_rx.bin`, `bench.csv`.", ""]
    lines += [f"![{p}]({p})" for p in plots]
    with open(path, "a") as fh:
        fh.write("\n".join(lines) + "\n")
