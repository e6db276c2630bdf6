"""The plant emulator: 7 drives, Modbus RTU commands in on RS485, JointState frames out on CAN.

Timing (bench time, :class:`~.drive_model.DriveParams`): the drives sample their state
``feedback_lead_s`` (2 ms) before each controller tick, put frame j on the bus
``feedback_latency_s + j frame_s`` later (all 7 are in 1.4 ms before the tick), and apply
a command ``command_latency_s`` after its last byte arrived (69 bytes at 1 Mbaud plus
0.5 ms), answering with the standard 0x10 echo.  Faults (:mod:`.faults`) are applied to
the outgoing frames; a feedback outage silences the drives (their counters keep running,
so the controller counts the missed frames).

Runs in-process (driven by :meth:`PlantEmulator.advance`) or as its own process
(``lce-bench plant``), in lockstep (SYNC/ACK, :mod:`.sync`) or on the wall clock.
"""

from __future__ import annotations

import heapq
import os
from typing import Any

import can
import numpy as np

from ..protocols.can_feedback import DriveStatus, encode_joint_state
from ..protocols.errors import DecodeError
from ..protocols.modbus_rtu import DEFAULT_SLAVE, ModbusFrameReader, decode_command, encode_response
from ..transports.serial_link import ByteLink, LinkClosed, LinkTimeout, link_stats
from .drive_model import DriveModel, DriveParams
from .faults import CanFaultInjector, FaultProfile, in_windows
from .clock import try_realtime_priority
from .lateness import EMULATOR_FIFO_PRIORITY, LATE_FEEDBACK_GRACE_S, SendLateness, timing_stats

EPS = 1e-9


class PlantEmulator:
    def __init__(self, theta0: np.ndarray, bus: can.BusABC, rs485: ByteLink, params: DriveParams | None = None,
                 faults: FaultProfile | None = None, t_start: float = 0.0, dt: float = 0.02) -> None:
        self.p = params or DriveParams()
        self.model = DriveModel(np.asarray(theta0, dtype=float), self.p)
        self.n = len(self.model.q)
        self.bus, self.rs485 = bus, rs485
        self.faults = faults or FaultProfile()
        self.injector = CanFaultInjector(self.faults)
        self.reader = ModbusFrameReader(baudrate=self.p.rs485_baud, role="request", slaves={DEFAULT_SLAVE})
        self.t = t_start
        per = self.p.feedback_period_s
        k = int(np.ceil((t_start + self.p.feedback_lead_s) / per - EPS))
        self.next_sample = k * per - self.p.feedback_lead_s
        self.counter = 0
        self._pending: list[tuple[float, int, Any]] = []  # (t_apply, seq, Command)
        self._tx: list[tuple[float, int, int, bytes]] = []  # (t_send, seq, id, data)
        self._seq = 0
        self.frames_sent = 0
        self.stats: dict[str, int] = {"commands_applied": 0, "commands_rejected": 0, "commands_unapplied": 0,
                                      "responses_sent": 0, "samples": 0, "outage_samples": 0, "frames_sent": 0}
        self.wire_s = 69 * 10 / self.p.rs485_baud
        #: realtime process only: how late each frame went out on the wall clock (``lateness.py``)
        self.lateness: SendLateness | None = None
        self.scheduler: str | None = None

    # -- input ------------------------------------------------------------------
    def receive(self, data: bytes, t_sent: float) -> None:
        """RS485 bytes that were written at bench time ``t_sent``."""
        if not data:
            return
        self._take(self.reader.feed(data), t_sent)

    def finish(self, data: bytes, t_sent: float) -> None:
        """End of the run: take the last RS485 bytes (written at ``t_sent``) and close the input.

        The controller's last command is written at the last tick, after the drives were
        advanced for it, so without this its bytes (and the noise injected before it) never
        reach the reader: ``plant_modbus_reader.garbage_bytes`` then fell short of the
        injected ``rs485_noise_bytes``.  A frame cut off by the end of the run is resolved
        by :meth:`ModbusFrameReader.flush` (``truncated``, its bytes ``garbage_bytes``)
        instead of staying buffered uncounted.  Commands received but not yet due are
        counted as ``commands_unapplied``, so that ``requests`` = applied + rejected +
        unapplied.
        """
        self._take(self.reader.feed(data) + self.reader.flush(), t_sent)
        self.stats["commands_unapplied"] = len(self._pending)

    def _take(self, frames: list[bytes], t_sent: float) -> None:
        for frame in frames:
            try:
                cmd = decode_command(frame, slave=DEFAULT_SLAVE)
            except DecodeError:
                self.stats["commands_rejected"] += 1
                continue
            t_apply = t_sent + self.wire_s + self.p.command_latency_s
            heapq.heappush(self._pending, (t_apply, self._seq, cmd))
            self._seq += 1

    # -- time -------------------------------------------------------------------
    def next_event(self) -> float:
        ts = [self.next_sample]
        if self._pending:
            ts.append(self._pending[0][0])
        if self._tx:
            ts.append(self._tx[0][0])
        return min(ts)

    def advance(self, t_end: float) -> None:
        """Run the drives and the feedback schedule up to bench time ``t_end``."""
        while True:
            t_ev = min(self.next_event(), t_end)
            if t_ev > self.t:
                self.model.advance(t_ev - self.t)
                self.t = t_ev
            while self._pending and self._pending[0][0] <= self.t + EPS:
                _, _, cmd = heapq.heappop(self._pending)
                self.model.command(np.array(cmd.theta_d[: self.n]), np.array(cmd.theta_dot_d[: self.n]))
                self.stats["commands_applied"] += 1
                self.rs485.write(encode_response(0x0000, 2 + 4 * cmd.n_joints, slave=DEFAULT_SLAVE))
                self.stats["responses_sent"] += 1
            if self.next_sample <= self.t + EPS:
                self._sample(self.next_sample)
                self.next_sample += self.p.feedback_period_s
            while self._tx and self._tx[0][0] <= self.t + EPS:
                t_due, _, fid, data = heapq.heappop(self._tx)
                self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
                self.frames_sent += 1
                if self.lateness is not None:  # (t_end is the wall clock's now: it is sent now)
                    self.lateness.add(t_due, t_end)
            if t_ev >= t_end - EPS and self.next_event() > t_end + EPS:
                return

    def _sample(self, t: float) -> None:
        self.stats["samples"] += 1
        pos, vel = self.model.measured()
        counter = self.counter
        self.counter = (self.counter + 1) % 16
        if in_windows(t, self.faults.feedback_outages):
            self.stats["outage_samples"] += 1
            return
        for j in range(self.n):
            status = DriveStatus.ENABLED | (DriveStatus.LIMIT if self.model.limited[j] else DriveStatus.NONE)
            fid, data = encode_joint_state(j, float(pos[j]), float(np.clip(vel[j], -32.0, 32.0)), status, counter)
            t_plan = t + self.p.feedback_latency_s + j * self.p.frame_s
            for t_send, payload in self.injector.apply(t_plan, data):
                heapq.heappush(self._tx, (t_send, self._seq, fid, payload))
                self._seq += 1

    def all_stats(self) -> dict[str, Any]:
        """The plant's counters; ``injected`` (summed into metrics.json ``injected_faults``) has the CAN
        faults and the feedback samples an outage window suppressed (each: no JointState frame of any joint)."""
        self.stats["frames_sent"] = self.frames_sent
        injected = {**self.injector.injected, "feedback_outage_samples": self.stats["outage_samples"]}
        return {"plant": dict(self.stats), "plant_modbus_reader": dict(self.reader.stats),
                "injected": injected, "rs485_link": link_stats(self.rs485), **timing_stats(self.lateness, self.scheduler)}


