"""Shared fixtures: the default config and its built law (building takes ~0.3 s)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

from lce_ctrl.config import load_controller
from lce_ctrl.law.default import build_paper_law

# No per-example deadline (Hypothesis' default is 200 ms): it times each example on the wall clock, and a
# process descheduled for longer on a loaded CI host failed a correct test as "Unreliable test timings"
# (the replay took 0.15 ms). The too_slow health check times data generation on the wall clock too.
# What the property tests check is their assertions, not their speed.
settings.register_profile("lce", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("lce")


@pytest.fixture(scope="session")
def cfg():
    return load_controller()


@pytest.fixture(scope="session")
def law(cfg):
    return build_paper_law(cfg)
