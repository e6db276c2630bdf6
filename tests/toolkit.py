"""Loading a script of ``tools/`` as a module, so tests can call its functions."""

from __future__ import annotations

import importlib.util
import pathlib
import sys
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