def plant_main(args: Any) -> int:
    """``lce-bench plant``: the plant emulator as its own process."""
    from ..config import load_scenario
    from .run import check_bench_joints
    from ..transports.can_bus import resolve_link
    from ..transports.serial_link import open_serial_option
    from . import sync
    from .emulator_process import serve_emulator
    from .faults import load_profile

    scenario = load_scenario(args.scenario, emulator=True)
    check_bench_joints(len(scenario.theta0_rad), scenario.source, "scenario.theta0_deg")  # DBC: joints 1..8
    link = resolve_link(args.link, args.channel, args.udp_port)
    faults = load_profile(args.faults)
    rs485 = open_serial_option(args.rs485, "--rs485", "rs485", rs485=True)  # the port first: the likelier mistake
    dt = args.dt
    ppid = os.getppid()
    made: list[PlantEmulator] = []

    def run(bus: can.BusABC) -> int:
        plant = PlantEmulator(np.array(scenario.theta0_rad), bus, rs485, DriveParams(), faults, t_start=-dt, dt=dt)
        made.append(plant)
        if args.start_delay:
            import time

            time.sleep(args.start_delay)  # test hook: a process slow to start (imports on a loaded machine)
        bus.send(sync.ack_message(sync.NODE_PLANT, sync.KIND_HELLO, 0, 0, 0))
        if args.clock == "lockstep":
            last_step = -1
            while True:
                s = sync.wait_sync(bus, ppid)
                if s is None:
                    return 3
                step, total = s
                if step == sync.STOP_STEP:
                    finish_input(plant, rs485, total, last_step * dt)
                    return 0
                if args.die_at_step is not None and step >= args.die_at_step:
                    os._exit(9)  # test hook: a crashed drive chain
                data = rs485.read_until_total(total, timeout=5.0)
                plant.receive(data, (step - 1) * dt)
                plant.advance(step * dt)
                last_step = step
                bus.send(sync.ack_message(sync.NODE_PLANT, sync.KIND_ACK, step, plant.frames_sent, rs485.tx_bytes))

        def advance(now: float) -> None:
            plant.receive(rs485.read(0.0), now - plant.wire_s)
            plant.advance(now)

        def stop(total: int) -> None:
            finish_input(plant, rs485, total, plant.t)

        epoch, code = (args.epoch, 0) if args.epoch is not None else sync.wait_epoch(bus, ppid)
        if epoch is None:
            return code
        # (frames later than the controller's wait for late feedback were missed by their tick)
        grace = LATE_FEEDBACK_GRACE_S if args.epoch_from_bus else 0.0
        plant.lateness = SendLateness(dt, grace)
        plant.scheduler = try_realtime_priority(EMULATOR_FIFO_PRIORITY)
        return sync.serve_realtime(bus, epoch, ppid, advance, plant.next_event, 0.001, on_stop=stop,
                                   alive_node=sync.NODE_PLANT if args.epoch_from_bus else None)

    return serve_emulator("plant", link, rs485, args.stats, run, lambda: made[0].all_stats() if made else None)


def finish_input(plant: PlantEmulator, rs485: ByteLink, total: int, t_sent: float) -> None:
    """End of run: read the harness's RS485 bytes up to ``total`` (what it wrote) and close the input.

    At the STOP frame in the emulator process, and at the last tick of the in-process
    bench (``run._finish_plant``), so that the plant's counters agree across links: the
    last command is written after the plant's last advance. Bytes that do not come within
    a second are left out; what did come is kept (it was read, and counted in rx_bytes).
    """
    data = b""
    try:
        data = rs485.read_until_total(total, timeout=1.0)
    except LinkTimeout as exc:
        data = exc.data + rs485.read(0.0)
    except (LinkClosed, OSError):
        pass
    plant.finish(data, t_sent)
