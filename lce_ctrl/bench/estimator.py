"""Object and obstacle velocities from position differences over time (Remark 2).

On every accepted vision packet: v = (p - p_prev) / (T - T_prev), with T the camera
timestamps (uint32 microseconds, modular difference), so a lost packet widens the
difference instead of doubling the speed.  The first packet gives zero velocity, and so
does a camera time difference outside (0, 1 s); the attitude difference is wrapped to
about (-pi, pi].  Obstacles are matched by their index in the packet (the camera PC keeps
the order); a changed count restarts their estimates.

The arithmetic is the firmware's (``vision_update`` in firmware/src/fw_app.c), operation
for operation in float32, so a bench run with ``--core firmware`` feeds the core the same
bits as the Python harness (SPEC 6): ``q = 1e6f / (float)dus``, ``d = p - p_prev`` in
float32, the attitude difference wrapped by :func:`wrap_pi_f32`, ``v = d * q``.  (A
float64 ``d / (dus * 1e-6)`` rounded once differs from it by an ULP whenever ``dus`` does
not divide 10^6, when a coordinate changes sign, or when the wrap of the rounded and the
exact attitude difference disagree near +-pi.)
"""

from __future__ import annotations

import numpy as np

from ..protocols.vision_packet import VisionFrame
from ..sim.inputs import ObstacleSample

F32 = np.float32


def _f32(bits: int) -> np.float32:
    return np.array([bits], dtype=np.uint32).view(F32)[0]


#: the firmware's constants, by bit pattern (3.14159274f, 9.42477796f, 6.28318548f, -1.74845553e-7f)
PI_F32, THREE_PI_F32 = _f32(0x40490FDB), _f32(0x4116CBE4)
TWO_PI_HI, TWO_PI_LO = _f32(0x40C90FDB), _f32(0xB43BBD2E)  # TWO_PI_HI + TWO_PI_LO ~ 2 pi
MICRO = F32(1.0e6)


def wrap_pi_f32(d: np.float32) -> np.float32:
    """``wrap_pi`` of fw_app.c: d - k 2 pi (k in -2..2, 2 pi in two parts) in float32."""
    d = F32(d)
    if d >= PI_F32:
        k = F32(2.0) if d > THREE_PI_F32 else F32(1.0)
    elif d <= -PI_F32:
        k = F32(-2.0) if d < -THREE_PI_F32 else F32(-1.0)
    else:
        return d
    return F32(F32(d - F32(k * TWO_PI_HI)) - F32(k * TWO_PI_LO))


class VisionEstimate:
    def __init__(self) -> None:
        self.frame: VisionFrame | None = None
        self.object_pose = np.zeros(3, dtype=F32)
        self.object_velocity = np.zeros(3, dtype=F32)
        self.obstacles: list[ObstacleSample] = []
        self.t_rx: float | None = None  # bench time of the last accepted packet
        self.updates = 0

    def update(self, frame: VisionFrame, t_rx: float) -> None:
        pose = np.array([frame.x, frame.y, frame.phi], dtype=F32)
        obs_pos = [np.array([o.x, o.y], dtype=F32) for o in frame.obstacles]
        prev = self.frame
        dus = (frame.timestamp_us - prev.timestamp_us) & 0xFFFFFFFF if prev is not None else 0
        ok = prev is not None and 0 < dus < 1_000_000
        q = MICRO / F32(dus) if ok else F32(0.0)  # dus < 2^24: exact in float32
        if ok:
            d = pose - self.object_pose
            d[2] = wrap_pi_f32(d[2])
            self.object_velocity = d * q
        else:
            self.object_velocity = np.zeros(3, dtype=F32)
        new_obs = []
        for j, (p, o) in enumerate(zip(obs_pos, frame.obstacles)):
            if ok and len(self.obstacles) == len(obs_pos):
                v = (p - self.obstacles[j].pos) * q
            else:
                v = np.zeros(2, dtype=F32)
            new_obs.append(ObstacleSample(p, v, float(o.radius)))
        self.obstacles = new_obs
        self.object_pose = pose
        self.frame = frame
        self.t_rx = t_rx
        self.updates += 1
