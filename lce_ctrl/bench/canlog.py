"""candump ``-l`` format log (``(t) channel ID#DATA``), flushed line by line.

Readable by ``python -m cantools decode lce_ctrl/protocols/joint_feedback.dbc < can.log``
and by python-can's ``can.LogReader`` / ``CanutilsLogReader``.  Lines come from
:func:`lce_ctrl.protocols.can_feedback.candump_line`.  Timestamps are bench time: under
the lockstep clock the tick at which the controller read the frame (deterministic),
under the realtime clock the receive time since the run's epoch.
"""

from __future__ import annotations

from pathlib import Path

from ..protocols.can_feedback import candump_line


class CanLog:
    def __init__(self, path: Path, channel: str) -> None:
        self.path, self.channel = path, channel
        self._fh = open(path, "w", buffering=1)
        self.lines = 0

    def write(self, t: float, arbitration_id: int, data: bytes, *, extended: bool = False, remote: bool = False,
              error: bool = False, dlc: int = 0) -> None:
        """One frame; its type (extended, remote with its DLC, error) is kept, so the log replays the frame the bus carried."""
        self._fh.write(candump_line(t, self.channel, arbitration_id, data, extended=extended, remote=remote,
                                    error=error, dlc=dlc) + "\n")
        self.lines += 1

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()
