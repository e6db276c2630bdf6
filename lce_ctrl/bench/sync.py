"""Lockstep over a real bus: SYNC and ACK frames between the harness and emulator processes.

Only used when emulators run as separate processes (``--link udp``, or any link with
``--processes``) under the lockstep clock.  The harness is the time master:

* ``SYNC`` (id 0x080, controller -> emulators, like a CANopen SYNC): ``<II`` step k,
  RS485 bytes the controller has written so far (mod 2**32).  Step 0xFFFFFFFF = stop
  (its total too: the plant reads the last command before it writes its statistics).
  An emulator reads its serial input up to that total, advances to t_k = k dT and
  answers with:
* ``ACK`` (id 0x081, emulator -> controller): ``<BBHII``... packed into 8 bytes as
  node (1 plant, 2 vision), kind (0 ack, 1 hello, 2 error, 3 alive), step mod 65536, CAN frames it
  has sent so far mod 65536, serial bytes it has written so far mod 65536.
* ``ALIVE`` (an ACK frame of kind 3, realtime clock only, emulators started by ``lce-bench run``):
  every :data:`ALIVE_PERIOD_S` of wall time, step = a count mod 65536.  Under lockstep a stopped
  or stuck emulator shows as a missing ACK; on the wall clock nothing waits for it, so without
  these the run went on holding (no vision, or no feedback) to its end.
* ``EPOCH`` (id 0x082, controller -> emulators, realtime clock only): ``<d``, the
  ``time.monotonic()`` of bench t = 0, sent once every emulator has said hello.  The
  epoch is chosen then, not when the processes are started: one that took longer to
  start than a fixed margin would otherwise begin the run late, every tick up to the
  catch-up running back to back (and counted as deadline misses and holds).

The harness then reads the bus and its serial links until those totals are reached,
so every byte and frame of step k is in before the core runs, whatever the transport's
latency: the result is identical to the in-process lockstep.  These frames are bench
machinery, not part of the drive protocol: they are counted in the bus statistics and
kept out of ``can.log`` (which then equals the in-process log byte for byte).
"""

from __future__ import annotations

import os
import struct
import time
from typing import Callable
from dataclasses import dataclass

import can

SYNC_ID = 0x080
ACK_ID = 0x081
EPOCH_ID = 0x082
BENCH_IDS = frozenset((SYNC_ID, ACK_ID, EPOCH_ID))
STOP_STEP = 0xFFFFFFFF
NODE_PLANT, NODE_VISION = 1, 2
KIND_ACK, KIND_HELLO, KIND_ERROR, KIND_ALIVE = 0, 1, 2, 3
#: realtime: how often an emulator process of ``lce-bench run`` says it is alive (wall clock, s)
ALIVE_PERIOD_S = 0.1
NODE_NAMES = {NODE_PLANT: "plant", NODE_VISION: "vision"}


def node_names(nodes: set[int]) -> str:
    """``{1, 2}`` -> "the plant and vision emulators", for messages (the node numbers mean nothing to a user)."""
    names = [NODE_NAMES.get(n, f"node {n}") for n in sorted(nodes)]
    return f"the {' and '.join(names)} emulator{'s' if len(names) > 1 else ''}"


@dataclass(frozen=True)
class Ack:
    node: int
    kind: int
    step: int
    can_total: int
    serial_total: int


def sync_message(step: int, rs485_total: int) -> can.Message:
    return can.Message(arbitration_id=SYNC_ID, is_extended_id=False,
                       data=struct.pack("<II", step & 0xFFFFFFFF, rs485_total & 0xFFFFFFFF))


def parse_sync(msg: can.Message) -> tuple[int, int] | None:
    if msg.arbitration_id != SYNC_ID or msg.is_extended_id or len(msg.data) != 8:
        return None
    return struct.unpack("<II", bytes(msg.data))


def ack_message(node: int, kind: int, step: int, can_total: int, serial_total: int) -> can.Message:
    return can.Message(arbitration_id=ACK_ID, is_extended_id=False,
                       data=struct.pack("<BBHHH", node, kind, step & 0xFFFF, can_total & 0xFFFF,
                                        serial_total & 0xFFFF))


def parse_ack(msg: can.Message) -> Ack | None:
    if msg.arbitration_id != ACK_ID or msg.is_extended_id or len(msg.data) != 8:
        return None
    return Ack(*struct.unpack("<BBHHH", bytes(msg.data)))


def epoch_message(epoch: float) -> can.Message:
    return can.Message(arbitration_id=EPOCH_ID, is_extended_id=False, data=struct.pack("<d", epoch))


def parse_epoch(msg: can.Message) -> float | None:
    if msg.arbitration_id != EPOCH_ID or msg.is_extended_id or len(msg.data) != 8:
        return None
    return struct.unpack("<d", bytes(msg.data))[0]


def wait_epoch(bus: can.BusABC, parent_pid: int) -> tuple[float | None, int]:
    """Realtime over processes: (the EPOCH frame's epoch, 0); (None, 0) on a STOP first, (None, 3) once
    the parent died."""
    while True:
        msg = bus.recv(0.5)
        if msg is None:
            if os.getppid() != parent_pid:
                return None, 3
            continue
        epoch = parse_epoch(msg)
        if epoch is not None:
            return epoch, 0
        s = parse_sync(msg)
        if s is not None and s[0] == STOP_STEP:
            return None, 0


def unwrap16(current: int, low16: int) -> int:
    """The smallest total >= ``current`` whose low 16 bits are ``low16``."""
    return current + ((low16 - current) & 0xFFFF)


def serve_realtime(bus: can.BusABC, epoch: float, parent_pid: int, advance: Callable[[float], None],
                   next_event: Callable[[], float], max_wait_s: float,
                   on_stop: Callable[[int], None] | None = None, alive_node: int | None = None) -> int:
    """Run an emulator process on the wall clock: 0 on the harness's STOP, 3 if the parent died.

    ``advance(t)`` moves the emulator to bench time t (s since ``epoch`` on the
    monotonic clock); between events the loop sleeps at most ``max_wait_s``.
    ``on_stop(total)`` gets the STOP frame's RS485 total (the bytes the harness wrote).
    ``alive_node``: send an ALIVE frame as this node every :data:`ALIVE_PERIOD_S` (``lce-bench
    run``'s own processes; None for an emulator started alone, which then adds no bench frame
    but its HELLO to a real controller's bus).
    """
    beats = 0
    next_beat = time.monotonic()
    while True:
        if alive_node is not None and time.monotonic() >= next_beat:
            bus.send(ack_message(alive_node, KIND_ALIVE, beats, 0, 0))
            beats += 1
            next_beat = time.monotonic() + ALIVE_PERIOD_S
        advance(time.monotonic() - epoch)
        msg = bus.recv(0.0)
        while msg is not None:
            s = parse_sync(msg)
            if s is not None and s[0] == STOP_STEP:
                if on_stop is not None:
                    on_stop(s[1])
                return 0
            msg = bus.recv(0.0)
        if os.getppid() != parent_pid:
            return 3
        wait = min(next_event() - (time.monotonic() - epoch), max_wait_s)
        if wait > 0:
            time.sleep(wait)


def wait_sync(bus: can.BusABC, parent_pid: int) -> tuple[int, int] | None:
    """The next SYNC frame's (step, rs485_total) in lockstep, or None once the parent died."""
    while True:
        msg = bus.recv(0.5)
        if msg is None:
            if os.getppid() != parent_pid:
                return None
            continue
        s = parse_sync(msg)
        if s is not None:
            return s
