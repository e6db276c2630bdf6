"""An emulator as its own process: open its links, run it, end with a status and its statistics.

``lce-bench plant`` and ``lce-bench vision`` differ in what they emulate and share
everything around it: the serial port is opened before the bus (the likelier
mistake is reported first, and a bus that fails to open closes the port again),
Ctrl-C or SIGTERM ends with one line and 130, a link that the other end closed or let time out ends with
one line and status 1 (not a traceback), and the statistics are written on every
way out, before the links are closed.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from ..interrupts import interrupts_held, interrupts_raise
from ..transports.can_bus import CanLink, open_bus
from ..transports.serial_link import ByteLink, LinkClosed, LinkTimeout


def shown_stats_path(stats_path: str) -> str:
    """The statistics file as the user will find it: one that ``lce-bench run`` put in its staging folder
    moves into the run folder at the end (the staging folder's path no longer exists by then)."""
    from ..cli.outdir import STAGE_PREFIX

    path = Path(stats_path)
    if path.parent.name.startswith(STAGE_PREFIX):
        return f"{path.name} in the run folder {path.parent.parent}"
    return stats_path


def serve_emulator(name: str, link: CanLink, port: ByteLink, stats_path: str | None,
                   body: Callable[[can.BusABC], int], stats: Callable[[], dict[str, Any] | None]) -> int:
    """Run ``body(bus)`` on a bus opened on ``link``; its status, 130 on Ctrl-C or SIGTERM, 1 on a lost link.

    ``port``: the emulator's serial link, already open (closed here on every way out).
    ``stats``: the statistics to write to ``stats_path`` at the end (None: the emulator
    was never made, nothing is written).
    """
    try:
        bus = open_bus(link)
    except BaseException:
        port.close()
        raise
    code = 0
    written = False
    try:
        # SIGTERM (``timeout``, a service manager, ``lce-bench run`` stopping a stuck emulator) ends it as
        # Ctrl-C does: its default action killed the process before the statistics were written
        with interrupts_raise():
            code = body(bus)
    except KeyboardInterrupt:
        code = 130
    except (LinkClosed, LinkTimeout) as exc:  # the other end went away: one line, not a traceback
        print(f"lce-bench {name}: stopped: {exc}", file=sys.stderr)
        code = 1
    finally:
        with interrupts_held():  # a second Ctrl-C / SIGTERM waits until the statistics are written
            try:
                data = stats() if stats_path else None
                if data is not None:
                    Path(stats_path).write_text(json.dumps(data, indent=2, sort_keys=True))  # type: ignore[arg-type]
                    written = True
            finally:
                bus.shutdown()
                port.close()
    if code == 130:  # (it ended with status 130 and nothing on the terminal: killed, or stopped?)
        print(f"lce-bench {name}: interrupted" + (f"; statistics written to {shown_stats_path(stats_path)}"
                                                  if written else ""), file=sys.stderr)
    return code
