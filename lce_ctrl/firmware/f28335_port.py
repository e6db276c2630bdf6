"""The F28335 board port (``firmware/port/f28335``) on the host, against a register model.

The port cannot run here, but its logic can. Built with ``FW_PORT_REG_MODEL``, each of its
register accesses goes to ``firmware/port/f28335/model/f28335_model.c``, which gives the
registers the hardware's side effects (write-one-to-clear flags, FIFOs that count and pop,
the eCAN's acceptance of a frame into the highest-numbered matching mailbox). This module
builds that library with the application and a generated core, and plays the hardware's
side: frames into mailboxes, octets into SCI-A's receive FIFO, the line taking SCI-B's
octets, Timer 1's count, and the CPU taking each pending interrupt (:class:`PortModel`).

:func:`replay_on_port_model` plays a bench recording (:class:`.app_replay.AppRecording`)
through port and application. It must give the host library's digest: the port hands the
application the same frames and octets in the same order as the host HAL, and puts the same
command octets on the RS485 line.

What this does not show: that the register names, addresses and bit positions are right
for the silicon (the model is written from the F2833x reference guides, like the port), nor
any timing. The port's README says what to check on a board.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..core.cbuild import build_library
from .app_replay import TX_MAX, AppConfig, AppDigest, AppRecording, _counts, _Crc
from .binding import (CAN_STAT_KEYS, VISION_STAT_KEYS, FirmwareCore, TaskResult, _config_vectors, _init_args,
                      bind_signatures, config_problems)
from .build import FIRMWARE_DIR, FIRMWARE_FLAGS, firmware_sources

PORT_DIR = FIRMWARE_DIR / "port" / "f28335"
MODEL_DIR = PORT_DIR / "model"
#: the board's main (its own main(), an endless loop) is compiled only for a syntax check
BOARD_MAIN = "main_f28335.c"
#: interrupt lines of fw_model_pending / fw_model_dispatch
TINT0, ECAN0INTA, SCIRXINTA, SCITXINTB = 0, 1, 2, 3
SCI_FIFO = 16
STAT_KEYS = ("can_frames", "can_dropped", "can_overwritten", "sci_octets", "sci_dropped", "sci_fifo_overflows",
             "sci_errors", "rs485_frames", "rs485_refused", "rs485_de_timeouts", "ecan_config_timeouts")
#: FW_PORT_DE_GPIO (fw_port_f28335.h)
DE_GPIO = 20
#: the generated core's entry points in the port's library (binding._SIGS)
CORE_SIGNATURES = ("lce_core_step", "lce_core_init", "lce_core_n_inputs", "lce_core_n_outputs", "lce_core_n_state",
                   "lce_core_config_digest")

_U16, _U32 = ctypes.c_uint16, ctypes.c_uint32


def _regs(name: str, fields: str, kind: type) -> type:
    return type(name, (ctypes.Structure,), {"_fields_": [(f, kind) for f in fields.split()]})


EcanRegs = _regs("EcanRegs", "CANME CANMD CANTRS CANTRR CANTA CANAA CANRMP CANRML CANRFP CANGAM CANMC CANBTC "
                 "CANES CANTEC CANREC CANGIF0 CANGIM CANGIF1 CANMIM CANMIL CANOPC CANTIOC CANRIOC CANTSC "
                 "CANTOC CANTOS", _U32)
Mbox = _regs("Mbox", "MSGID MSGCTRL MDL MDH", _U32)
EcanMboxes = type("EcanMboxes", (ctypes.Structure,), {"_fields_": [(f"MBOX{k}", Mbox) for k in range(32)]})
SciRegs = _regs("SciRegs", "SCICCR SCICTL1 SCIHBAUD SCILBAUD SCICTL2 SCIRXST SCIRXEMU SCIRXBUF rsvd1 SCITXBUF "
                "SCIFFTX SCIFFRX SCIFFCT rsvd2 rsvd3 SCIPRI", _U16)
CpuTimerRegs = type("CpuTimerRegs", (ctypes.Structure,), {"_fields_": [
    ("TIM", _U32), ("PRD", _U32), ("TCR", _U16), ("rsvd1", _U16), ("TPR", _U16), ("TPRH", _U16)]})
GpioCtrlRegs = _regs("GpioCtrlRegs", "GPACTRL GPAQSEL1 GPAQSEL2 GPAMUX1 GPAMUX2 GPADIR GPAPUD", _U32)
GpioDataRegs = _regs("GpioDataRegs", "GPADAT GPASET GPACLEAR GPATOGGLE", _U32)
PieCtrlRegs = _regs("PieCtrlRegs", "PIECTRL PIEACK " + " ".join(f"PIEIER{g} PIEIFR{g}" for g in range(1, 13)), _U16)
SysCtrlRegs = type("SysCtrlRegs", (ctypes.Structure,), {"_fields_": [
    ("rsvd1", _U16), ("PLLSTS", _U16), ("rsvd2", _U16 * 8), ("HISPCP", _U16), ("LOSPCP", _U16)]})
_VEC = ctypes.c_void_p
#: the 128 PIE vectors (DSP2833x_PieVect.h), the port's four at their places
PieVectTable = type("PieVectTable", (ctypes.Structure,), {"_fields_": [
    ("before_tint0", _VEC * 38), ("TINT0", _VEC), ("before_scirxinta", _VEC * 57), ("SCIRXINTA", _VEC),
    ("scitxinta_scirxintb", _VEC * 2), ("SCITXINTB", _VEC), ("ECAN0INTA", _VEC), ("after_ecan0inta", _VEC * 27)]})


class ModelState(ctypes.Structure):
    """fw_model_state_t (f28335_model.h)."""

    _fields_ = [("eallow_violations", _U32), ("config_violations", _U32), ("tx_fifo_overflows", _U32),
                ("clear_while_sending", _U32), ("pie_acks", _U32 * 12), ("gpio_init_calls", _U32), ("ier_at_clock", _U16),
                ("intm_at_clock", _U16), ("intm", _U16), ("rml_hidden", _U32)]


def port_sources(core_sources: dict[str, str] | None = None) -> dict[str, str]:
    """file name -> text: firmware/src, the core (default firmware/generated), the port and its
    model, and the HAL-free host entry points (``fw_host_app.c``) for configuring and reading
    the application."""
    out = firmware_sources(core_sources, host=False)
    for folder in (PORT_DIR, MODEL_DIR):
        for p in sorted(folder.iterdir()):
            if p.suffix in (".c", ".h") and p.name != BOARD_MAIN:
                out[p.name] = p.read_text()
    for name in ("fw_host.h", "fw_host_app.c"):
        out[name] = (FIRMWARE_DIR / "host" / name).read_text()
    return out


def build_port_model(core_sources: dict[str, str] | None = None) -> Path:
    """Compile port + model + application + core for the host (strict flags, cached by content)."""
    return build_library(port_sources(core_sources), FIRMWARE_FLAGS + ("-DFW_PORT_REG_MODEL",))


class PortModel:
    """The port on the register model, with the hardware's side played from Python."""

    def __init__(self, core_sources: dict[str, str] | None = None) -> None:
        self.lib = ctypes.CDLL(str(build_port_model(core_sources)))
        lib = self.lib
        lib.fw_model_can_deliver.restype = ctypes.c_int16
        lib.fw_model_can_deliver.argtypes = [_U32, _U16, _U16, _U32, _U32]
        lib.fw_model_can_land_at_read.restype = lib.fw_model_can_land_at_access.restype = _U16
        lib.fw_model_can_landings_left.restype = lib.fw_model_can_disarm.restype = _U16
        lib.fw_model_can_land_at_read.argtypes = lib.fw_model_can_land_at_access.argtypes = [_U16, _U32, _U16, _U32,
                                                                                               _U32]
        lib.fw_model_can_deliver_at_read.argtypes = [_U16, _U16, _U32, _U16, _U32, _U32]
        lib.fw_model_sci_rx.restype = _U16
        lib.fw_model_sci_rx.argtypes = [ctypes.c_void_p, _U16]
        lib.fw_model_sci_tx_shift.restype = _U16
        lib.fw_model_sci_tx_shift.argtypes = [ctypes.c_void_p, _U16]
        lib.fw_model_set_shift_polls.argtypes = [_U16]
        lib.fw_model_set_time_us.argtypes = [_U32]
        lib.fw_model_pending.restype = lib.fw_model_dispatch.restype = _U16
        lib.fw_model_pending.argtypes = lib.fw_model_dispatch.argtypes = [_U16]
        lib.fw_model_state.restype = ctypes.POINTER(ModelState)
        lib.fw_port_stats.restype = ctypes.POINTER(_U32 * len(STAT_KEYS))
        lib.hal_can_read.restype = lib.hal_sci_read.restype = lib.hal_rs485_write.restype = _U16
        lib.hal_time_us.restype = _U32
        lib.fw_host_app_configure.restype = _U16
        for name in ("fw_host_status", "fw_host_app_stats"):
            getattr(lib, name).argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.fw_host_vectors.argtypes = [ctypes.c_void_p] * 3
        lib.fw_host_default_arm_gains.argtypes = [ctypes.c_void_p]
        lib.fw_host_n_arm_gains.restype = lib.fw_host_n_joints.restype = _U16
        lib.fw_port_rx_pending.restype = _U32
        bind_signatures(lib, CORE_SIGNATURES)
        lib.fw_host_app_configure.argtypes = [ctypes.c_void_p, ctypes.c_void_p, _U32, _U32, _U32, _U16, _U16]
        # the model's registers, read and written in place by the tests
        regs = (("ecan", EcanRegs, "ECanaRegs"), ("mbox", EcanMboxes, "ECanaMboxes"), ("scia", SciRegs, "SciaRegs"),
                ("scib", SciRegs, "ScibRegs"), ("timer0", CpuTimerRegs, "CpuTimer0Regs"),
                ("timer1", CpuTimerRegs, "CpuTimer1Regs"), ("gpio_ctrl", GpioCtrlRegs, "GpioCtrlRegs"),
                ("gpio", GpioDataRegs, "GpioDataRegs"), ("pie", PieCtrlRegs, "PieCtrlRegs"),
                ("sysctrl", SysCtrlRegs, "SysCtrlRegs"), ("vectors", PieVectTable, "PieVectTable"),
                ("ier", _U16, "IER"))
        for attr, kind, symbol in regs:
            setattr(self, attr, kind.in_dll(lib, symbol))
        self.line: list[int] = []   # octets SCI-B put on the RS485 line, in order

    # -- set-up -------------------------------------------------------------------------
    def power_on(self, config: AppConfig | None = None) -> int:
        """Reset the model, configure the application (``fw_app_init``; default: its defaults),
        then ``fw_port_init``: the FW_CFG_* code of the configuration."""
        if config is None:
            gains = np.zeros(self.lib.fw_host_n_arm_gains(), np.float32)
            self.lib.fw_host_default_arm_gains(gains.ctypes.data)
            return self.power_on_with(gains, np.zeros(self.lib.fw_host_n_joints(), np.float32),
                                      10000, 50000, 50000, 1, len(gains))
        return self.power_on_with(np.array(config.arm_gains_bits, np.uint32).view(np.float32),
                                  np.array(config.theta_park_bits, np.uint32).view(np.float32), config.outage_us,
                                  config.timeout_us, config.vision_timeout_us, config.slave, config.max_obstacles)

    def power_on_with(self, gains: np.ndarray, park: np.ndarray, outage_us: int, timeout_us: int,
                      vision_timeout_us: int, slave: int, max_obstacles: int) -> int:
        """:meth:`power_on` with the configuration's values (float32 arrays of the core's sizes)."""
        self.lib.fw_model_reset()
        self.line = []
        g, pk = np.ascontiguousarray(gains, np.float32), np.ascontiguousarray(park, np.float32)
        code = self.lib.fw_host_app_configure(g.ctypes.data, pk.ctypes.data, outage_us, timeout_us,
                                              vision_timeout_us, slave, max_obstacles)
        self.lib.fw_port_init()
        return int(code)

    # -- the hardware's side ------------------------------------------------------------
    def service(self, limit: int = 10000, shift: int = SCI_FIFO) -> int:
        """Take every pending receive / transmit interrupt until none is left (the CPU between
        tasks); the number taken. RS485 octets the SCI-B FIFO holds go on the line meanwhile,
        up to ``shift`` between two looks at the interrupts (1: the line is slow next to the CPU)."""
        taken = 0
        buf = np.zeros(SCI_FIFO, np.uint16)
        for _ in range(limit):
            ran = False
            for line in (ECAN0INTA, SCIRXINTA, SCITXINTB):
                if self.lib.fw_model_pending(line) and self.lib.fw_model_dispatch(line):
                    taken, ran = taken + 1, True
            n = self.lib.fw_model_sci_tx_shift(buf.ctypes.data, max(1, min(shift, SCI_FIFO)))
            self.line.extend(int(v) for v in buf[:n])
            if not ran and n == 0:
                return taken
        raise RuntimeError(f"interrupts still pending after {limit} rounds")

    def can_frame(self, fid: int, data: bytes, *, dlc: int | None = None, remote: bool = False) -> int:
        """A standard frame on the bus (DBO = 1: byte 0 in MDL bits 0..7): the mailbox that took
        it (-1: none) after its interrupt ran."""
        b = bytes(data[:8]) + bytes(8 - min(len(data), 8))
        k = int(self.lib.fw_model_can_deliver(fid, int(remote), len(data) if dlc is None else dlc,
                                              int.from_bytes(b[:4], "little"), int.from_bytes(b[4:], "little")))
        self.service()
        return k

    def land_at_reads(self, landings, *, every_access: bool = False) -> None:  # type: ignore[no-untyped-def]
        """Frames that land while the interrupt works on the mailboxes: ``(n, fid, mdl, mdh)`` each,
        the frame (dlc 8) arriving during the ``n``-th mailbox data-register read (MSGCTRL, MDL,
        MDH) from now (1 = the next), or with ``every_access`` the ``n``-th eCAN register access
        (any read or write, before it takes effect); several at one ``n`` land in the order given."""
        arm = self.lib.fw_model_can_land_at_access if every_access else self.lib.fw_model_can_land_at_read
        for n, fid, mdl, mdh in landings:
            if not arm(n, fid, 8, mdl, mdh):
                raise ValueError(f"landing at {n} not armed (0, or more than 64 armed)")

    def sci_octets(self, data: bytes, chunk: int = SCI_FIFO) -> None:
        """Octets on SCI-A's receive line, ``chunk`` at a time between two interrupts."""
        for i in range(0, len(data), chunk):
            part = np.frombuffer(bytes(data[i:i + chunk]), np.uint8).astype(np.uint16)
            self.lib.fw_model_sci_rx(part.ctypes.data, len(part))
            self.service()

    def task(self, t_us: int) -> bytes:
        """Timer 0's interrupt at ``t_us`` (Timer 1 reading it), then the RS485 line until the
        frame the task queued has left: its octets."""
        start = len(self.line)
        self.lib.fw_model_set_time_us(t_us & 0xFFFFFFFF)
        if not self.lib.fw_model_dispatch(TINT0):
            raise RuntimeError("the Timer 0 interrupt is masked (fw_port_init not run?)")
        self.service()
        return bytes(self.line[start:])

    # -- what the port and the model report ----------------------------------------------
    @property
    def de(self) -> bool:
        """The RS485 driver enable pin (GPADAT bit FW_PORT_DE_GPIO)."""
        return bool(self.gpio.GPADAT >> DE_GPIO & 1)

    def stats(self) -> dict[str, int]:
        return dict(zip(STAT_KEYS, (int(v) for v in self.lib.fw_port_stats().contents)))

    def model_state(self) -> ModelState:
        return self.lib.fw_model_state().contents


