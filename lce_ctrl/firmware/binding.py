"""ctypes binding of the host firmware library (``firmware/`` + host HAL + core).

:class:`FirmwareLib` exposes the C codecs one message at a time (for the property
tests against the Python codecs) and the fuzz loop.  :class:`FirmwareCore` is the
bench core ``firmware``: the harness hands it every CAN frame and every SCI octet it
receives (:meth:`FirmwareCore.can_rx`, :meth:`FirmwareCore.sci_rx`), calls
:meth:`FirmwareCore.control_task` once per tick and sends the RS485 octets the firmware
transmitted.  Received data waits in the host HAL's queues (the target port's receive
buffers) until the control task drains it, as on the target.  Octet buffers are ``uint16`` arrays, as on the C28x.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.cbuild import CoreBuildError
from .build import build_firmware

U16, U32, I32, F32 = np.uint16, np.uint32, np.int32, np.float32
VP = ctypes.c_void_p
CAN_STAT_KEYS = ("frames", "accepted", "ignored_id", "joint_out_of_range", "bad_length", "bad_frame", "repeated",
                 "skipped", "missed_frames", "superseded", "vectors", "snapshots", "stale")
VISION_STAT_KEYS = ("frames_ok", "bad_length", "bad_crc", "out_of_range", "truncated", "garbage_bytes", "seq_gaps")
FUZZ_KEYS = ("streams", "octets", "vision_accepted", "vision_violations", "modbus_frames", "modbus_accepted",
             "modbus_violations", "can_frames", "can_accepted", "can_violations", "resync_sent", "resync_lost",
             "resync_shadowed")
CAN_RESULTS = {0: "ok", 1: "not_ours", 2: "bad_length", 3: "bad_frame"}
MB_RESULTS = {0: "ok", 1: "length", 2: "crc", 3: "field", 4: "exception"}
FLAG_EXT, FLAG_RTR, FLAG_ERR = 1, 2, 4

#: fw_app.h's FW_CFG_* bits: what fw_app_init found wrong in its configuration
CONFIG_PROBLEMS = {0x0001: "slave outside 1..247 (every command would fail to encode)",
                   0x0002: "max_obstacles above the core's obstacle slots (clamped to them)",
                   0x0004: "a watchdog limit of 0 us (every task would hold)",
                   0x0008: "an arm gain negative, NaN or infinite",
                   0x0010: "a park angle NaN or infinite"}


def _init_args(outage_us: int, timeout_us: int, vision_timeout_us: int, slave: int, max_obstacles: int) -> tuple:
    """fw_host_app_init's integer arguments, each checked against its C type (uint32_t, uint16_t):
    ctypes would wrap one beyond it (a slave of 65537 became 1, a timeout of 2^32 us 0) unseen."""
    for name, v, bits in (("outage_us", outage_us, 32), ("timeout_us", timeout_us, 32),
                          ("vision_timeout_us", vision_timeout_us, 32), ("slave", slave, 16),
                          ("max_obstacles", max_obstacles, 16)):
        if not 0 <= int(v) < (1 << bits):
            raise ValueError(f"fw_app_init: {name} = {v} does not fit the firmware's uint{bits}_t")
    return int(outage_us), int(timeout_us), int(vision_timeout_us), int(slave), int(max_obstacles)


def _config_vectors(lib, arm_gains, theta_park) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """float32 arm gains and park angles of the lengths fw_host_app_init reads (zeros when None):
    a shorter array would be read past its end in C."""
    n_gains = int(lib.fw_host_n_arm_gains())
    n_joints = int(lib.fw_host_n_joints())
    out = []
    for name, v, n in (("arm_gains", arm_gains, n_gains), ("theta_park", theta_park, n_joints)):
        a = np.ascontiguousarray(np.zeros(n) if v is None else v, F32).reshape(-1)
        if a.size != n:
            raise ValueError(f"firmware configuration: {name} has {a.size} values; the exported core takes {n}")
        out.append(a)
    return out[0], out[1]


def config_problems(code: int) -> list[str]:
    """The problems ``fw_app_init``'s return value names (empty for 0)."""
    return [text for bit, text in CONFIG_PROBLEMS.items() if code & bit] + (
        [f"unknown problem bits 0x{code & ~sum(CONFIG_PROBLEMS):04x}"] if code & ~sum(CONFIG_PROBLEMS) else [])


