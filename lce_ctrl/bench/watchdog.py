"""Watchdogs in bench time: stale or missing data -> the core's hold input.

Feedback (per joint, the bench time of its last accepted JointState frame):

* outage: no joint has delivered a frame for ``feedback_outage_s`` (half a period):
  hold at once, i.e. within the step in which the outage starts;
* timeout: some joint silent for more than ``feedback_timeout_s`` (2.5 periods):
  hold.  A joint that misses one or two frames (CAN drops) is not a fault: the
  harness predicts its angle as its last measured angle plus the motion commanded
  since that measurement (``harness.py``, in float32 as the firmware does);
* vision: no accepted packet for more than ``vision_timeout_s`` (2.5 camera periods):
  hold.

Recovery is immediate: the first step at which all conditions are clear again runs
the law (the core's state was left unchanged while holding).  Flags (``bench_flags``
in bench.csv) are the bits of :data:`FLAG_BITS`.
"""

from __future__ import annotations

from dataclasses import dataclass

FLAG_BITS = {"feedback_stale": 0, "feedback_outage": 1, "feedback_timeout": 2, "vision_stale": 3,
             "vision_timeout": 4, "hold": 5, "no_feedback_yet": 6, "no_vision_yet": 7}


@dataclass(frozen=True)
class WatchdogParams:
    feedback_outage_s: float = 0.010
    feedback_timeout_s: float = 0.050
    vision_timeout_s: float = 0.050


@dataclass
class Verdict:
    hold: bool
    flags: int


def judge(p: WatchdogParams, t: float, joint_rx: list[float | None], fresh: list[bool],
          vision_rx: float | None, vision_fresh: bool) -> Verdict:
    flags = 0

    def set_(name: str) -> None:
        nonlocal flags
        flags |= 1 << FLAG_BITS[name]

    if any(r is None for r in joint_rx):
        set_("no_feedback_yet")
    else:
        ages = [t - r for r in joint_rx]  # type: ignore[operator]
        if not all(fresh):
            set_("feedback_stale")
        if min(ages) > p.feedback_outage_s:
            set_("feedback_outage")
        if max(ages) > p.feedback_timeout_s:
            set_("feedback_timeout")
    if vision_rx is None:
        set_("no_vision_yet")
    else:
        if not vision_fresh:
            set_("vision_stale")
        if t - vision_rx > p.vision_timeout_s:
            set_("vision_timeout")
    hold = bool(flags & ~((1 << FLAG_BITS["feedback_stale"]) | (1 << FLAG_BITS["vision_stale"])))
    if hold:
        set_("hold")
    return Verdict(hold, flags)
