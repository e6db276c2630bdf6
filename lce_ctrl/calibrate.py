"""Pre-learning: the reproducible calibration that produces the shipped neuron parameters.

The paper (section IV-B) says Table II "came from online learning run before
the experiment". Read literally Table II diverges (eq 9 with errors in mm), so
we ship a calibrated set instead, produced by this procedure:

1. Start from the --config file's alpha and initial weights k_p, k_I, k_d
   (Table II's in both shipped files; its other [neuron] values are not used), with the "norm"
   input normalisation (each axis's inputs divided by their norm, floored at
   1 mm / 0.01 rad; docs/neuron.md), which makes Oja's rule stable for eta < 1.
   Both position axes take Table II's y-axis initial weights: its x-axis ones
   are 10-20 times smaller, so x would start learning later than y and the EE
   path would bow about 80 mm off the straight line (measured on fig8), which
   leads the arm around the wrong side of obstacles (fig11).
2. Draw training episodes from a fixed seed: a random start configuration and
   a random reachable static target (the FK of another random configuration)
   150-450 mm away (scaled by the arm's length against Table I's), no
   obstacles, 10 s each. The paper's scenarios are *not* in the training set.
3. Search by coordinate descent on a multiplicative grid: one learning rate
   (eta_p = eta_I = eta_d) for the position axes and one for the attitude axis,
   each capped for stability of Oja's rule, and beta / delta shared by the
   position axes and for the attitude axis.
4. Objective per episode: time to converge (4 mm / 0.02 rad, held; 10 s plus
   the final error in cm if never), plus 0.02 s per rad/s^2 of peak joint
   acceleration (smoothness), plus 10 s if the first step exceeds 0.01 mm
   (the paper's gentle start) or a step fails, plus 0.1 s for every step on
   the joint speed limit.

The law is built once with the neuron parameters as symbolic inputs, so each
candidate only costs its simulations. Deterministic: the same seed and
starting file give the same parameters.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import json
import os
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np
from tqdm import tqdm

from .config.controller import ControllerConfig, NeuronParams
from .config.errors import ConfigError
from .law.default import paper_modules
from .law.planners.neuron_pid import NeuronPIDPlanner
from .law.step import build_step
from .progress import redraw_interval
from .sim.geometry import joint_positions
from .sim.metrics import ATT_TOL_RAD, POS_TOL_MM

PARAM_NAMES = ("alpha", "beta", "delta", "eta_p", "eta_i", "eta_d", "k_p", "k_i", "k_d", "input_scale")
#: Input floor of the "norm" normalisation: 1 mm for position, 0.01 rad for attitude.
NORM_FLOOR = (1.0, 1.0, 0.01)
KNOBS = ("eta_pos", "eta_att", "beta_pos", "delta_pos", "beta_att", "delta_att")
GRID = (0.25, 0.5, 0.7, 1.4, 2.0, 4.0)


@dataclass(frozen=True)
class Episode:
    theta0: np.ndarray
    target: np.ndarray


#: Table I's link lengths: the episode distances below are for an arm of this reach.
TABLE1_LINKS_MM = (118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85)
#: Draws per requested episode before the search gives up (the paper's arm needs about 5).
MAX_DRAWS_PER_EPISODE = 10_000


def training_episodes(cfg: ControllerConfig, count: int, seed: int) -> list[Episode]:
    """Random start / reachable target pairs with position errors of 150-450 mm.

    The distances (and the 50 mm floor of the target's y) are for Table I's arm,
    615.85 mm long; another arm's are scaled by its length, so a short arm gets
    episodes too (the search would otherwise draw for ever). The paper's arm gets
    exactly the distances above.
    """
    rng = np.random.default_rng(seed)
    links = np.asarray(cfg.link_lengths_mm)
    scale = float(np.sum(links)) / float(np.sum(np.asarray(TABLE1_LINKS_MM)))
    d_lo, d_hi, y_min = 150.0 * scale, 450.0 * scale, 50.0 * scale
    out: list[Episode] = []
    for _ in range(MAX_DRAWS_PER_EPISODE * count):
        if len(out) == count:
            break
        th0 = np.radians(rng.uniform(-35, 35, cfg.n_joints))
        tht = np.radians(rng.uniform(-35, 35, cfg.n_joints))
        p0, pt = joint_positions(links, th0)[-1], joint_positions(links, tht)[-1]
        d = float(np.linalg.norm(pt - p0))
        att = float(np.sum(tht) - np.sum(th0))
        if d_lo <= d <= d_hi and abs(att) <= 1.0 and pt[1] > y_min:
            out.append(Episode(th0, np.array([pt[0], pt[1], float(np.sum(tht))])))
    if len(out) < count:
        raise ConfigError(cfg.source, "robot.link_lengths_mm", f"{len(out)} of {count} training episodes drawn "
                          f"in {MAX_DRAWS_PER_EPISODE * count} tries",
                          f"an arm whose start / target pairs (joints within +-35 deg) lie {d_lo:.0f}-{d_hi:.0f} mm "
                          f"apart with the target above y = {y_min:.0f} mm")
    return out


#: Oja's rule is stable for eta |x|^2 well below 1, where x is the whole input vector
#: (x1, x2, x3) of an axis (every weight's update is driven by v = w . x); the "norm"
#: normalisation keeps |x| <= 1, so every learning rate is capped at OJA_MARGIN.
OJA_MARGIN = 0.5


def oja_caps(cfg: ControllerConfig, scale: tuple[float, ...]) -> np.ndarray:
    """With the "norm" normalisation |x| <= 1, so the cap is OJA_MARGIN itself."""
    return np.full(3, OJA_MARGIN)


def apply_knobs(base: NeuronParams, knobs: dict[str, float], cfg: ControllerConfig) -> NeuronParams:
    """Shared values for the two position axes and for the attitude axis; learning rates capped."""
    cap = oja_caps(cfg, base.input_scale)
    eta = np.minimum(np.array([knobs["eta_pos"], knobs["eta_pos"], knobs["eta_att"]]), cap)
    t = lambda v: tuple(float(x) for x in v)  # noqa: E731
    return dataclasses.replace(
        base, eta_p=t(eta), eta_i=t(eta), eta_d=t(eta),
        beta=t([knobs["beta_pos"], knobs["beta_pos"], knobs["beta_att"]]),
        delta=t([knobs["delta_pos"], knobs["delta_pos"], knobs["delta_att"]]))


class EpisodeSimulator:
    """The law with symbolic neuron parameters, simulated on an ideal plant."""

    def __init__(self, cfg: ControllerConfig, normalisation: str = "norm") -> None:
        self.cfg = cfg
        syms = {n: ca.SX.sym(n, 3) for n in PARAM_NAMES}
        modules = paper_modules(cfg)
        neuron = dataclasses.replace(cfg.neuron, normalisation=normalisation)
        modules.planner = NeuronPIDPlanner(neuron, cfg.feedforward, symbolic=syms)
        self.law = build_step(cfg, modules, parameters=ca.vertcat(*syms.values()))
        self.f = self.law.function

    def cost(self, params: NeuronParams, ep: Episode, duration: float = 10.0) -> float:
        law, cfg = self.law, self.cfg
        pvec = np.concatenate([np.asarray(getattr(params, n), dtype=float) for n in PARAM_NAMES])
        u = np.zeros(law.inputs.size)
        u[law.inputs.slice("object_pose")] = ep.target
        x = np.zeros(law.state.size)
        theta = ep.theta0.copy()
        steps = int(round(duration / cfg.dt_s))
        ok_since: int | None = None
        prev_qd = np.zeros(cfg.n_joints)
        peak_acc = 0.0
        penalty = 0.0
        err = np.zeros(3)
        for p in range(steps):
            u[law.inputs.slice("theta_meas")] = theta
            out, x = self.f(u, x, pvec)
            out = np.asarray(out).ravel()
            x = np.asarray(x).ravel()
            err = out[law.outputs.slice("pose_error")]
            if p == 0 and math.hypot(*out[law.outputs.slice("dx")][:2]) >= 0.01:
                penalty += 10.0
            flags = int(out[law.outputs.slice("fault_flags")][0])
            if flags & ((1 << 0) | (1 << 1)):
                penalty += 10.0
                break
            if flags & (1 << 3):
                penalty += 0.1
            new_theta = out[law.outputs.slice("theta_cmd")]
            qd = (new_theta - theta) / cfg.dt_s
            if p > 0:
                peak_acc = max(peak_acc, float(np.max(np.abs(qd - prev_qd)) / cfg.dt_s))
            prev_qd, theta = qd, new_theta
            good = math.hypot(err[0], err[1]) < POS_TOL_MM and abs(err[2]) < ATT_TOL_RAD
            ok_since = (p if ok_since is None else ok_since) if good else None
        t_conv = duration + math.hypot(err[0], err[1]) / 10.0 if ok_since is None else ok_since * cfg.dt_s
        return t_conv + 0.02 * peak_acc + penalty


def calibrate(cfg: ControllerConfig, episodes: int = 6, seed: int = 2026, rounds: int = 2,
              start: dict[str, float] | None = None,
              log: Callable[[str], None] = print) -> tuple[NeuronParams, dict[str, float], float]:
    """Coordinate descent over the knobs; returns (parameters, knobs, mean cost)."""
    sim = EpisodeSimulator(cfg)
    eps = training_episodes(cfg, episodes, seed)
    n = cfg.neuron
    same = lambda v: (v[1], v[1], v[2])  # noqa: E731  (the y-axis values for both position axes)
    base = dataclasses.replace(n, input_scale=NORM_FLOOR, normalisation="norm",
                               k_p=same(n.k_p), k_i=same(n.k_i), k_d=same(n.k_d))
    knobs = dict(start or {"eta_pos": 0.3, "eta_att": 0.28, "beta_pos": 0.01, "delta_pos": 0.04,
                           "beta_att": 0.06, "delta_att": 0.5})

    def score(k: dict[str, float]) -> float:
        p = apply_knobs(base, k, cfg)
        return float(np.mean([sim.cost(p, e) for e in eps]))

    def shown(k: dict[str, float]) -> str:
        """The knobs as the table gets them: a learning rate the search took past the cap is logged capped."""
        eff = {name: (min(v, OJA_MARGIN) if name.startswith("eta_") else v) for name, v in k.items()}
        capped = [name for name in k if eff[name] != k[name]]
        return f"{eff}" + (f" ({', '.join(capped)} capped at {OJA_MARGIN:g}: Oja's rule)" if capped else "")

    best = score(knobs)
    log(f"start: mean cost {best:.3f} s  {shown(knobs)}")
    total = rounds * len(KNOBS) * len(GRID)
    with tqdm(total=total, desc="calibrate", unit="candidate", mininterval=redraw_interval()) as bar:
        for r in range(rounds):
            before = knobs
            for name in KNOBS:
                centre = knobs[name]
                for g in GRID:
                    trial = dict(knobs, **{name: centre * g})
                    c = score(trial)
                    if c < best - 1e-9:
                        best, knobs = c, trial
                    bar.update(1)
                bar.set_postfix(cost=f"{best:.3f}")
            log(f"round {r + 1}: mean cost {best:.3f} s  {shown(knobs)}")
            if knobs is before and r + 1 < rounds:
                # a round that moved no knob is repeated exactly by every later one (the same trials,
                # the same costs): stop, with the same result as the remaining rounds would give
                log(f"round {r + 1} moved no knob: the search has converged (rounds {r + 2} .. {rounds} "
                    "would repeat it)")
                break
    return apply_knobs(base, knobs, cfg), knobs, best


def neuron_table(params: NeuronParams, note: str) -> str:
    """The [neuron] TOML table text for ``params``."""
    def num(x: float) -> str:  # the shortest text that reads back as the same float (6 digits lost bits)
        x = float(x)
        return next((t for t in (f"{x:.{d}g}" for d in range(6, 18)) if float(t) == x), repr(x))

    def vec(v: tuple[float, ...]) -> str:
        return "[" + ", ".join(num(x) for x in v) + "]"

    lines = ["[neuron]                         # calibrated by `lce-bench calibrate` (docs/neuron.md)"]
    for n in PARAM_NAMES:
        lines.append(f"{n} = {vec(getattr(params, n))}")
    lines.append(f'normalisation = "{params.normalisation}"')
    lines.append(f"calibrated_by = {json.dumps(note, ensure_ascii=False)}")  # a JSON string is a TOML basic string
    return "\n".join(lines) + "\n"


def neuron_table_spliced(path: Path, params: NeuronParams, note: str) -> str:
    """The text of the TOML file at ``path`` with its [neuron] table replaced by ``params`` (or appended).

    The table header is found as a line of its own (``[neuron]`` in a comment
    does not count); the comment lines that head the next table stay with it.
    The result is parsed: every other table must read exactly as before,
    [neuron] as given, and the whole must be a valid controller file (not a
    scenario given by mistake), otherwise ConfigError says why (nothing is
    written here).
    """
    import re

    from .config.schema import parse_toml_text, read_toml

    file = str(path)
    before = read_toml(file)  # ConfigError if missing, a folder, not UTF-8 or not TOML
    with open(path, encoding="utf-8", newline="") as fh:  # TOML is UTF-8; keep the file's line endings
        text = fh.read()
    bom = "\ufeff" if text.startswith("\ufeff") else ""  # kept, as read_toml skips it
    text = text[len(bom):]
    nl = "\r\n" if "\r\n" in text else "\n"
    table = neuron_table(params, note).replace("\n", nl)
    head = re.search(r"(?m)^[ \t]*\[neuron\][^\n]*(\n|$)", text)
    if head is None:
        new = text.rstrip("\r\n") + (nl + nl if text.strip() else "") + table
    else:
        nxt = re.search(r"(?m)^[ \t]*\[", text[head.end():])
        end = head.end() + nxt.start() if nxt else len(text)
        lines = text[head.end():end].splitlines(keepends=True)
        k = len(lines)
        while k > 0 and (not lines[k - 1].strip() or lines[k - 1].lstrip().startswith("#")):
            k -= 1
        kept = "".join(lines[k:]).lstrip("\r\n")  # comments (and blank lines) heading the next table
        new = text[:head.start()] + table + (nl + kept if kept or nxt else "") + text[end:]
    after = parse_toml_text(new) or {}
    others_same = {k: v for k, v in after.items() if k != "neuron"} == {k: v for k, v in before.items() if k != "neuron"}
    if not after or not others_same or after.get("neuron") != (parse_toml_text(table) or {}).get("neuron"):
        raise ConfigError(file, "neuron", "a layout this writer cannot edit safely",
                          "a [neuron] table on a line of its own; the file is left as it is: run calibrate "
                          "without --write and paste the table it prints by hand")
    from .config.controller import parse_controller

    try:  # a scenario, a fault profile or a broken controller file must not get a [neuron] table
        parse_controller(after, file)
    except ConfigError as exc:
        raise ConfigError(file, exc.key, exc.found,
                          f"{exc.expected} (--write replaces the [neuron] table of a controller file; "
                          "this one is left as it is)") from None
    return bom + new


#: The ControllerConfig fields the calibration depends on (the arm, its limits and the [control] table), with
#: their TOML keys; angles are shown in degrees as the file gives them.
CALIBRATED_FOR = {"link_lengths_mm": "robot.link_lengths_mm", "joint_min_rad": "robot.joint_min_deg",
                  "joint_max_rad": "robot.joint_max_deg", "joint_speed_max_rad_s": "robot.joint_speed_max_deg_s",
                  "critical_points_per_link": "robot.critical_points_per_link", "dt_s": "control.dt_s",
                  "ee_speed_max_mm_s": "control.ee_speed_max_mm_s", "dls_lambda_mm2": "control.dls_lambda_mm2",
                  "point_dls_lambda_mm2": "control.point_dls_lambda_mm2",
                  "attitude_weight_mm_per_rad": "control.attitude_weight_mm_per_rad",
                  "max_obstacles": "control.max_obstacles", "feedforward": "control.feedforward",
                  "joint_limit_margin": "control.joint_limit_margin"}


def check_same_arm(cfg: ControllerConfig, target: ControllerConfig, config_desc: str) -> None:
    """ConfigError unless ``target`` (the --write file) has the arm and [control] table ``cfg`` is calibrated on.

    The search runs on ``cfg`` (``--config``, by default the shipped planar7.toml): writing its
    result into the file of another robot (``calibrate --write my_robot.toml`` without
    ``--config my_robot.toml``) gave that robot a table tuned for the other arm, without a word.
    ``config_desc`` names the calibrated file in the message (``--config FILE``, or the shipped default).
    """
    for name, key in CALIBRATED_FOR.items():
        mine, theirs = getattr(cfg, name), getattr(target, name)
        if mine == theirs:
            continue
        if name.endswith(("_rad", "_rad_s")):
            mine, theirs = ([round(math.degrees(v), 6) for v in x] for x in (mine, theirs))
        elif isinstance(mine, tuple):
            mine, theirs = list(mine), list(theirs)
        raise ConfigError(target.source, key, f"{theirs}, but the calibration runs on {config_desc}: {mine}",
                          f"the arm and [control] table of --config: the table would be tuned for another "
                          f"arm; calibrate with --config {target.source} (the search starts from its [neuron]), "
                          "or write into a copy of the --config file")


def check_writable(path: Path) -> None:
    """ConfigError unless the file at ``path`` can be written (checked before the search, so no result is lost)."""
    if not os.access(os.path.realpath(path), os.W_OK):
        raise ConfigError(str(path), "(file)", "a file this user cannot write",
                          "a writable controller file (or run calibrate without --write and paste the table)")


def write_neuron_table(path: Path, params: NeuronParams, note: str) -> None:
    """Replace the [neuron] table of the TOML file at ``path`` (see :func:`neuron_table_spliced`).

    The new text goes to a temporary file next to it, which then replaces it
    (``os.replace``): an interrupted or failed write leaves the old file whole.
    A symbolic link is followed (the link stays), and the mode is kept. Where
    the folder cannot take a temporary file, the file is rewritten in place.
    """
    text = neuron_table_spliced(path, params, note)
    real = Path(os.path.realpath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}.", suffix=".tmp")
    except OSError:
        with open(real, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        return
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        st = os.stat(real)
        os.chmod(tmp, stat.S_IMODE(st.st_mode))
        with contextlib.suppress(OSError):  # only root can give the copy back to the file's owner
            os.chown(tmp, st.st_uid, st.st_gid)
        os.replace(tmp, real)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