_SIGS = {
    "fw_host_hal_reset": ([], None), "fw_host_set_time_us": ([ctypes.c_uint32], None),
    "fw_host_set_time_step_us": ([ctypes.c_uint32], None),
    "fw_host_dropped": ([], ctypes.c_uint32), "fw_host_rx_pending": ([], ctypes.c_uint32),
    "fw_host_can_push": ([ctypes.c_uint32, ctypes.c_uint16, ctypes.c_uint16, VP], ctypes.c_uint16),
    "fw_host_sci_push": ([VP, ctypes.c_uint16], ctypes.c_uint16),
    "fw_host_rs485_take": ([VP, ctypes.c_uint16], ctypes.c_uint16),
    "fw_host_app_init": ([VP, VP, ctypes.c_uint32, ctypes.c_uint32, ctypes.c_uint32, ctypes.c_uint16,
                          ctypes.c_uint16], ctypes.c_uint16),
    "fw_host_task": ([], None), "fw_host_default_arm_gains": ([VP], ctypes.c_uint16),
    "fw_host_n_joints": ([], ctypes.c_uint16), "fw_host_n_arm_gains": ([], ctypes.c_uint16), "fw_host_nest_task_at_can_read": ([ctypes.c_uint16], None),
    "fw_host_crc_updates": ([], ctypes.c_uint32), "fw_host_flush_denormals": ([ctypes.c_uint16], ctypes.c_uint16),
    "fw_host_status": ([VP, VP], None), "fw_host_core_faults": ([VP], ctypes.c_uint16),
    "fw_host_poke_state": ([ctypes.c_uint16, ctypes.c_float], None), "fw_host_vectors": ([VP, VP, VP], None),
    "fw_host_app_stats": ([VP, VP], None), "fw_host_vision_estimate": ([VP, VP, VP], ctypes.c_uint16),
    "fw_host_can_decode": ([ctypes.c_uint32, ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_uint32,
                            VP, VP, VP], ctypes.c_uint16),
    "fw_host_can_encode": ([ctypes.c_uint16, ctypes.c_int32, ctypes.c_int16, ctypes.c_uint16, ctypes.c_uint16, VP],
                           ctypes.c_uint16),
    "fw_host_mb_encode": ([VP, VP, ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint16, VP], ctypes.c_uint16),
    "fw_host_mb_decode": ([VP, ctypes.c_uint16, VP, VP, VP], ctypes.c_uint16),
    "fw_host_mb_decode_response": ([VP, ctypes.c_uint16, VP], ctypes.c_uint16),
    "fw_host_mb_encode_response": ([ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint16, VP], ctypes.c_uint16),
    "fw_host_vis_encode": ([ctypes.c_uint16, ctypes.c_uint32, VP, ctypes.c_uint16, VP, VP], ctypes.c_uint16),
    "fw_host_asm_reset": ([ctypes.c_uint16], None),
    "fw_host_asm_feed": ([ctypes.c_uint32, ctypes.c_uint16, ctypes.c_uint16, VP], ctypes.c_uint16),
    "fw_host_asm_snapshot": ([VP, VP], ctypes.c_uint16),
    "fw_host_asm_stats": ([VP], None),
    "fw_host_vis_reset": ([ctypes.c_uint16], None),
    "fw_host_vis_feed": ([VP, ctypes.c_uint32, ctypes.c_uint32, VP, VP, VP, VP, VP, VP], ctypes.c_uint32),
    "fw_host_vis_stats": ([VP], None),
    "fw_fuzz_run": ([ctypes.c_uint32, ctypes.c_uint32, VP], ctypes.c_uint32),
    "lce_core_step": ([VP, VP, VP, VP], None), "lce_core_init": ([VP], None),
    "lce_core_config_digest": ([], ctypes.c_char_p),
    "lce_core_n_inputs": ([], ctypes.c_uint16), "lce_core_n_outputs": ([], ctypes.c_uint16),
    "lce_core_n_state": ([], ctypes.c_uint16),
}


