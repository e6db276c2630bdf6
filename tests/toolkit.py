"""Loading a script of ``tools/`` as a module, so tests can call its functions."""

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
