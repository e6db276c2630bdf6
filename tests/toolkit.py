"""Shared test helpers: a ``tools/`` script as a module, a program's C core built for a test."""

from __future__ import annotations

import importlib.util
import pathlib
import signal
import sys
from collections.abc import Callable
from types import ModuleType

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load_tool(name: str, module_name: str | None = None) -> ModuleType:
    """``tools/<name>.py`` loaded as the module ``module_name`` (default: ``name``).

    The module is registered in ``sys.modules`` while its file runs, because
    dataclasses look their own module up there.
    """
    spec = importlib.util.spec_from_file_location(module_name or name, ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None, f"tools/{name}.py not found"
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def assert_pool_worker_signals(worker_init: Callable[[], None]) -> None:
    """A tool's pool-worker start, run as under ``run_tool``'s block, leaves SIGTERM at its default
    (the pool's terminate() ends the worker, no traceback) and SIGINT ignored (Ctrl-C is the parent's)."""
    from lce_ctrl.interrupts import interrupts_raise

    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        with interrupts_raise():  # as under run_tool, when the pool forks its workers
            worker_init()
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])


def program_layouts(prog) -> dict:
    """One field per port of ``prog`` (a :class:`lce_ctrl.codegen.program.Program`): enough for a header."""
    def lay(n: int) -> list[dict]:
        return [{"name": "v", "offset": 0, "size": n, "unit": "1", "doc": "all"}]

    return {"inputs": lay(prog.in_sizes[0]), "state": lay(prog.in_sizes[1]), "outputs": lay(prog.out_sizes[0])}


def build_program_core(prog, digest: str):
    """``prog`` exported to C, compiled with the strict host flags and loaded (the test skips without a
    compiler; a compile error fails it).

    Returns ``(library, sources)``.
    """
    import casadi as ca
    import pytest

    from lce_ctrl.codegen.emit_c import emit_header, emit_source
    from lce_ctrl.codegen.generate import runtime_sources
    from lce_ctrl.core.cbuild import CoreBuildError, build_library, find_compiler
    from lce_ctrl.core.ctypes_core import BATCH_SHIM, BATCH_SHIM_NAME, load_library

    srcs = {"lce_core.c": emit_source(prog, digest, ca.__version__),
            "lce_core.h": emit_header(prog, program_layouts(prog), digest), BATCH_SHIM_NAME: BATCH_SHIM}
    srcs.update(runtime_sources())
    try:
        find_compiler()
    except CoreBuildError as exc:  # no compiler: skip; a build that fails is a failure
        pytest.skip(str(exc))
    path = build_library(srcs)
    sizes = {"inputs": prog.in_sizes[0], "state": prog.in_sizes[1], "outputs": prog.out_sizes[0],
             "work": prog.n_work}
    return load_library(path, {"sizes": sizes, "config_digest": digest}), srcs


def outputs_three_ways(prog, lib, u, x) -> tuple:
    """The outputs (port 0) of ``prog`` for the rows of ``u``, ``x``: from its C ``lib`` (one batch
    call), the float32 replay's batch and its single step, so a test can check all three."""
    import numpy as np

    from lce_ctrl.reference.replay32 import Replay32

    u, x = np.asarray(u, np.float32), np.asarray(x, np.float32)
    n = len(u)
    yc = np.empty((n, prog.out_sizes[0]), np.float32)
    xn = np.empty((n, prog.in_sizes[1]), np.float32)
    lib.lce_core_step_batch(n, u.ctypes.data, x.ctypes.data, yc.ctypes.data, xn.ctypes.data)
    rep = Replay32(prog)
    yb, _ = rep.batch(u, x)
    ys = np.array([rep.step(u[i], x[i])[0] for i in range(n)])
    return yc, yb, ys


#: the start posture of the probes' hand-made scenes (tests/test_feasibility_probe.py, test_planner_probe.py)
PROBE_THETA0 = (0.3, 0.2, 0.1, -0.2, 0.1, 0.2, 0.0)


def probe_scene(cfg, obstacles: tuple, duration: float):  # type: ignore[no-untyped-def]
    """A short hand-made scene for the planning probes: the object moves from the EE (at PROBE_THETA0)
    to a pose of the suite's ring and stops at 1 s."""
    import numpy as np

    from lce_ctrl.config.scenario import Scenario, Trajectory
    from lce_ctrl.sim.geometry import joint_positions

    goal = (260.0, 220.0, 0.9)
    start = joint_positions(np.asarray(cfg.link_lengths_mm), np.asarray(PROBE_THETA0))[-1]
    phi0 = float(sum(PROBE_THETA0))
    obj = Trajectory("waypoints", (float(start[0]), float(start[1]), phi0),
                     waypoints=((0.0, float(start[0]), float(start[1]), phi0), (1.0, *goal)))
    return Scenario(name="hand-made", source="test", paper="", description="", variant_of="", duration_s=duration,
                    theta0_rad=PROBE_THETA0, object=obj, obstacles=obstacles, arm_gains=None, object_stops_at_s=None,
                    tracking_bound_mm=None)