def _octets(data: bytes | bytearray) -> np.ndarray:
    return np.frombuffer(bytes(data), dtype=np.uint8).astype(U16)


def _p(a: np.ndarray) -> int:
    return a.ctypes.data


def _status(w: np.ndarray, c: np.ndarray) -> dict[str, int]:
    return {"ran_core": int(w[0]), "flags": int(w[1]), "tx_len": int(w[2]), "seq": int(w[3]),
            "tasks": int(c[0]), "holds": int(c[1]), "no_feedback_tasks": int(c[2]), "vision_frames": int(c[3]),
            "reentries": int(c[4]), "encode_failures": int(c[5]), "tx_overflows": int(c[6]),
            "drive_fault_tasks": int(c[7]), "rx_frames": int(w[4]), "rx_octets": int(w[5]), "crc_checks": int(w[6]),
            "parse_steps": int(w[7])}


@dataclass
class VisionOut:
    seq: int
    timestamp_us: int
    x: float
    y: float
    phi: float
    obstacles: tuple[tuple[float, float, float], ...]
    end: int  # index of the octet that completed the packet


def bind_signatures(lib: ctypes.CDLL, names: tuple[str, ...] | None = None) -> None:
    """Give ``lib``'s entry points their C signatures (_SIGS; ``names``: only these): without them
    ctypes would pass a pointer as a 32-bit int."""
    for name in names if names is not None else tuple(_SIGS):
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = _SIGS[name]


