"""The Remark-2 vision estimate: firmware (fw_app.c vision_update) vs lce_ctrl.bench.estimator, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from lce_ctrl.bench.estimator import VisionEstimate, wrap_pi_f32
from lce_ctrl.protocols.vision_packet import Obstacle, VisionFrame, encode_vision

F32 = np.float32
PI32 = float(F32(np.pi))
LIMIT_PHI = float(np.array([0x40C90FDB], np.uint32).view(F32)[0])


@pytest.fixture(scope="module")
def fw():
    from lce_ctrl.firmware import FirmwareLib

    return FirmwareLib()


def _bits(a) -> list[int]:
    return np.ascontiguousarray(a, dtype=F32).view(np.uint32).ravel().tolist()


def _f(x: float) -> float:
    return float(F32(x))


def _pairs(rng: np.random.Generator, n: int):
    """(frame0, frame1) pairs: coordinates that change sign, attitude jumps of about pi and
    3 pi (a few ULP either side), camera time steps that do and do not divide 10^6, timestamps
    that wrap, changed obstacle counts."""
    for i in range(n):
        kind = i % 4
        n0 = int(rng.integers(0, 5))
        n1 = n0 if rng.random() < 0.8 else int(rng.integers(0, 5))
        if kind == 0:  # sign changes, tiny to large magnitudes
            mag = 10.0 ** rng.uniform(-6, 3.3, size=(2, 2 + 2 * 4))
            sgn = rng.choice([-1.0, 1.0], size=2 + 2 * 4)
            c0, c1 = np.clip(sgn * mag[0], -2000, 2000), np.clip(-sgn * mag[1], -2000, 2000)
        else:
            c0 = rng.uniform(-2000, 2000, size=2 + 2 * 4)
            c1 = np.clip(c0 + rng.normal(0, 10.0 ** rng.uniform(-3, 2), size=c0.size), -2000, 2000)
        if kind == 1:  # attitude jump of about +-pi
            p0 = _f(rng.uniform(-PI32, PI32))
            p1 = float(np.clip(F32(p0) + F32(rng.choice([-1, 1]) * PI32) + F32(rng.integers(-4, 5)) *
                               np.spacing(F32(PI32)), -LIMIT_PHI, LIMIT_PHI))
        elif kind == 2:  # about +-3 pi, or any two attitudes
            if rng.random() < 0.5:
                s = rng.choice([-1.0, 1.0])
                p0, p1 = _f(-s * rng.uniform(1.4, 2.0) * PI32), _f(s * rng.uniform(1.4, 2.0) * PI32)
            else:
                p0, p1 = _f(rng.uniform(-LIMIT_PHI, LIMIT_PHI)), _f(rng.uniform(-LIMIT_PHI, LIMIT_PHI))
        else:
            p0 = _f(rng.uniform(-3.0, 3.0))
            p1 = _f(p0 + rng.normal(0, 0.05))
        dus = int(rng.choice([20000, 40000, 60000, int(rng.integers(1, 1_000_000)), int(rng.integers(1, 100)),
                              999_999, 1_000_000, 0, int(rng.integers(1_000_000, 2**32))]))
        ts0 = int(rng.choice([int(rng.integers(0, 2**32)), 2**32 - int(rng.integers(1, 50000))]))
        obs = lambda c, k: tuple(Obstacle(_f(c[2 + 2 * j]), _f(c[3 + 2 * j]), _f(rng.uniform(1, 500)))  # noqa: E731
                                 for j in range(k))
        f0 = VisionFrame(i & 0xFFFF, ts0, _f(c0[0]), _f(c0[1]), _f(p0), obs(c0, n0))
        f1 = VisionFrame((i + 1) & 0xFFFF, (ts0 + dus) & 0xFFFFFFFF, _f(c1[0]), _f(c1[1]), _f(p1), obs(c1, n1))
        yield f0, f1


def test_wrap_matches_the_firmware_constants():
    # the constants are the C literals' float32 values
    assert F32(3.14159274) == F32(np.pi) and wrap_pi_f32(F32(3.0)) == F32(3.0)
    assert wrap_pi_f32(F32(np.pi)) == F32(F32(F32(np.pi) - F32(6.28318548)) - F32(-1.74845553e-7))


def test_estimate_is_bit_identical_to_the_firmware_over_random_frame_pairs(fw):
    rng = np.random.default_rng(20260)
    n_cases, uneven, nonzero = 4000, 0, 0
    for f0, f1 in _pairs(rng, n_cases):
        fw.app_init(max_obstacles=4)
        est = VisionEstimate()
        for k, f in enumerate((f0, f1)):
            fw.sci_push(encode_vision(f))
            fw.set_time_us(k * 20000)
            st = fw.task()
            assert st["vision_frames"] == k + 1
            est.update(f, k * 0.02)
        c = fw.app_vision_estimate()
        case = (f0, f1)
        assert _bits(c["pose"]) == _bits(est.object_pose), case
        assert _bits(c["velocity"]) == _bits(est.object_velocity), (case, c["velocity"], est.object_velocity)
        assert len(c["obstacle_pos"]) == len(est.obstacles), case
        for j, o in enumerate(est.obstacles):
            assert _bits(c["obstacle_pos"][j]) == _bits(o.pos), case
            assert _bits(c["obstacle_vel"][j]) == _bits(o.vel), (case, j, c["obstacle_vel"][j], o.vel)
            assert _bits([c["radius"][j]]) == _bits([o.radius]), case
        dus = (f1.timestamp_us - f0.timestamp_us) & 0xFFFFFFFF
        uneven += int(0 < dus < 1_000_000 and 1_000_000 % dus != 0)
        nonzero += int(np.any(est.object_velocity != 0))
    assert uneven > n_cases // 4 and nonzero > n_cases // 2  # the cases the float64 estimate got wrong


def test_the_review_cases(fw):
    """A coordinate changing sign (vx 0x42F8630C in C vs ...0B in the float64 estimate) and
    an attitude jump of about pi (the rate flipped sign) with an uneven camera step."""
    cases = [
        (VisionFrame(0, 0, _f(-0.062), 10.0, 0.1, ()), VisionFrame(1, 20000, _f(2.42), 10.0, 0.1, ())),
        (VisionFrame(0, 0, 0.0, 0.0, _f(-1.5707964)), VisionFrame(1, 30000, 0.0, 0.0, _f(1.5707964 + PI32 / 2 * 1.0000001))),
        (VisionFrame(0, 1000, 3.0, -3.0, _f(3.1)), VisionFrame(1, 1000 + 33333, -3.0, 3.0, _f(-3.1))),
    ]
    for f0, f1 in cases:
        fw.app_init(max_obstacles=4)
        est = VisionEstimate()
        for k, f in enumerate((f0, f1)):
            fw.sci_push(encode_vision(f))
            fw.set_time_us(k * 20000)
            fw.task()
            est.update(f, k * 0.02)
        assert _bits(fw.app_vision_estimate()["velocity"]) == _bits(est.object_velocity)


def test_wrap_at_exactly_three_pi_takes_one_turn_and_beyond_two():
    """fw_app.c: ``k = d > 9.42477796f ? 2 : 1``: an attitude difference of exactly float32(3 pi)
    is wrapped by one turn (to about +pi), one ULP more by two (to about -pi); mirrored below."""
    three_pi = F32(np.array([0x4116CBE4], np.uint32).view(F32)[0])
    up = np.nextafter(three_pi, F32(np.inf))
    assert wrap_pi_f32(three_pi) == pytest.approx(np.pi, abs=1e-6)
    assert wrap_pi_f32(up) == pytest.approx(-np.pi, abs=2e-6)
    assert wrap_pi_f32(-three_pi) == pytest.approx(-np.pi, abs=1e-6)
    assert wrap_pi_f32(-up) == pytest.approx(np.pi, abs=2e-6)


def test_an_attitude_jump_of_exactly_three_pi_matches_the_firmware(fw):
    # phi 2 pi (float32) and 2 pi - 3 pi: the float32 difference is exactly float32(3 pi)
    two_pi = float(np.array([0x40C90FDB], np.uint32).view(F32)[0])
    other = _f(F32(two_pi) - F32(np.array([0x4116CBE4], np.uint32).view(F32)[0]))
    for a, b in ((other, two_pi), (two_pi, other)):
        fw.app_init(max_obstacles=4)
        est = VisionEstimate()
        for k, f in enumerate((VisionFrame(0, 0, 0.0, 0.0, a, ()), VisionFrame(1, 20000, 0.0, 0.0, b, ()))):
            fw.sci_push(encode_vision(f))
            fw.set_time_us(k * 20000)
            fw.task()
            est.update(f, k * 0.02)
        # +3 pi wraps to about +pi (rate +pi / 20 ms), -3 pi to about -pi
        assert est.object_velocity[2] == pytest.approx(np.sign(b - a) * np.pi / 0.02, rel=1e-6)
        assert _bits(fw.app_vision_estimate()["velocity"]) == _bits(est.object_velocity)
