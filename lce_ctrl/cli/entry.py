"""The console scripts' entry points (``lce-bench``, ``lce-codegen``).

Each imports its command's module inside the function, where a Ctrl-C is caught: the
commands' own handlers exist only once their modules are loaded (numpy, CasADi, matplotlib:
about 0.7 s), and a Ctrl-C in that time printed a traceback ending in numpy's ``__init__``.
"""

from __future__ import annotations

import sys

#: 128 + SIGINT, what every command returns after Ctrl-C
INTERRUPTED_STATUS = 130


def _interrupted(name: str) -> int:
    print(f"{name}: interrupted", file=sys.stderr)
    return INTERRUPTED_STATUS


def bench() -> int:
    """``lce-bench``: :func:`lce_ctrl.cli.bench.main`."""
    try:
        from .bench import main
    except KeyboardInterrupt:
        return _interrupted("lce-bench")
    return main()


def codegen() -> int:
    """``lce-codegen``: :func:`lce_ctrl.cli.codegen.main`."""
    try:
        from .codegen import main
    except KeyboardInterrupt:
        return _interrupted("lce-codegen")
    return main()