def replay_on_port_model(rec: AppRecording, port: PortModel | None = None) -> AppDigest:
    """Play ``rec`` through the port and the application on the register model; its digest.

    CAN frames go through the eCAN's acceptance: an extended or error frame, or one with an
    identifier no mailbox takes, never reaches the application here (on the host library it does
    and is counted), so only recordings without such frames give the host's digest. A remote
    frame of a joint's identifier is received like a data frame (MSGCTRL.RTR set), as on the
    host library and in :class:`PortFirmwareCore`."""
    port = port or PortModel(rec.core_sources)
    lib = port.lib
    port.power_on(rec.config)
    crc = _Crc()
    w8, c8 = np.zeros(8, np.uint16), np.zeros(8, np.uint32)
    vin = np.zeros(lib.lce_core_n_inputs(), np.float32)
    vout = np.zeros(lib.lce_core_n_outputs(), np.float32)
    vst = np.zeros(lib.lce_core_n_state(), np.float32)
    tasks = ran = tx_octets = 0
    for e in rec.events:
        if e[0] == "can":
            if e[2] & ~2 == 0:   # a standard data or remote frame (flags: extended 1, remote 2, error 4)
                port.can_frame(e[1], e[4], dlc=e[3], remote=bool(e[2] & 2))
        elif e[0] == "sci":
            port.sci_octets(e[1])
        else:
            out = port.task(e[1])
            lib.fw_host_status(w8.ctypes.data, c8.ctypes.data)
            lib.fw_host_vectors(vin.ctypes.data, vout.ctypes.data, vst.ctypes.data)
            if len(out) > TX_MAX or port.de:
                raise RuntimeError(f"task {tasks}: {len(out)} octets, driver enable {'on' if port.de else 'off'}")
            crc.task(int(w8[1]), out, bool(w8[0]), vin, vout)
            tasks, ran, tx_octets = tasks + 1, ran + int(w8[0]), tx_octets + len(out)
    can, vis = np.zeros(len(CAN_STAT_KEYS), np.uint32), np.zeros(len(VISION_STAT_KEYS), np.uint32)
    lib.fw_host_app_stats(can.ctypes.data, vis.ctypes.data)
    lib.fw_host_status(w8.ctypes.data, c8.ctypes.data)
    can_n, sci_n = _counts(rec.events)
    st = port.stats()
    return AppDigest(tasks, ran, int(c8[1]), tx_octets, can_n, sci_n, st["can_dropped"] + st["sci_dropped"],
                     crc.crc, tuple(int(v) for v in can), tuple(int(v) for v in vis), tuple(crc.tasks))