class FirmwareLib:
    """The host firmware library (built from ``core_sources``, default firmware/generated)."""

    def __init__(self, core_sources: dict[str, str] | None = None, path: Path | None = None) -> None:
        self.path = path or build_firmware(core_sources)
        try:
            self.lib = ctypes.CDLL(str(self.path))
            bind_signatures(self.lib)
        except (OSError, AttributeError) as exc:
            raise CoreBuildError(f"cannot load the firmware library {self.path}: {exc}") from exc

    # -- CAN ----------------------------------------------------------------------
    def can_decode(self, fid: int, data: bytes, flags: int = 0) -> tuple[str, dict | None]:
        b = bytes(data) + bytes(8 - min(len(data), 8))
        mdl, mdh = int.from_bytes(b[0:4], "little"), int.from_bytes(b[4:8], "little")
        raw, sc, pv = np.zeros(2, I32), np.zeros(3, U16), np.zeros(2, F32)
        r = self.lib.fw_host_can_decode(fid, flags, len(data), mdl, mdh, _p(raw), _p(sc), _p(pv))
        if r != 0:
            return CAN_RESULTS[r], None
        return "ok", {"joint": int(sc[2]), "position_raw": int(raw[0]), "velocity_raw": int(raw[1]),
                      "status": int(sc[0]), "counter": int(sc[1]), "position": pv[0], "velocity": pv[1]}

    def can_encode(self, joint: int, position_raw: int, velocity_raw: int, status: int,
                   counter: int) -> tuple[int, bytes] | None:
        out = np.zeros(3, U32)
        if self.lib.fw_host_can_encode(joint, position_raw, velocity_raw, status, counter, _p(out)) != 0:
            return None
        return int(out[2]), int(out[0]).to_bytes(4, "little") + int(out[1]).to_bytes(4, "little")

    def asm_reset(self, n_joints: int = 7) -> None:
        self.lib.fw_host_asm_reset(n_joints)

    def asm_feed(self, fid: int, data: bytes, flags: int = 0) -> bool:
        d = _octets(data[:8]) if len(data) else np.zeros(1, U16)
        return bool(self.lib.fw_host_asm_feed(fid, flags, len(data), _p(d)))

    def asm_snapshot(self, n_joints: int = 7) -> tuple[bool, list[bool], np.ndarray]:
        fresh, pos = np.zeros(8, U16), np.zeros(8, F32)
        ok = bool(self.lib.fw_host_asm_snapshot(_p(fresh), _p(pos)))
        return ok, [bool(f) for f in fresh[:n_joints]], pos[:n_joints].copy()

    def asm_stats(self) -> dict[str, int]:
        s = np.zeros(13, U32)
        self.lib.fw_host_asm_stats(_p(s))
        return dict(zip(CAN_STAT_KEYS, (int(v) for v in s)))

    # -- Modbus -------------------------------------------------------------------
    def mb_encode(self, theta, theta_dot, seq: int, slave: int = 1) -> bytes | None:
        th, dth = np.ascontiguousarray(theta, F32), np.ascontiguousarray(theta_dot, F32)
        out = np.zeros(80, U16)
        n = self.lib.fw_host_mb_encode(_p(th), _p(dth), len(th), seq & 0xFFFF, slave, _p(out))
        return bytes(out[:n].astype(np.uint8)) if n else None

    def mb_decode(self, frame: bytes) -> tuple[str, dict | None]:
        f = _octets(frame) if frame else np.zeros(1, U16)
        ssn, th, dth = np.zeros(3, U16), np.zeros(8, F32), np.zeros(8, F32)
        r = self.lib.fw_host_mb_decode(_p(f), min(len(frame), 0xFFFF), _p(ssn), _p(th), _p(dth))
        if r != 0:
            return MB_RESULTS[r], None
        n = int(ssn[2])
        return "ok", {"slave": int(ssn[0]), "seq": int(ssn[1]), "theta_d": th[:n].copy(),
                      "theta_dot_d": dth[:n].copy()}

    def mb_encode_response(self, address: int, count: int, slave: int = 1) -> bytes | None:
        """The slave's normal 0x10 response (``fw_mb_encode_response``), or None if refused."""
        out = np.zeros(16, U16)
        n = self.lib.fw_host_mb_encode_response(address & 0xFFFF, count & 0xFFFF, slave & 0xFFFF, _p(out))
        return bytes(out[:n].astype(np.uint8)) if n else None

    def mb_decode_response(self, frame: bytes) -> tuple[str, tuple[int, int, int, int]]:
        f = _octets(frame) if frame else np.zeros(1, U16)
        w = np.zeros(4, U16)
        r = self.lib.fw_host_mb_decode_response(_p(f), min(len(frame), 0xFFFF), _p(w))
        return MB_RESULTS[r], tuple(int(v) for v in w)  # type: ignore[return-value]

    # -- vision -------------------------------------------------------------------
    def vis_encode(self, seq: int, ts: int, pose, obstacles) -> bytes:
        p = np.ascontiguousarray(pose, F32)
        o = np.ascontiguousarray(np.asarray(obstacles, dtype=F32).reshape(-1), F32)
        if o.size == 0:
            o = np.zeros(1, F32)
        out = np.zeros(256, U16)
        n = self.lib.fw_host_vis_encode(seq, ts, _p(p), len(obstacles), _p(o), _p(out))
        return bytes(out[:n].astype(np.uint8))

    def vis_reset(self, max_obstacles: int = 4) -> None:
        self.lib.fw_host_vis_reset(max_obstacles)

    def vis_feed(self, data: bytes, max_frames: int = 4096) -> list[VisionOut]:
        d = _octets(data) if data else np.zeros(1, U16)
        seq, ts, ends = np.zeros(max_frames, U16), np.zeros(max_frames, U32), np.zeros(max_frames, U32)
        pose, nobs = np.zeros(3 * max_frames, F32), np.zeros(max_frames, U16)
        obs = np.zeros(57 * max_frames, F32)
        n = self.lib.fw_host_vis_feed(_p(d), len(data), max_frames, _p(seq), _p(ts), _p(pose), _p(nobs),
                                      _p(obs), _p(ends))
        if n > max_frames:
            raise ValueError(f"{n} frames, raise max_frames")
        return [VisionOut(int(seq[k]), int(ts[k]), float(pose[3 * k]), float(pose[3 * k + 1]),
                          float(pose[3 * k + 2]),
                          tuple(tuple(float(v) for v in obs[57 * k + 3 * j: 57 * k + 3 * j + 3])
                                for j in range(int(nobs[k]))), int(ends[k]))
                for k in range(n)]

    def flush_denormals(self, on: bool) -> bool:
        """Subnormals as zero in this thread's FPU (the C28x FPU32's arithmetic), or IEEE again;
        False if the host cannot (then nothing changed).  Tests only: switch it off again."""
        return bool(self.lib.fw_host_flush_denormals(1 if on else 0))

    def vis_stats(self) -> dict[str, int]:
        s = np.zeros(7, U32)
        self.lib.fw_host_vis_stats(_p(s))
        return dict(zip(VISION_STAT_KEYS, (int(v) for v in s)))

    # -- the application on the host HAL (tests) -----------------------------------
    def app_init(self, *, arm_gains=None, theta_park=None, outage_us: int = 10000, timeout_us: int = 50000,
                 vision_timeout_us: int = 50000, slave: int = 1, max_obstacles: int = 4) -> int:
        """``fw_app_init`` with a fresh host HAL (queues empty, clock 0, constant); its FW_CFG_* code
        (0: the configuration is sound; :func:`config_problems` names the bits)."""
        g, p = _config_vectors(self.lib, arm_gains, theta_park)
        return int(self.lib.fw_host_app_init(_p(g), _p(p), *_init_args(outage_us, timeout_us, vision_timeout_us,
                                                                        slave, max_obstacles)))

    def default_arm_gains(self) -> np.ndarray:
        """``fw_app_default_config``'s arm gains: the controller file's, as lce-codegen exported them."""
        out = np.zeros(int(self.lib.fw_host_n_arm_gains()), F32)
        self.lib.fw_host_default_arm_gains(_p(out))
        return out

    def set_time_us(self, t_us: int) -> None:
        self.lib.fw_host_set_time_us(t_us & 0xFFFFFFFF)

    def set_time_step_us(self, step_us: int) -> None:
        """Every later ``hal_time_us()`` read advances the host clock by ``step_us``."""
        self.lib.fw_host_set_time_step_us(step_us)

    def can_push(self, fid: int, data: bytes, flags: int = 0) -> None:
        d = np.zeros(8, U16)
        d[:min(len(data), 8)] = np.frombuffer(bytes(data[:8]), dtype=np.uint8)
        if not self.lib.fw_host_can_push(fid, flags, len(data), _p(d)):
            raise RuntimeError("firmware host HAL: CAN queue full")

    def sci_push(self, data: bytes) -> None:
        d = _octets(data) if data else np.zeros(1, U16)
        if self.lib.fw_host_sci_push(_p(d), len(data)) != len(data):
            raise RuntimeError("firmware host HAL: SCI queue full")

    def task(self) -> dict[str, int]:
        """One ``fw_app_control_task``; the status afterwards."""
        self.lib.fw_host_task()
        return self.app_status()

    def app_status(self) -> dict[str, int]:
        w, c = np.zeros(8, U16), np.zeros(8, U32)
        self.lib.fw_host_status(_p(w), _p(c))
        nonfinite = np.zeros(1, U32)
        core_faults = int(self.lib.fw_host_core_faults(_p(nonfinite)))
        return {**_status(w, c), "core_faults": core_faults, "core_nonfinite_tasks": int(nonfinite[0])}

    def crc_updates(self) -> int:
        """CRC-16/CCITT octet updates done so far by the library (a host-only counter)."""
        return int(self.lib.fw_host_crc_updates())

    def rx_pending(self) -> int:
        """CAN frames + SCI octets waiting in the host HAL's receive queues."""
        return int(self.lib.fw_host_rx_pending())

    def nest_task_at_can_read(self, n: int) -> None:
        """The n-th ``hal_can_read`` from now first runs the task (a nested Timer0 interrupt)."""
        self.lib.fw_host_nest_task_at_can_read(n)

    def rs485_take(self, max_octets: int = 4096) -> bytes:
        out = np.zeros(max_octets, U16)
        n = self.lib.fw_host_rs485_take(_p(out), max_octets)
        return bytes(out[:n].astype(np.uint8))

    def _vectors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inputs, outputs, state) of the application's last core step (float32 copies)."""
        i = np.zeros(self.lib.lce_core_n_inputs(), F32)
        o, s = np.zeros(self.lib.lce_core_n_outputs(), F32), np.zeros(self.lib.lce_core_n_state(), F32)
        self.lib.fw_host_vectors(_p(i), _p(o), _p(s))
        return i, o, s

    def app_state(self) -> np.ndarray:
        """The core state after the last step (float32)."""
        return self._vectors()[2]

    def poke_state(self, index: int, value: float) -> None:
        """Tests only: overwrite one word of the core state (a corrupted memory word)."""
        self.lib.fw_host_poke_state(index, value)

    def app_inputs(self) -> np.ndarray:
        """The inputs of the last core step (float32)."""
        return self._vectors()[0]

    def app_vision_estimate(self) -> dict | None:
        """The firmware's Remark-2 estimate (float32), or None before the first packet."""
        pv, obs, ts = np.zeros(6, F32), np.zeros(5 * 64, F32), np.zeros(1, U32)
        n = self.lib.fw_host_vision_estimate(_p(pv), _p(obs), _p(ts))
        if n == 0xFFFF:
            return None
        o = obs.reshape(64, 5)[:n]
        return {"pose": pv[:3].copy(), "velocity": pv[3:].copy(), "obstacle_pos": o[:, :2].copy(),
                "obstacle_vel": o[:, 2:4].copy(), "radius": o[:, 4].copy(), "prev_ts": int(ts[0])}

    def fuzz(self, n_streams: int, seed: int = 1) -> dict[str, int]:
        c = np.zeros(len(FUZZ_KEYS), U32)
        self.lib.fw_fuzz_run(seed, n_streams, _p(c))
        return dict(zip(FUZZ_KEYS, (int(v) for v in c)))


