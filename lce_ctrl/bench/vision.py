"""The vision-PC emulator: scenario trajectories as SCI vision packets.

Each camera frame is exposed ``lead_s`` (4 ms) before a controller tick (at the
camera rate, 50 Hz by default), processed for ``latency_s`` (2 ms) and written to the
SCI link (72 bytes at 1 Mbaud: 0.72 ms), so it is in 1.3 ms before the tick.  Positions
get Gaussian noise (``noise_mm``, 0.1 mm by default; seeded, deterministic), a frame is
lost with probability ``dropout`` (0 by default; SEQ still advances, the parser counts
``seq_gaps``).  The camera timestamp has its own epoch (bench time + 1 s) and wraps as
uint32 microseconds.  Faults (:mod:`.faults`): SCI noise / truncation / corruption and
vision outages.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from ..config.scenario import Scenario
from ..protocols.vision_packet import COORD_LIMIT_MM, PHI_LIMIT_RAD, Obstacle, VisionFrame, encode_vision
from ..transports.serial_link import ByteLink, link_stats
from .clock import try_realtime_priority
from .faults import FaultProfile, SerialFaultInjector, in_windows
from .lateness import EMULATOR_FIFO_PRIORITY, SendLateness, timing_stats

EPS = 1e-9
CAMERA_EPOCH_S = 1.0


@dataclass(frozen=True)
class VisionParams:
    rate_hz: float = 50.0
    lead_s: float = 0.004
    latency_s: float = 0.002
    noise_mm: float = 0.1
    noise_rad: float = 0.0005
    dropout: float = 0.0
    seed: int = 7


class VisionEmulator:
    def __init__(self, scenario: Scenario, link: ByteLink, params: VisionParams | None = None,
                 faults: FaultProfile | None = None, t_start: float = 0.0) -> None:
        self.sc, self.link = scenario, link
        self.p = params or VisionParams()
        self.faults = faults or FaultProfile()
        self.injector = SerialFaultInjector(self.faults, "sci")
        self.rng = np.random.default_rng(self.p.seed)
        self.period = 1.0 / self.p.rate_hz
        k = int(math.ceil((t_start + self.p.lead_s) / self.period - EPS))
        self.next_exposure = k * self.period - self.p.lead_s
        self.seq = 0
        self.t = t_start
        self.stats = {"exposures": 0, "packets_sent": 0, "dropouts": 0, "outage_frames": 0, "bytes_sent": 0,
                      "saturated": 0}
        #: realtime process only: how late each packet was written on the wall clock (``lateness.py``)
        self.lateness: SendLateness | None = None
        self.scheduler: str | None = None

    def next_event(self) -> float:
        return self.next_exposure + self.p.latency_s

    def _saturate(self, v: float, limit: float) -> float:
        """``v`` within +-``limit``, as a camera's output saturates at its range (counted in the stats).

        The bench checks the scenario's own poses against the packet's range before it runs
        (``config.fit.check_vision_range``); this only catches the noise and the exposure
        offset pushing a pose at the edge just past it, which would otherwise stop the run.
        """
        if -limit <= v <= limit:
            return v
        self.stats["saturated"] += 1
        return limit if v > 0 else -limit

    def frame_at(self, te: float) -> VisionFrame:
        obj = self.sc.object.at(te)
        nz = self.rng.normal(size=2 + 2 * len(self.sc.obstacles)) * self.p.noise_mm
        phi_n = float(self.rng.normal()) * self.p.noise_rad
        sat = self._saturate
        obs = []
        for j, spec in enumerate(self.sc.obstacles):
            pos = spec.trajectory.at(te)[:2]
            obs.append(Obstacle(sat(float(pos[0] + nz[2 + 2 * j]), COORD_LIMIT_MM),
                                sat(float(pos[1] + nz[3 + 2 * j]), COORD_LIMIT_MM), float(spec.radius_mm)))
        ts = int(round((te + CAMERA_EPOCH_S) * 1e6)) & 0xFFFFFFFF
        return VisionFrame(self.seq, ts, sat(float(obj[0] + nz[0]), COORD_LIMIT_MM),
                           sat(float(obj[1] + nz[1]), COORD_LIMIT_MM), sat(float(obj[2] + phi_n), PHI_LIMIT_RAD),
                           tuple(obs))

    def advance(self, t_end: float) -> None:
        """Write every packet due by bench time ``t_end``."""
        while self.next_exposure + self.p.latency_s <= t_end + EPS:
            te = self.next_exposure
            self.next_exposure += self.period
            self.stats["exposures"] += 1
            frame = self.frame_at(te)
            self.seq = (self.seq + 1) & 0xFFFF
            if in_windows(te, self.faults.vision_outages):
                self.stats["outage_frames"] += 1
                continue
            if self.p.dropout and self.rng.random() < self.p.dropout:
                self.stats["dropouts"] += 1
                continue
            data = self.injector.apply(encode_vision(frame))
            self.link.write(data)
            if self.lateness is not None:  # (t_end is the wall clock's now: it is written now)
                self.lateness.add(te + self.p.latency_s, t_end)
            self.stats["packets_sent"] += 1
            self.stats["bytes_sent"] += len(data)
        self.t = t_end

    def all_stats(self) -> dict[str, Any]:
        """The camera's counters; ``injected`` (summed into metrics.json ``injected_faults``) has the SCI
        faults and the camera frames an outage window suppressed (no packet sent)."""
        injected = {**self.injector.injected, "vision_outage_frames": self.stats["outage_frames"]}
        return {"vision": dict(self.stats), "injected": injected, "sci_link": link_stats(self.link), **timing_stats(self.lateness, self.scheduler)}


def vision_main(args: Any) -> int:
    """``lce-bench vision``: the vision emulator as its own process."""
    from ..config import load_scenario
    from ..config.fit import check_vision_range
    from ..transports.can_bus import resolve_link
    from ..transports.serial_link import open_serial_option
    from . import sync
    from .emulator_process import serve_emulator
    from .faults import load_profile

    scenario = load_scenario(args.scenario, emulator=True)
    # as `lce-bench run` does on the bench: over the scenario's own duration (alone, the emulator runs on;
    # a pose past the packet's range after that saturates, see VisionEmulator._saturate)
    check_vision_range(scenario, scenario.duration_s, args.dt)
    link = resolve_link(args.link, args.channel, args.udp_port)
    faults = load_profile(args.faults)
    sci = open_serial_option(args.sci, "--sci", "sci")  # the port first: the likelier mistake
    dt = args.dt
    ppid = os.getppid()
    made: list[VisionEmulator] = []

    def run(bus: can.BusABC) -> int:
        cam = VisionEmulator(scenario, sci, VisionParams(), faults, t_start=-dt)
        made.append(cam)
        bus.send(sync.ack_message(sync.NODE_VISION, sync.KIND_HELLO, 0, 0, 0))
        if args.clock == "lockstep":
            while True:
                s = sync.wait_sync(bus, ppid)
                if s is None:
                    return 3
                if s[0] == sync.STOP_STEP:
                    return 0
                cam.advance(s[0] * dt)
                bus.send(sync.ack_message(sync.NODE_VISION, sync.KIND_ACK, s[0], 0, sci.tx_bytes))
        epoch, code = (args.epoch, 0) if args.epoch is not None else sync.wait_epoch(bus, ppid)
        if epoch is None:
            return code
        cam.lateness, cam.scheduler = SendLateness(dt), try_realtime_priority(EMULATOR_FIFO_PRIORITY)
        return sync.serve_realtime(bus, epoch, ppid, cam.advance, cam.next_event, 0.002,
                                   alive_node=sync.NODE_VISION if args.epoch_from_bus else None)

    return serve_emulator("vision", link, sci, args.stats, run, lambda: made[0].all_stats() if made else None)
