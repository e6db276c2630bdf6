"""The fig8 first-step tuning of the baselines refuses errors it cannot invert (lce_ctrl/law/tuning.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lce_ctrl.config import ConfigError, load_controller
from lce_ctrl.law.tuning import PAPER_FIRST_STEP, first_step_tuning

TUNED = ("fixed_proportion", "fixed_clamping", "virtual_controller", "classical_pid", "sliding_mode")


@pytest.mark.parametrize("name", TUNED)
def test_fig8_tuning_is_finite_and_positive(name: str) -> None:
    """The paper's fig8 start: every gain finite, none negative (each planner steps toward the object)."""
    params = first_step_tuning(name, load_controller())
    values = np.concatenate([np.ravel(v) for v in params.values()])
    assert np.all(np.isfinite(values)) and np.all(values >= 0)


@pytest.mark.parametrize("name", TUNED)
@pytest.mark.parametrize("e0", [(100.0, -50.0, 0.3), (-100.0, 50.0, -0.3), (-100.0, 0.0, 0.3)])
def test_error_with_another_sign_than_the_first_step_is_refused(name: str, e0: tuple[float, ...]) -> None:
    """sliding mode used to take a first step of (0, -2, 0.03) for (-4, -2, 0.03); the virtual controller a NaN gain."""
    cfg = load_controller()
    with pytest.raises(ConfigError) as err:
        first_step_tuning(name, cfg, e0=e0, dx0=(-4.0, -2.0, 0.03) if e0[1] < 0 else PAPER_FIRST_STEP)
    msg = str(err.value)
    assert cfg.source in msg and name in msg and "not the same sign on" in msg


def test_short_robot_is_one_config_error_naming_the_axis() -> None:
    """A robot whose fig8 start EE lies left of the object: x error +14.7 mm against dX0 -20.8 mm."""
    cfg = dataclasses.replace(load_controller(), link_lengths_mm=(40.0, 30.0, 30.0, 30.0, 30.0, 30.0, 20.0))
    with pytest.raises(ConfigError, match=r"not the same sign on x'"):
        first_step_tuning("sliding_mode", cfg)
