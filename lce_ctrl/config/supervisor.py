"""The route supervisor's settings: the ``[supervisor]`` table of a controller file.

The supervisor (``lce_ctrl/plan/supervisor.py``, the ``lce_route`` method of the randomized
suite) runs on the vision host beside the law, not in the generated firmware. Its settings are
ours, not the paper's (the paper's law has no supervisor); the defaults are the ones measured on
the randomized suite (docs/arm-avoidance.md, sixteenth session). They are not part of the
controller's digest: changing them changes no firmware.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from .schema import Key


@dataclass(frozen=True)
class SupervisorSettings:
    """When the supervisor looks ahead, what counts as unsafe, and how hard it searches."""

    #: decide every this many law steps (10: every 0.2 s at 20 ms)
    every_steps: int = 10
    #: steps of the law's own rollout on the learned prediction (50: 1 s)
    horizon_steps: int = 50
    #: a rollout that comes closer than this to an obstacle (mm) is unsafe: a route is searched
    safe_mm: float = 5.0
    #: the object standing still this long while the law neither holds nor reaches it is a stall
    stall_after_s: float = 1.0
    #: clearance a route keeps from every predicted obstacle (mm)
    margin_mm: float = 1.0
    #: clearance checks per 20 ms step along a route (between the steps too)
    substeps: int = 4
    #: holding postures of the object's pose drawn as the route's goals
    goals: int = 24
    #: iterations of the space-time tree search per decision
    max_iters: int = 200
    #: rounds of escapes tried when the tree is stuck near its start
    escape_iters: int = 10
    #: after k searches in a row found nothing, the next k decisions do not search (the prediction
    #: changes little from one decision to the next; a trap is not searched 50 times)
    backoff: bool = True

    @classmethod
    def from_table(cls, values: dict[str, Any]) -> "SupervisorSettings":
        """From a ``[supervisor]`` table already checked against ``SUPERVISOR_KEYS``."""
        return cls(**{f.name: values[f.name] for f in fields(cls)})


_DEFAULT = SupervisorSettings()

#: The ``[supervisor]`` keys; every one is optional and defaults to the measured setting above.
SUPERVISOR_KEYS = {
    "every_steps": Key("int", default=_DEFAULT.every_steps, low=1, high=100_000,
                       doc="an integer >= 1: decide every this many law steps (10: every 0.2 s)"),
    "horizon_steps": Key("int", default=_DEFAULT.horizon_steps, low=1, high=100_000,
                         doc="an integer >= 1: steps of the law's rollout per decision (50: 1 s)"),
    "safe_mm": Key("float", default=_DEFAULT.safe_mm,
                   doc="a number (mm): a rollout closer than this to an obstacle triggers a route search"),
    "stall_after_s": Key("float", default=_DEFAULT.stall_after_s, low=0.0,
                         doc="a number >= 0 (s): the object still this long and not held is a stall"),
    "margin_mm": Key("float", default=_DEFAULT.margin_mm, low=0.0,
                     doc="a number >= 0 (mm): clearance a route keeps from every predicted obstacle"),
    "substeps": Key("int", default=_DEFAULT.substeps, low=1, high=64,
                    doc="an integer 1 to 64: clearance checks per step along a route"),
    "goals": Key("int", default=_DEFAULT.goals, low=1, high=10_000,
                 doc="an integer >= 1: holding postures drawn as the route's goals"),
    "max_iters": Key("int", default=_DEFAULT.max_iters, low=1, high=1_000_000,
                     doc="an integer >= 1: iterations of the route search per decision"),
    "escape_iters": Key("int", default=_DEFAULT.escape_iters, low=0, high=1_000_000,
                        doc="an integer >= 0: escape rounds when the search is stuck near its start"),
    "backoff": Key("bool", default=_DEFAULT.backoff,
                   doc="true or false: after k failed searches in a row, skip the next k decisions"),
}
