"""The controller side of the bench: decode, estimate, watch, step the core, command.

Per tick at bench time t (fixed step dT):

1. read everything that arrived: CAN JointState frames into the
   :class:`~lce_ctrl.protocols.can_feedback.FeedbackAssembler` (every frame also goes to
   ``can.log``), SCI bytes into the :class:`~lce_ctrl.protocols.vision_packet.VisionParser`,
   RS485 echoes into a :class:`~lce_ctrl.protocols.modbus_rtu.ModbusFrameReader`;
2. take the assembler's snapshot: fresh joints update their angle; a stale joint (a
   dropped or late frame) is predicted as its last angle plus the change of its command
   since that angle was measured (the drives track their commands; velocity
   extrapolation made the law's own speed estimates jump); vision packets update the pose and
   the Remark-2 velocity estimates (:mod:`.estimator`);
3. the watchdogs (:mod:`.watchdog`) decide the ``hold`` input;
4. ``core.step`` on the packed inputs (``sim.inputs.pack_inputs``);
5. the command (theta_cmd, theta_dot_cmd) goes out as one Modbus RTU frame.

Records: the simulator's :class:`~lce_ctrl.sim.record.Recorder` (joint angles as the
controller measured them, clearances against the scenario's true obstacles) plus one
bench row per tick (watchdog flags, data ages, counts).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, BinaryIO

import can
import numpy as np

from ..config.scenario import Scenario
from ..core import Core
from ..law.step import Law
from ..protocols.can_feedback import FeedbackAssembler
from ..protocols.modbus_rtu import DEFAULT_SLAVE, ModbusFrameReader, encode_command
from ..protocols.vision_packet import VisionParser
from ..sim.inputs import pack_inputs
from ..sim.record import Recorder
from ..sim.runner import arm_gains_for
from ..sim.world import World
from ..transports.serial_link import ByteLink
from . import sync
from .canlog import CanLog
from .estimator import VisionEstimate
from .faults import FaultProfile, SerialFaultInjector
from .watchdog import FLAG_BITS, WatchdogParams, judge

BENCH_COLUMNS = ("t_s", "hold", "bench_flags", "fresh_joints", "feedback_min_age_ms", "feedback_max_age_ms",
                 "vision_age_ms", "can_frames", "vision_packets", "echoes", "compute_ms")


class BenchStalled(RuntimeError):
    """An emulator stopped answering (lockstep)."""


@dataclass
class Captures:
    rs485_tx: BinaryIO
    rs485_rx: BinaryIO
    sci_rx: BinaryIO

    def close(self) -> None:
        for f in (self.rs485_tx, self.rs485_rx, self.sci_rx):
            if not f.closed:
                f.flush()
                f.close()


@dataclass
class Harness:
    law: Law
    core: Core
    scenario: Scenario
    bus: can.BusABC
    rs485: ByteLink
    sci: ByteLink
    canlog: CanLog
    captures: Captures
    faults: FaultProfile
    watchdog: WatchdogParams = field(default_factory=WatchdogParams)
    rec: Recorder = field(init=False)
    rows: list[tuple] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        cfg = self.law.cfg
        self.n = cfg.n_joints
        self.dt = cfg.dt_s
        self.asm = FeedbackAssembler(self.n)
        self.vparser = VisionParser(max_obstacles=cfg.max_obstacles)
        self.echo = ModbusFrameReader(role="response", slaves={DEFAULT_SLAVE})
        self.rs485_faults = SerialFaultInjector(self.faults, "rs485")
        self.est = VisionEstimate()
        self.world = World(self.scenario, self.dt)
        self.gains = arm_gains_for(cfg, self.scenario)
        self.state = np.zeros(self.law.state.size, dtype=self.core.dtype)
        self.rec = Recorder(self.law)
        self.joint_rx: list[float | None] = [None] * self.n
        self.joint_pos = np.zeros(self.n)
        self.joint_vel = np.zeros(self.n)
        self.last_cmd = np.array(self.scenario.theta0_rad, dtype=float)
        self.joint_ref_cmd = self.last_cmd.copy()
        self.seq = 0
        self.can_rx = 0  # JointState (non-bench) frames received
        self.can_foreign = 0  # of those, frames the emulator did not send (lockstep totals)
        self.can_emulator = 0  # frames the emulator had sent at the last lockstep drain (its until_total)
        self.acks: list[sync.Ack] = []
        self.bus_stats: dict[str, Any] = {"rx_frames": 0, "rx_bench_frames": 0, "tx_sync_frames": 0,
                                          "rx_foreign_frames": 0, "rx_by_id": {}}
        self.holds = 0
        # realtime over processes (wait_late_feedback): ticks that found no feedback and waited,
        # those at which it then came, the longest wait
        self.late_feedback: dict[str, Any] = {"waits": 0, "recovered": 0, "wait_ms_max": 0.0}
        self.no_feedback_ticks = 0
        self._tick_vision = 0
        self._fresh_since = [False] * self.n
        self.stale_joint_ticks = 0
        self._tick_frames = 0
        self._tick_echo = 0
        self._slot_theta = self.law.outputs.slice("theta_cmd")
        self._slot_dot = self.law.outputs.slice("theta_dot_cmd")
        # a core with raw I/O (--core firmware) gets every received CAN frame and SCI octet
        # and produces the RS485 octets itself; the Python decoding above keeps running as
        # the bench's monitor (records, bench.csv) and is checked against it every tick
        self.fw = self.core if getattr(self.core, "raw_io", False) else None
        self.fw_mismatch = {"inputs": 0, "ran": 0}
        if self.fw is not None:
            self.fw.attach(self.gains, self.last_cmd, self.watchdog.feedback_outage_s,
                           self.watchdog.feedback_timeout_s, self.watchdog.vision_timeout_s, cfg.max_obstacles)

    # -- input ------------------------------------------------------------------
    def _on_frame(self, t_log: float, msg: can.Message) -> None:
        fid = msg.arbitration_id
        if fid in sync.BENCH_IDS and not msg.is_extended_id:
            self.bus_stats["rx_bench_frames"] += 1
            ack = sync.parse_ack(msg)
            if ack is not None:
                self.acks.append(ack)
            return
        self.can_rx += 1
        self._tick_frames += 1
        self.bus_stats["rx_frames"] += 1
        key = f"0x{fid:03X}"
        self.bus_stats["rx_by_id"][key] = self.bus_stats["rx_by_id"].get(key, 0) + 1
        self.canlog.write(t_log, fid, bytes(msg.data), extended=bool(msg.is_extended_id),
                          remote=bool(msg.is_remote_frame), error=bool(msg.is_error_frame), dlc=int(msg.dlc))
        if self.fw is not None:
            self.fw.can_rx(t_log, fid, bytes(msg.data), extended=bool(msg.is_extended_id),
                           remote=bool(msg.is_remote_frame), error=bool(msg.is_error_frame))
        vec = self.asm.feed_message(msg)
        if vec is not None:
            # feed() hands out a complete vector and clears the assembler's fresh flags:
            # remember them for the tick (snapshot() reports only what came after)
            self._fresh_since = [a or b for a, b in zip(self._fresh_since, vec.fresh)]

    def drain_can(self, t_log: float, until_total: int | None = None, timeout: float = 5.0) -> None:
        """Read CAN frames: everything available, or until ``until_total`` data frames arrived."""
        if until_total is None:
            msg = self.bus.recv(0.0)
            while msg is not None:
                self._on_frame(t_log, msg)
                msg = self.bus.recv(0.0)
            return
        # frames from another node (socketcan is a shared bus: cansend, a second tool) are not in
        # the emulator's total: without this they would end a drain early and leave one of its
        # frames for the next tick, delaying that joint by a period for the rest of the run
        target = until_total + self.can_foreign
        deadline = time.monotonic() + timeout
        while self.can_rx < target:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BenchStalled(f"CAN: {target - self.can_rx} frames missing after {timeout} s")
            msg = self.bus.recv(min(left, 0.05))
            if msg is not None:
                self._on_frame(t_log, msg)
        msg = self.bus.recv(0.0)  # whatever is queued already (nothing, unless a foreign frame came in)
        while msg is not None:
            self._on_frame(t_log, msg)
            msg = self.bus.recv(0.0)
        self.can_emulator = until_total
        self.can_foreign = self.can_rx - until_total
        self.bus_stats["rx_foreign_frames"] = self.can_foreign

    def emulator_can_total(self, low16: int) -> int:
        """The emulator's full frame total from the low 16 bits of its ACK.

        Unwrapped against its own total at the last drain, not against ``can_rx``: frames
        read while waiting for the ACK (:meth:`wait_acks`) may include foreign ones, and
        ``can_rx - can_foreign`` would then be ahead of the emulator and unwrap to the next
        65536 boundary.
        """
        return sync.unwrap16(self.can_emulator, low16)

    def wait_late_feedback(self, now: Any, until: float, batch_s: float = 0.001) -> float:
        """Realtime, emulators in other processes: tolerate feedback that is a little late.

        If no joint has reported since the last tick, wait (up to bench time ``until``) for the
        first frame, then up to ``batch_s`` for the rest of its batch (all joints are sent
        together).  The emulator processes share the CPU with this loop and their frames can
        arrive a few ms after the tick; without this such a tick looks like a feedback outage
        and holds.  A real outage only costs the wait.  Returns the time waited (s; 0 if
        feedback was there).  ``now()`` is bench time; frames are logged at their arrival.
        """
        if any(a or b for a, b in zip(self.asm.pending_fresh, self._fresh_since)):
            return 0.0
        t0 = now()
        first: float | None = None
        while True:
            fresh = [a or b for a, b in zip(self.asm.pending_fresh, self._fresh_since)]
            t = now()
            if first is None and any(fresh):
                first = t
            if all(fresh):
                break
            limit = until if first is None else min(until, first + batch_s)
            if t >= limit:
                break
            msg = self.bus.recv(min(limit - t, 0.0005))
            if msg is not None:
                self._on_frame(now(), msg)
        waited = now() - t0
        lf = self.late_feedback
        lf["waits"] += 1
        lf["recovered"] += int(first is not None)
        lf["wait_ms_max"] = max(lf["wait_ms_max"], 1e3 * waited)
        return waited

    def wait_acks(self, step: int, nodes: set[int], timeout: float, alive: Any = None) -> dict[int, sync.Ack]:
        """Lockstep across processes: collect the ACK of ``step`` from every node."""
        got: dict[int, sync.Ack] = {}
        deadline = time.monotonic() + timeout
        while True:
            for a in self.acks:
                if a.kind == sync.KIND_ACK and a.step == step & 0xFFFF:
                    got[a.node] = a
            self.acks = [a for a in self.acks if a.node not in got]
            if nodes <= set(got):
                return got
            if alive is not None:
                alive()
            left = deadline - time.monotonic()
            if left <= 0:
                missing = nodes - set(got)
                raise BenchStalled(f"no answer (ACK) to step {step} from {sync.node_names(missing)} within "
                                   f"{timeout} s: stopped or stuck (see "
                                   f"{', '.join(sync.NODE_NAMES.get(n, str(n)) + '.stderr' for n in sorted(missing))})")
            msg = self.bus.recv(min(left, 0.05))
            if msg is not None:
                self._on_frame(step * self.dt, msg)

    def read_serial(self, t: float, sci_total: int | None = None, rs485_total: int | None = None,
                    timeout: float = 5.0) -> None:
        if sci_total is None:
            data = self.sci.read(0.0)
        else:
            data = self.sci.read_until_total(sci_total, timeout)
        if data:
            self.captures.sci_rx.write(data)
            if self.fw is not None:
                self.fw.sci_rx(t, data)
            for frame in self.vparser.feed(data):
                self.est.update(frame, t)
                self._tick_vision += 1
        if rs485_total is None:
            data = self.rs485.read(0.0)
        else:
            data = self.rs485.read_until_total(rs485_total, timeout)
        if data:
            self.captures.rs485_rx.write(data)
            self._tick_echo += len(self.echo.feed(data))

    # -- the step ---------------------------------------------------------------
    def tick(self, t: float) -> None:
        c0 = time.perf_counter()
        fw = self.fw.control_task(t) if self.fw is not None else None
        snap = self.asm.snapshot()
        fresh = [False] * self.n
        since, self._fresh_since = self._fresh_since, [False] * self.n
        if snap is not None:
            for j in range(self.n):
                if snap.fresh[j] or since[j] or self.joint_rx[j] is None:
                    fresh[j] = snap.fresh[j] or since[j]
                    self.joint_rx[j] = t
                    self.joint_pos[j] = snap.position[j]
                    self.joint_vel[j] = snap.velocity[j]
                    self.joint_ref_cmd[j] = self.last_cmd[j]
        self.stale_joint_ticks += self.n - sum(fresh)
        vision_fresh = self._tick_vision > 0
        v = judge(self.watchdog, t, self.joint_rx, fresh, self.est.t_rx, vision_fresh)
        ages = [t - r for r in self.joint_rx if r is not None]
        row_common = (int(v.hold), v.flags, sum(fresh),
                      1e3 * min(ages) if ages else "", 1e3 * max(ages) if ages else "",
                      1e3 * (t - self.est.t_rx) if self.est.t_rx is not None else "",
                      self._tick_frames, self._tick_vision, self._tick_echo)
        self._tick_frames = self._tick_vision = self._tick_echo = 0
        if any(r is None for r in self.joint_rx):
            # never command before the drives have reported once (the arm stays where it is)
            self.no_feedback_ticks += 1
            if fw is not None and fw.ran:
                self.fw_mismatch["ran"] += 1
            self.rows.append((t,) + row_common + (1e3 * (time.perf_counter() - c0),))
            return
        # a stale joint: its last angle plus the motion commanded since it was measured, in
        # float32 and in the firmware's order (fw_app.c), so both cores get the same bits
        f32 = np.float32
        predicted = (self.joint_pos.astype(f32) + (self.last_cmd.astype(f32) - self.joint_ref_cmd.astype(f32)))
        theta = np.where(fresh, self.joint_pos, predicted.astype(float))
        self.holds += int(v.hold)
        u = pack_inputs(self.law.inputs, theta, self.est.object_pose, self.est.object_velocity,
                        self.est.obstacles[: self.law.cfg.max_obstacles], self.gains, hold=v.hold,
                        dtype=self.core.dtype)
        if fw is not None:
            out, frame = fw.outputs, fw.tx
            self.fw_mismatch["ran"] += int(not fw.ran)
            self.fw_mismatch["inputs"] += int(not np.array_equal(fw.inputs.view(np.uint32),
                                                                 np.asarray(u, dtype=np.float32).view(np.uint32)))
        else:
            out, self.state = self.core.step(u, self.state)
            frame = encode_command(out[self._slot_theta], out[self._slot_dot], self.seq)
        self.last_cmd = np.array(out[self._slot_theta], dtype=float)
        self.seq = (self.seq + 1) & 0xFFFF
        frame = self.rs485_faults.apply(frame)
        self.rs485.write(frame)
        self.captures.rs485_tx.write(frame)
        obs = self.world.obstacles(t)
        self.rec.add(t, theta, out, self.world.object_pose(t), [(o.pos, o.radius) for o in obs])
        self.rows.append((t,) + row_common + (1e3 * (time.perf_counter() - c0),))

    def parser_stats(self) -> dict[str, Any]:
        stats = {"can_feedback": dict(self.asm.stats), "harness": {"stale_joint_ticks": self.stale_joint_ticks}, "vision": dict(self.vparser.stats),
                 "modbus_echo": dict(self.echo.stats)}
        if self.fw is not None:
            stats["firmware"] = {**self.fw.stats(), "status": self.fw.status(), "mismatch": dict(self.fw_mismatch)}
        return stats

    def injected(self) -> dict[str, int]:
        return dict(self.rs485_faults.injected)


def hold_flag_bit() -> int:
    return FLAG_BITS["hold"]
