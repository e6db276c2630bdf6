"""Shared fixtures: the default config and its built law (building takes ~0.3 s)."""

from __future__ import annotations

import signal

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


# Many tests check what Ctrl-C does (in this process and in tools started from it). A shell
# starts a background job (`bash .ci/run &`, nohup) with SIGINT ignored, and an ignored SIGINT
# is inherited through exec: the tools then rightly leave it ignored, and those tests failed
# (15 of them, "SIG_IGN is not default_int_handler", exit 0 instead of 130). The suite takes
# Python's own handler back, so it checks the same thing however it was started.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _signal_state() -> tuple:
    return (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM),
            frozenset(signal.pthread_sigmask(signal.SIG_BLOCK, [])))


#: as the session started (a fixture of wider scope that changes them is caught too)
_SIGNALS_AT_START = _signal_state()


@pytest.fixture(autouse=True)
def _signals_left_as_found():
    """After every test, SIGINT / SIGTERM handlers and the signal mask are as the session started.

    They are inherited by every process a later test starts: a test that left SIGINT
    ignored (the lookahead probe's worker set-up, run in-process by a module fixture)
    made the Ctrl-C tests of other tools, run later in the same session, see their
    tool run on to the end.
    """
    yield
    after = _signal_state()
    if after != _SIGNALS_AT_START:
        signal.signal(signal.SIGINT, _SIGNALS_AT_START[0])
        signal.signal(signal.SIGTERM, _SIGNALS_AT_START[1])
        signal.pthread_sigmask(signal.SIG_SETMASK, _SIGNALS_AT_START[2])
        pytest.fail(f"this test or its fixtures changed the process's signal handlers or mask: "
                    f"{_SIGNALS_AT_START} -> {after}")
