"""The compared methods: a label and the planner / EE avoider / arm avoider names of ``law.registry``,
and whether the vision-host supervisor (``plan.supervisor``) runs beside the law."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..config.controller import ControllerConfig
from ..config.scenario import Scenario
from ..core import Core
from ..law.registry import build_law
from ..law.step import Law
from ..sim.runner import RunResult, simulate

#: the retreat postures' generator seed (they depend on the arm only)
RETREAT_SEED = 7


@lru_cache(maxsize=4)
def _retreats(links: tuple[float, ...], lo: tuple[float, ...], hi: tuple[float, ...],
              vmax: tuple[float, ...], dt: float) -> np.ndarray:
    from ..plan.route import Arm, retreat_configurations

    arm = Arm(np.array(links), np.array(lo), np.array(hi), np.array(vmax) * dt, dt)
    return retreat_configurations(arm, np.random.default_rng(RETREAT_SEED))


def retreats_for(cfg: ControllerConfig) -> np.ndarray:
    """The folded postures the route planner may wait in, once per arm and process."""
    return _retreats(tuple(cfg.link_lengths_mm), tuple(cfg.joint_min_rad), tuple(cfg.joint_max_rad),
                     tuple(cfg.joint_speed_max_rad_s), float(cfg.dt_s))


def rollout_core_for(law: Law) -> Core | None:
    """The C core of ``law`` for the supervisor's rollouts, or None (the run's own core is used, slower)
    when no C compiler is at hand; it rolls the firmware's float32 bits, not the run's double."""
    import sys

    from ..core import make_core
    from ..core.cbuild import CoreBuildError

    try:
        return make_core("c", law)
    except CoreBuildError as exc:  # no gcc, or a build problem: the prediction then uses the run's core
        print(f"note: the supervisor's rollouts use the run's own core (no C core: {exc})", file=sys.stderr)
        return None


@dataclass(frozen=True)
class Method:
    key: str
    label: str
    planner: str = "neuron_pid"
    ee: str = "lce"
    arm: str = "lce"
    #: the law with the vision-host supervisor beside it (``plan.supervisor``)
    supervised: bool = False

    def build(self, cfg: ControllerConfig) -> Law:
        return build_law(cfg, self.planner, self.ee, self.arm, name=f"step_{self.key}")

    @property
    def law_modules(self) -> tuple[str, str, str]:
        """(planner, EE avoider, arm avoider): methods with the same modules run the same law."""
        return self.planner, self.ee, self.arm

    def describe(self) -> str:
        return f"planner={self.planner}, ee={self.ee}, arm={self.arm}" + (", supervisor=route" if self.supervised else "")

    def simulate(self, law: Law, core: Core, scenario: Scenario, rng_key: tuple[int, ...] = (0,),
                 rollout_core: Core | None = None) -> RunResult:
        """A closed-loop run of this method on ``scenario``. A supervised run's searches draw from a
        generator seeded by ``rng_key`` (the suite's (seed, index)), so it is reproducible; its
        law rollouts run on ``rollout_core`` (``rollout_core_for``; default ``core``); its metrics
        carry the supervisor's log under ``supervisor``."""
        if not self.supervised:
            return simulate(law, core, scenario, progress=False)
        from dataclasses import asdict

        from ..plan.supervisor import simulate_supervised

        run, log = simulate_supervised(law, core, scenario, law.cfg.supervisor,
                                       np.random.default_rng(list(rng_key)), retreats_for(law.cfg), rollout_core)
        run.metrics["supervisor"] = asdict(log)
        return run


PROPOSED = Method("proposed", "proposed (neuron PID)")

# fig8: the six planners; the LCE avoiders are inactive without obstacles (f = 1, z = 0).
PLANNER_METHODS = [
    Method("virtual_controller", "virtual controller", planner="virtual_controller"),
    Method("fixed_clamping", "fixed clamping", planner="fixed_clamping"),
    PROPOSED,
    Method("classical_pid", "PID", planner="classical_pid"),
    Method("sliding_mode", "sliding mode", planner="sliding_mode"),
    Method("fixed_proportion", "fixed proportion", planner="fixed_proportion"),
]

# Avoidance methods, all with the paper's planner. APF acts on the EE and the critical points;
# LRCM is an EE method and keeps the LCE arm module, so only the EE part differs from LCE;
# the cosine curve is an arm method and keeps the LCE EE module.
LCE = Method("lce", "LCE")
LCE_ROUTE = Method("lce_route", "LCE + route planner", supervised=True)
APF = Method("apf", "APF", ee="apf", arm="apf")
LRCM = Method("lrcm", "LRCM", ee="lrcm", arm="lce")
COSINE = Method("cosine", "cosine curve", ee="lce", arm="cosine")
NONE = Method("none", "no avoidance", ee="none", arm="none")

ALL = {m.key: m for m in [*PLANNER_METHODS, LCE, LCE_ROUTE, APF, LRCM, COSINE, NONE]}