class PortFirmwareCore(FirmwareCore):
    """``--core f28335``: ``--core firmware`` with the F28335 board port in place of the host HAL.

    The bench's frames go into the model's mailboxes (the eCAN's acceptance: an extended or
    error frame, or an identifier no mailbox takes, never reaches the application and is
    counted as ``filtered_frames``), its octets into SCI-A's FIFO, each through the port's
    interrupt; a control task is Timer 0's interrupt, and its command comes off SCI-B's line.
    A run equals ``--core firmware`` byte for byte when no frame is filtered.
    """

    name = "f28335"

    def _load(self, sources: dict[str, str]) -> ctypes.CDLL:
        """The library the core runs: the firmware with the port on the register model (``self.port``)."""
        self.port = PortModel(sources)
        self.filtered_frames = 0
        return self.port.lib

    def attach(self, arm_gains, theta_park, outage_s: float, timeout_s: float, vision_timeout_s: float,  # type: ignore[no-untyped-def]
               max_obstacles: int, slave: int = 1) -> None:
        g, p = _config_vectors(self.lib, arm_gains, theta_park)
        us = lambda s: int(round(s * 1e6))  # noqa: E731
        code = self.port.power_on_with(g, p, *_init_args(us(outage_s), us(timeout_s), us(vision_timeout_s), slave,
                                                          max_obstacles))
        if code:
            raise ValueError("the firmware application refuses its configuration: " + "; ".join(config_problems(code)))
        self.filtered_frames = 0
        self.attached = True

    def can_rx(self, t: float, fid: int, data: bytes, *, extended: bool = False, remote: bool = False,
               error: bool = False) -> None:
        if extended or error or self.port.can_frame(fid, data, remote=remote) < 0:
            self.filtered_frames += 1

    def sci_rx(self, t: float, data: bytes) -> None:
        self.port.sci_octets(data)

    def control_task(self, t: float) -> TaskResult:
        tx = self.port.task(self.time_us(t))
        self.lib.fw_host_status(self._w8.ctypes.data, self._c8.ctypes.data)
        self.lib.fw_host_vectors(self._in.ctypes.data, self._out.ctypes.data, self._state.ctypes.data)
        return TaskResult(bool(self._w8[0]), int(self._w8[1]), tx, self._in.copy(), self._out.copy(),
                          int(self.lib.fw_port_rx_pending()))

    def stats(self) -> dict:  # type: ignore[override]
        can, vis = np.zeros(len(CAN_STAT_KEYS), np.uint32), np.zeros(len(VISION_STAT_KEYS), np.uint32)
        self.lib.fw_host_app_stats(can.ctypes.data, vis.ctypes.data)
        port = self.port.stats()
        return {"can_feedback": dict(zip(CAN_STAT_KEYS, (int(v) for v in can))),
                "vision": dict(zip(VISION_STAT_KEYS, (int(v) for v in vis))),
                "rx_dropped": port["can_dropped"] + port["sci_dropped"],
                "port_f28335": {**port, "filtered_frames": self.filtered_frames}}
