"""Clocks of the bench, and loop timing statistics.

* ``lockstep``: bench time is a counter; nothing sleeps; every emulator is advanced
  to the tick (directly, or by SYNC/ACK frames) before the controller runs, so runs
  are deterministic and as fast as the code.
* ``realtime``: bench time is ``time.monotonic() - epoch``; the loop sleeps until
  1.5 ms before each deadline and spins the rest.  Timing: lateness of every tick
  start against its deadline (``jitter``), the period between tick starts, the
  compute time, and deadline misses (a step that ended after the next deadline).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

CLOCKS = ("lockstep", "realtime")
#: the control period the bench is built for (s): the drives' feedback period, the camera rate,
#: the watchdog limits and the fault timings (``drive_model.py``, ``vision.py``, ``watchdog.py``,
#: ``faults.py``) all assume it
BENCH_DT_S = 0.02
SPIN_S = 0.0015
#: the controller loop's SCHED_FIFO priority (the emulator processes take one more: ``lateness.py``)
FIFO_PRIORITY = 10


def try_realtime_priority(priority: int = FIFO_PRIORITY) -> str:
    """Best effort: SCHED_FIFO for this process (needs privileges); returns the policy in use.

    ``LCE_NO_REALTIME_PRIORITY=1`` keeps the normal policy: a realtime run spins
    to its deadlines, and at SCHED_FIFO it can starve other work on a small machine.
    """
    import os

    # ("false", "no" and "off" mean unset, as "0" does: LCE_NO_REALTIME_PRIORITY=false kept SCHED_OTHER)
    if os.environ.get("LCE_NO_REALTIME_PRIORITY", "").strip().lower() not in ("", "0", "false", "no", "off"):
        return "SCHED_OTHER"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return "SCHED_FIFO"
    except (AttributeError, OSError):
        return "SCHED_OTHER"


def normal_priority() -> None:
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass


class LockstepClock:
    name = "lockstep"

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def wait_until(self, t: float) -> float:
        self.t = t
        return t


class RealtimeClock:
    name = "realtime"

    def __init__(self, epoch: float | None = None) -> None:
        self.epoch = time.monotonic() if epoch is None else epoch

    def now(self) -> float:
        return time.monotonic() - self.epoch

    def wait_until(self, t: float) -> float:
        target = self.epoch + t
        left = target - time.monotonic()
        if left > SPIN_S:
            time.sleep(left - SPIN_S)
        while time.monotonic() < target:
            pass
        return time.monotonic() - self.epoch


@dataclass
class LoopTiming:
    dt: float
    starts: list[float] = field(default_factory=list)
    late: list[float] = field(default_factory=list)
    compute: list[float] = field(default_factory=list)
    misses: int = 0

    def add(self, deadline: float, start: float, end: float) -> None:
        self.starts.append(start)
        self.late.append(start - deadline)
        self.compute.append(end - start)
        if end > deadline + self.dt:
            self.misses += 1

    def summary(self, wall_s: float | None = None) -> dict[str, Any]:
        if not self.starts:
            return {"ticks": 0}
        late = np.asarray(self.late) * 1e3
        comp = np.asarray(self.compute) * 1e3
        per = np.diff(self.starts) * 1e3 if len(self.starts) > 1 else np.array([self.dt * 1e3])
        dev = np.abs(per - self.dt * 1e3)
        out = {
            "ticks": len(self.starts),
            "period_ms_nominal": self.dt * 1e3,
            "period_ms_mean": float(np.mean(per)),
            "period_dev_ms_p50": float(np.percentile(dev, 50)),
            "period_dev_ms_p99": float(np.percentile(dev, 99)),
            "jitter_ms_p50": float(np.percentile(late, 50)),
            "jitter_ms_p99": float(np.percentile(late, 99)),
            "jitter_ms_max": float(np.max(late)),
            "compute_ms_p50": float(np.percentile(comp, 50)),
            "compute_ms_p99": float(np.percentile(comp, 99)),
            "compute_ms_max": float(np.max(comp)),
            "deadline_misses": int(self.misses),
        }
        if wall_s is not None:
            out["wall_s"] = wall_s
        return out