@dataclass
class TaskResult:
    ran: bool            # the core ran and a command was sent
    flags: int           # FW_FLAG_* bits (watchdog bits as in lce_ctrl.bench.watchdog.FLAG_BITS)
    tx: bytes            # RS485 octets transmitted by the task
    inputs: np.ndarray   # the core inputs of this step (float32)
    outputs: np.ndarray  # the core outputs of this step (float32)
    rx_left: int = 0     # CAN frames + SCI octets the task left for the next one (work bound)


class FirmwareCore:
    """``--core firmware``: the firmware application layer + the law's generated core.

    The core sources are generated in-process from ``law`` (as the ``c`` core does),
    so the firmware always runs the current law.  :meth:`step` (flat vectors) calls
    the same compiled ``lce_core_step`` for the links without raw I/O (``direct``).
    """

    name = "firmware"
    dtype = np.float32
    raw_io = True

    def __init__(self, law) -> None:  # type: ignore[no-untyped-def]
        from ..codegen import generate

        self.check_joints(law)
        gen = generate(law)
        self.law = law
        self.lib = self._load(dict(gen.sources))
        digest = self.lib.lce_core_config_digest().decode()
        if digest != gen.manifest["config_digest"]:
            raise CoreBuildError(f"the {self.name} core's library digest {digest} != manifest "
                                 f"{gen.manifest['config_digest']}")
        self.n_in, self.n_state, self.n_out = law.inputs.size, law.state.size, law.outputs.size
        self._in, self._out = np.zeros(self.n_in, F32), np.zeros(self.n_out, F32)
        self._state = np.zeros(self.n_state, F32)
        self._w8, self._c8 = np.zeros(8, U16), np.zeros(8, U32)
        self._tx = np.zeros(1024, U16)
        self._frame = np.zeros(8, U16)
        self.attached = False

    def _load(self, sources: dict[str, str]) -> ctypes.CDLL:
        """The library the core runs: the firmware with the host HAL (``self.fw``)."""
        self.fw = FirmwareLib(sources)
        return self.fw.lib

    @classmethod
    def check_joints(cls, law) -> None:  # type: ignore[no-untyped-def]
        """A robot of more joints than the firmware's CAN feedback and Modbus command carry is
        refused (also with --link direct: the build stopped with a page of gcc output); the
        message names the core that refuses it (``cls.name``)."""
        from ..config.errors import ConfigError
        from ..protocols.can_feedback import MAX_JOINTS

        if law.cfg.n_joints > MAX_JOINTS:
            raise ConfigError(law.cfg.source, "robot.link_lengths_mm", f"{law.cfg.n_joints} joints",
                              f"at most {MAX_JOINTS} joints with --core {cls.name} (the firmware's CAN feedback and "
                              f"Modbus command carry joints 1..{MAX_JOINTS}): use --core c, ref32 or casadi64 for this robot")

    # -- configuration (once per run) ------------------------------------------
    def attach(self, arm_gains, theta_park, outage_s: float, timeout_s: float, vision_timeout_s: float,
               max_obstacles: int, slave: int = 1) -> None:
        g, p = _config_vectors(self.lib, arm_gains, theta_park)
        us = lambda s: int(round(s * 1e6))  # noqa: E731
        code = int(self.lib.fw_host_app_init(_p(g), _p(p), *_init_args(us(outage_s), us(timeout_s),
                                                                        us(vision_timeout_s), slave, max_obstacles)))
        if code:
            raise ValueError("the firmware application refuses its configuration: " + "; ".join(config_problems(code)))
        self.attached = True

    @staticmethod
    def time_us(t: float) -> int:
        return int(round(t * 1e6)) & 0xFFFFFFFF

    # -- receive path: queued in the host HAL, drained by the next control task ----------
    def can_rx(self, t: float, fid: int, data: bytes, *, extended: bool = False, remote: bool = False,
               error: bool = False) -> None:
        n = min(len(data), 8)
        self._frame[:n] = np.frombuffer(bytes(data[:n]), dtype=np.uint8)
        flags = (FLAG_EXT if extended else 0) | (FLAG_RTR if remote else 0) | (FLAG_ERR if error else 0)
        # a full queue drops the frame and counts it (stats()['rx_dropped']), as a board's
        # receive interrupt would: a stalled bench must not end the run
        self.lib.fw_host_can_push(fid, flags, len(data), _p(self._frame))

    def sci_rx(self, t: float, data: bytes) -> None:
        d = _octets(data)
        for k in range(0, len(d), 0xFFFF):  # the push takes a 16-bit count; overflow is dropped and counted
            chunk = np.ascontiguousarray(d[k:k + 0xFFFF])
            self.lib.fw_host_sci_push(_p(chunk), len(chunk))

    # -- the 20 ms task -------------------------------------------------------------
    def control_task(self, t: float) -> TaskResult:
        self.lib.fw_host_set_time_us(self.time_us(t))
        self.lib.fw_host_task()
        self.lib.fw_host_status(_p(self._w8), _p(self._c8))
        n = self.lib.fw_host_rs485_take(_p(self._tx), len(self._tx))
        self.lib.fw_host_vectors(_p(self._in), _p(self._out), _p(self._state))
        return TaskResult(bool(self._w8[0]), int(self._w8[1]), bytes(self._tx[:n].astype(np.uint8)),
                          self._in.copy(), self._out.copy(), int(self.lib.fw_host_rx_pending()))

    def status(self) -> dict[str, int]:
        self.lib.fw_host_status(_p(self._w8), _p(self._c8))
        return _status(self._w8, self._c8)

    def stats(self) -> dict[str, dict[str, int]]:
        can, vis = np.zeros(13, U32), np.zeros(7, U32)
        self.lib.fw_host_app_stats(_p(can), _p(vis))
        return {"can_feedback": dict(zip(CAN_STAT_KEYS, (int(v) for v in can))),
                "vision": dict(zip(VISION_STAT_KEYS, (int(v) for v in vis))),
                "rx_dropped": int(self.lib.fw_host_dropped())}

    # -- plain step (links without raw I/O) ------------------------------------------
    def step(self, inputs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = np.ascontiguousarray(inputs, F32)
        x = np.ascontiguousarray(state, F32)
        out, nxt = np.empty(self.n_out, F32), np.empty(self.n_state, F32)
        self.lib.lce_core_step(_p(u), _p(x), _p(out), _p(nxt))
        return out, nxt
