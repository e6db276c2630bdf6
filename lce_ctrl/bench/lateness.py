"""How late an emulator process put its data out on the wall clock, against when it was due.

The emulators stand in for hardware that is never late: the drives sample 2 ms before each
tick and their JointState frames are on the bus before it; the camera's packet is written
2 ms before it. Run as separate processes on the wall clock (``--clock realtime`` with
``udp`` or ``socketcan``) they are ordinary processes, and on a busy host they can be woken
late. A frame due before a tick that goes out after it reaches the controller one period
late, and the controller cannot tell: the frame is new to it, so it is not flagged as stale.
Measured on a shared 2-core host (fig8, udp, realtime, emulators at normal priority): the
plant's frames went out 4-17 ms late, every tick ran on one-period-old feedback, and the arm
reached its target in 1.6-2.1 s instead of lockstep's 1.3 s.

So the emulator processes ask for the same real-time policy as the controller loop (one
priority above it: the hardware they model preempts the controller, as it would), and they
count here how late they were, so that a run whose emulation was not faithful says so
(``emulators.*.send_lateness`` in metrics.json, and a warning line). Lockstep runs and
in-process emulators (``virtual``) are never late and do not count.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: the emulator processes' SCHED_FIFO priority: above the controller loop's (``clock.FIFO_PRIORITY``)
EMULATOR_FIFO_PRIORITY = 11
#: realtime with emulator processes: how long after its deadline a tick that found no feedback
#: waits for late frames (:meth:`.Harness.wait_late_feedback`); well inside the 20 ms period
LATE_FEEDBACK_GRACE_S = 0.005
#: the share of an emulator's items that may miss their tick before a run warns (all are in metrics.json)
WARN_SHARE = 0.01
_EPS = 1e-9


class SendLateness:
    """Lateness of each item an emulator sent (s after its due time), and how many missed their tick.

    ``tick_s``: the controller's period; an item due at ``t_due`` is for the first tick at or
    after it (the drives' frames and the camera's packets are all due before their tick).
    ``grace_s``: how long after the tick the controller still takes it (the plant's frames:
    :data:`LATE_FEEDBACK_GRACE_S`; the camera's packets: 0, nothing waits for them). An item
    later than that was missed by its tick: the tick used the one before.
    """

    def __init__(self, tick_s: float, grace_s: float = 0.0) -> None:
        self.tick_s, self.grace_s = tick_s, grace_s
        self._late: list[float] = []
        self.missed_tick = 0

    def add(self, t_due: float, t_sent: float) -> None:
        """One item due at bench time ``t_due``, put out at (wall-clock) bench time ``t_sent``."""
        self._late.append(max(t_sent - t_due, 0.0))
        tick = math.ceil(t_due / self.tick_s - _EPS) * self.tick_s
        if t_sent > tick + self.grace_s + _EPS:
            self.missed_tick += 1

    def stats(self) -> dict[str, Any]:
        """``items``, ``missed_tick`` (put out after their tick and its grace), ``late_ms_p50`` / ``p99`` / ``max``."""
        out: dict[str, Any] = {"items": len(self._late), "missed_tick": self.missed_tick,
                               "grace_ms": 1e3 * self.grace_s}
        if not self._late:
            return {**out, "late_ms_p50": None, "late_ms_p99": None, "late_ms_max": None}
        ms = 1e3 * np.asarray(self._late)
        return {**out, "late_ms_p50": float(np.percentile(ms, 50)), "late_ms_p99": float(np.percentile(ms, 99)),
                "late_ms_max": float(ms.max())}


def timing_stats(lateness: SendLateness | None, scheduler: str | None) -> dict[str, Any]:
    """An emulator's ``send_lateness`` and ``scheduler`` statistics: none where it was not timed
    (lockstep, or driven in-process by the loop)."""
    return {} if lateness is None else {"send_lateness": lateness.stats(), "scheduler": scheduler}


def late_emulators(emulators: dict[str, Any]) -> list[str]:
    """One phrase per emulator process whose items missed their tick more than :data:`WARN_SHARE` of the time.

    ``emulators``: metrics.json's ``bench.emulators`` (each emulator's statistics, with
    ``send_lateness`` where it ran as a realtime process). Empty: the timing was faithful.
    """
    out = []
    for name, stats in sorted(emulators.items()):
        lat = stats.get("send_lateness") if isinstance(stats, dict) else None
        if not lat or not lat["items"] or lat["missed_tick"] <= WARN_SHARE * lat["items"]:
            continue
        what = "feedback frames" if name == "plant" else "vision packets"
        wait = f" and the controller's {lat['grace_ms']:g} ms wait" if lat["grace_ms"] else ""
        out.append(f"the {name} emulator sent {lat['missed_tick']} of {lat['items']} {what} after their tick{wait} "
                   f"(up to {lat['late_ms_max']:.1f} ms late; its scheduler {stats.get('scheduler')}): those "
                   "ticks used the data of the period before")
    return out
