"""The whole firmware application layer on an emulated Cortex-M4F, fed a bench run's inputs.

The self-test and the parser fuzz (:mod:`.qemu_m4`) check the generated core and the
codecs on another instruction set; this checks ``fw_app.c`` end to end: the receive path,
the assembler, the vision parser and estimate, the watchdogs, the stale-joint
prediction, the core step and the Modbus encoder, all driven by the inputs a bench run
gave the firmware.

1. :func:`record_bench_run` runs ``lce-bench run SCENARIO --core firmware`` for a few
   seconds and records, in order, every CAN frame and SCI chunk the harness handed the
   firmware (``FirmwareCore.can_rx`` / ``sci_rx``) and every control task's time
   (``FirmwareCore.control_task``), plus the digest of what the firmware produced in that
   run (:class:`AppDigest`: a CRC-32 over every task's flags, RS485 octets and, when the
   core ran, its input and output words; counts; the final decoder statistics).
2. :func:`replay_on_host` plays the recording through the host library again (the same
   digest, or the recording misses something); :func:`app_table_c` writes it as a C
   table of ``uint16_t`` words; :func:`run_apps_on_m4` builds ``firmware/qemu/m4_app_main.c``
   with that table, ``firmware/src``, the host HAL (``firmware/host/fw_hal_host.c``, plain
   C99) and the run's generated core for the M4F, runs it under QEMU and parses the same
   digest, computed in C.

The two must be equal: the application gives the same bytes on both platforms.  Variants
of a recording (:meth:`AppRecording.with_sci_octet_changed`, ``with_clock_offset``,
``with_fpscr_set``) show that the comparison can fail and what the C28x's FPU modes would
change; with ``trace`` the M4F reports every task's CRCs and :func:`task_differences` finds
the first task at which two runs part.
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
import subprocess
import tempfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .binding import CAN_STAT_KEYS, VISION_STAT_KEYS
from .build import FIRMWARE_DIR
from .qemu_m4 import (ARM_CC, HARNESS_DIR, M4_FLAGS, QEMU, QEMU_ARGS, M4RunError, M4ToolMissing, check_opt, missing_tools,
                      run_tool)

#: stream operations of the C table (firmware/qemu/m4_app_table.h)
OP_TASK, OP_CAN, OP_SCI = 1, 2, 3
#: the longest SCI chunk one table entry holds (longer chunks are split: the same queue contents)
SCI_CHUNK_MAX = 1024
#: the host HAL's RS485 queue (fw_hal_host.c TX_Q): a task never sends more
TX_MAX = 1024
APP_SOURCES = ("fw_app.c", "fw_bytes.c", "fw_can.c", "fw_modbus.c", "fw_vision.c")
CORE_C = ("lce_core.c", "lce_math.c")
_LINES = {"app": re.compile(r"LCE_APP tasks=(\d+) ran=(\d+) holds=(\d+) tx_octets=(\d+) can_frames=(\d+) "
                            r"sci_octets=(\d+) dropped=(\d+) crc32=(\d+)"),
          "can": re.compile(r"LCE_APP_CAN((?: \d+){13})"), "vision": re.compile(r"LCE_APP_VISION((?: \d+){7})")}


@dataclass(frozen=True)
class AppConfig:
    """``fw_host_app_init``'s arguments as the bench gave them (floats as float32 bit patterns)."""

    arm_gains_bits: tuple[int, ...]
    theta_park_bits: tuple[int, ...]
    outage_us: int
    timeout_us: int
    vision_timeout_us: int
    slave: int
    max_obstacles: int


@dataclass(frozen=True)
class AppDigest:
    """What the application produced from a recording, the same on every platform or not.

    ``crc32``: CRC-32 (zlib's) over, per task, its flags (2 octets, little-endian), the
    RS485 octets it sent and, if it ran the core, the core's input then output words
    (float32 bit patterns, 4 octets each, little-endian).  ``holds``: tasks that held the
    last command (watchdog).  ``can_stats`` / ``vision_stats``:
    the decoders' final statistics (binding.CAN_STAT_KEYS / VISION_STAT_KEYS).
    """

    tasks: int
    ran: int
    holds: int
    tx_octets: int
    can_frames: int
    sci_octets: int
    dropped: int
    crc32: int
    can_stats: tuple[int, ...]
    vision_stats: tuple[int, ...]
    #: per task: CRC-32 of its flags + RS485 octets, of its core inputs, of its outputs (0, 0 if the
    #: core did not run); from the M4F only for a recording with ``trace``; not part of equality
    task_crcs: tuple[tuple[int, int, int], ...] = field(default=(), compare=False)


@dataclass
class AppRecording:
    """The firmware's inputs during one bench run, in the order the harness gave them.

    ``events``: ``("can", id, flags, dlc, data)`` (data: the first min(dlc, 8) octets),
    ``("sci", octets)`` or ``("task", time_us)``.  ``digest``: what ``FirmwareCore``
    produced in that run.  ``core_sources``: the run's generated core (lce_core.[ch], ...).
    """

    label: str
    config: AppConfig
    core_sources: dict[str, str]
    events: list[tuple] = field(default_factory=list)
    digest: AppDigest | None = None
    #: FPSCR bits the M4F driver sets before the run (qemu_m4.FPSCR_*; the host replay ignores it)
    fpscr_set: int = 0
    #: the M4F driver prints each task's CRCs (AppDigest.task_crcs): slower, to find where runs part
    trace: bool = False

    @property
    def ticks(self) -> int:
        return sum(1 for e in self.events if e[0] == "task")

    def with_fpscr_set(self, bits: int, name: str) -> AppRecording:
        """A copy that the M4F plays with ``bits`` ORed into its FPSCR (``name`` goes into the label)."""
        if not 0 <= bits < 2 ** 32:
            raise ValueError(f"bits must be a 32-bit mask, got {bits!r}")
        return dataclasses.replace(self, label=f"{self.label}, FPU {name}", fpscr_set=bits, digest=None)

    def with_clock_offset(self, offset_us: int) -> AppRecording:
        """A copy whose task times are shifted by ``offset_us`` modulo 2^32 (the firmware uses only
        differences of its 32-bit clock, so its digest must not change, across the wrap too)."""
        events = [("task", (e[1] + offset_us) % 2 ** 32) if e[0] == "task" else e for e in self.events]
        return dataclasses.replace(self, label=f"{self.label}, clock + {offset_us % 2 ** 32} us", events=events,
                                   digest=None)

    def with_sci_octet_changed(self, index: int, xor: int = 0x01) -> AppRecording:
        """A copy whose ``index``-th SCI octet (counted over the whole run) is XORed with ``xor``
        (the digest of the original does not apply to it: ``digest`` is None)."""
        if index < 0 or not 0 < xor < 0x100:  # either left every octet as it was, the label saying otherwise
            raise ValueError(f"index must be 0 or more and xor 1 .. 0xFF, got {index}, {xor!r}")
        events, seen = [], 0
        for e in self.events:
            if e[0] == "sci" and seen <= index < seen + len(e[1]):
                data = bytearray(e[1])
                data[index - seen] ^= xor & 0xFF
                e = ("sci", bytes(data))
            if e[0] == "sci":
                seen += len(e[1])
            events.append(e)
        if index >= seen:
            raise ValueError(f"the recording has {seen} SCI octets, no index {index}")
        return dataclasses.replace(self, label=f"{self.label}, SCI octet {index} ^ {xor:#04x}", events=events,
                                   digest=None)


def _f32_bits(values) -> tuple[int, ...]:  # type: ignore[no-untyped-def]
    return tuple(int(v) for v in np.ascontiguousarray(values, np.float32).view(np.uint32))


class _Crc:
    """The digest's CRC-32, fed as the C driver feeds it."""

    def __init__(self) -> None:
        self.crc = 0
        self.tasks: list[tuple[int, int, int]] = []

    def task(self, flags: int, tx: bytes, ran: bool, inputs: np.ndarray, outputs: np.ndarray) -> None:
        head = (flags & 0xFFFF).to_bytes(2, "little") + bytes(tx)
        ins = np.ascontiguousarray(inputs, "<f4").tobytes() if ran else b""
        outs = np.ascontiguousarray(outputs, "<f4").tobytes() if ran else b""
        self.crc = zlib.crc32(head + ins + outs, self.crc)
        self.tasks.append((zlib.crc32(head), zlib.crc32(ins), zlib.crc32(outs)))


def _counts(events: list[tuple]) -> tuple[int, int]:
    return (sum(1 for e in events if e[0] == "can"), sum(len(e[1]) for e in events if e[0] == "sci"))


@contextlib.contextmanager
def _recording(rec_box: list) -> Iterator[None]:
    """Wrap FirmwareCore's entry points for the duration of one run (run_bench builds its core itself)."""
    from .binding import FirmwareCore

    orig = {n: getattr(FirmwareCore, n) for n in ("attach", "can_rx", "sci_rx", "control_task")}
    state: dict = {"events": [], "crc": _Crc(), "tasks": 0, "ran": 0, "tx": 0, "core": None, "config": None}

    def attach(self, arm_gains, theta_park, outage_s, timeout_s, vision_timeout_s,  # type: ignore[no-untyped-def]
               max_obstacles, slave=1):
        us = lambda s: int(round(s * 1e6))  # noqa: E731  (as FirmwareCore.attach converts)
        state["config"] = AppConfig(_f32_bits(arm_gains), _f32_bits(theta_park), us(outage_s), us(timeout_s),
                                    us(vision_timeout_s), slave, max_obstacles)
        state["core"] = self
        return orig["attach"](self, arm_gains, theta_park, outage_s, timeout_s, vision_timeout_s, max_obstacles,
                              slave)

    def can_rx(self, t, fid, data, *, extended=False, remote=False, error=False):  # type: ignore[no-untyped-def]
        flags = (1 if extended else 0) | (2 if remote else 0) | (4 if error else 0)
        state["events"].append(("can", int(fid), flags, len(data), bytes(data[:8])))
        return orig["can_rx"](self, t, fid, data, extended=extended, remote=remote, error=error)

    def sci_rx(self, t, data):  # type: ignore[no-untyped-def]
        if data:
            state["events"].append(("sci", bytes(data)))
        return orig["sci_rx"](self, t, data)

    def control_task(self, t):  # type: ignore[no-untyped-def]
        state["events"].append(("task", self.time_us(t)))
        r = orig["control_task"](self, t)
        state["crc"].task(r.flags, r.tx, r.ran, r.inputs, r.outputs)
        state["tasks"] += 1
        state["ran"] += int(r.ran)
        state["tx"] += len(r.tx)
        return r

    for name, fn in (("attach", attach), ("can_rx", can_rx), ("sci_rx", sci_rx), ("control_task", control_task)):
        setattr(FirmwareCore, name, fn)
    try:
        yield
    finally:
        for name, fn in orig.items():
            setattr(FirmwareCore, name, fn)
        rec_box.append(state)


def fault_profile(name: str | None, duration_s: float = 3.0):  # type: ignore[no-untyped-def]
    """A built-in fault profile; for ``all`` in a run shorter than its outages' end (12.1 s),
    its outage windows moved into the first 3 s (feedback 1.0-1.2 s, vision 2.0-2.1 s) so
    that the run meets them too."""
    from ..bench.faults import load_profile

    p = load_profile(name)
    if name == "all" and duration_s < 12.2:
        p = dataclasses.replace(p, feedback_outages=((1.0, 1.2),), vision_outages=((2.0, 2.1),))
    return p


def record_bench_run(scenario: str = "fig12", faults: str | None = None, duration_s: float = 3.0) -> AppRecording:
    """Run the bench (virtual CAN, lockstep, ``--core firmware``) and record the firmware's inputs."""
    from ..bench.run import BenchOptions, run_bench
    from ..codegen import generate
    from ..transports.can_bus import resolve_link

    box: list = []
    with tempfile.TemporaryDirectory(prefix="lce-app-rec-") as tmp, _recording(box):
        profile = fault_profile(faults, duration_s)
        m = run_bench(BenchOptions(scenario, resolve_link("virtual", env={}), "lockstep", profile, faults_spec=faults,
                                   out=Path(tmp), core="firmware", duration_s=duration_s))
    st = box[0]
    if m.get("aborted") is not None or st["core"] is None:
        raise M4RunError(f"the bench run {scenario} ({faults or 'none'}) did not complete: {m.get('aborted')}")
    core = st["core"]
    stats = core.stats()
    can_n, sci_n = _counts(st["events"])
    digest = AppDigest(st["tasks"], st["ran"], core.status()["holds"], st["tx"], can_n, sci_n, stats["rx_dropped"],
                       st["crc"].crc,
                       tuple(stats["can_feedback"][k] for k in CAN_STAT_KEYS),
                       tuple(stats["vision"][k] for k in VISION_STAT_KEYS), tuple(st["crc"].tasks))
    gen = generate(core.law)  # the sources FirmwareCore built (it checks the same digest)
    if gen.manifest["config_digest"] != core.lib.lce_core_config_digest().decode():
        raise M4RunError("the regenerated core is not the one the bench run used")
    sources = {k: v for k, v in gen.sources.items() if k.endswith((".c", ".h"))}
    moved = " (outages moved to 1.0 s and 2.0 s)" if faults == "all" and duration_s < 12.2 else ""
    return AppRecording(f"{scenario}, faults {faults or 'none'}{moved}, {st['tasks']} ticks", st["config"], sources,
                        st["events"], digest)


def replay_on_host(rec: AppRecording) -> AppDigest:
    """Play ``rec`` through the host firmware library (the ctypes path of ``FirmwareCore``)."""
    from .binding import FirmwareLib

    fw = FirmwareLib(rec.core_sources)
    lib, cfg = fw.lib, rec.config
    p = lambda a: a.ctypes.data  # noqa: E731
    gains = np.array(cfg.arm_gains_bits, np.uint32).view(np.float32)
    park = np.array(cfg.theta_park_bits, np.uint32).view(np.float32)
    lib.fw_host_app_init(p(gains), p(park), cfg.outage_us, cfg.timeout_us, cfg.vision_timeout_us, cfg.slave,
                         cfg.max_obstacles)
    crc, frame, tx = _Crc(), np.zeros(8, np.uint16), np.zeros(TX_MAX, np.uint16)
    w8, c8 = np.zeros(8, np.uint16), np.zeros(8, np.uint32)
    n_in, n_out, n_st = lib.lce_core_n_inputs(), lib.lce_core_n_outputs(), lib.lce_core_n_state()
    vin, vout, vst = np.zeros(n_in, np.float32), np.zeros(n_out, np.float32), np.zeros(n_st, np.float32)
    tasks = ran = tx_octets = 0
    for e in rec.events:
        if e[0] == "can":
            frame[:] = 0
            frame[:len(e[4])] = np.frombuffer(e[4], np.uint8)
            lib.fw_host_can_push(e[1], e[2], e[3], p(frame))
        elif e[0] == "sci":
            d = np.frombuffer(e[1], np.uint8).astype(np.uint16)
            lib.fw_host_sci_push(p(d), len(d))
        else:
            lib.fw_host_set_time_us(e[1])
            lib.fw_host_task()
            lib.fw_host_status(p(w8), p(c8))
            n = lib.fw_host_rs485_take(p(tx), TX_MAX)
            lib.fw_host_vectors(p(vin), p(vout), p(vst))
            out = bytes(tx[:n].astype(np.uint8))
            crc.task(int(w8[1]), out, bool(w8[0]), vin, vout)
            tasks, ran, tx_octets = tasks + 1, ran + int(w8[0]), tx_octets + n
    can, vis = np.zeros(13, np.uint32), np.zeros(7, np.uint32)
    lib.fw_host_app_stats(p(can), p(vis))
    can_n, sci_n = _counts(rec.events)
    lib.fw_host_status(p(w8), p(c8))
    return AppDigest(tasks, ran, int(c8[1]), tx_octets, can_n, sci_n, int(lib.fw_host_dropped()), crc.crc,
                     tuple(int(v) for v in can), tuple(int(v) for v in vis), tuple(crc.tasks))


def stream_words(events: list[tuple]) -> list[int]:
    """The recording as the C table's uint16_t words (firmware/qemu/m4_app_table.h)."""
    words: list[int] = []
    for e in events:
        if e[0] == "task":
            words += [OP_TASK, e[1] >> 16, e[1] & 0xFFFF]
        elif e[0] == "can":
            data = list(e[4]) + [0] * (8 - len(e[4]))
            words += [OP_CAN, e[1] >> 16, e[1] & 0xFFFF, e[2], e[3], *data]
        else:
            for k in range(0, len(e[1]), SCI_CHUNK_MAX):
                chunk = e[1][k:k + SCI_CHUNK_MAX]
                words += [OP_SCI, len(chunk), *chunk]
    return words


def app_table_c(rec: AppRecording) -> str:
    """C source of the recording: configuration and the input stream (m4_app_table.h declares them)."""
    cfg = rec.config

    def rows(values: list[int] | tuple[int, ...], fmt: str, per_line: int) -> str:
        items = [fmt.format(v) for v in values]
        return "\n".join("    " + ", ".join(items[k:k + per_line]) + "," for k in range(0, len(items), per_line))

    words = stream_words(rec.events)
    return "\n".join([
        "/* m4_app_table.c - generated by lce_ctrl/firmware/app_replay.py (app_table_c); do not edit.",
        f" * The firmware's inputs during a bench run: {rec.label}. */",
        '#include "m4_app_table.h"',
        "",
        f"const uint16_t m4_app_n_arm_gains = {len(cfg.arm_gains_bits)}u;",
        f"const uint16_t m4_app_n_joints = {len(cfg.theta_park_bits)}u;",
        f"const uint32_t m4_app_arm_gains_bits[{len(cfg.arm_gains_bits)}] = {{",
        rows(cfg.arm_gains_bits, "0x{:08X}uL", 4), "};",
        f"const uint32_t m4_app_theta_park_bits[{len(cfg.theta_park_bits)}] = {{",
        rows(cfg.theta_park_bits, "0x{:08X}uL", 4), "};",
        f"const uint32_t m4_app_params[7] = {{{cfg.outage_us}uL, {cfg.timeout_us}uL, {cfg.vision_timeout_us}uL, "
        f"{cfg.slave}uL, {cfg.max_obstacles}uL, 0x{rec.fpscr_set:08X}uL, {int(rec.trace)}uL}};",
        f"const uint32_t m4_app_stream_len = {len(words)}uL;",
        f"const uint16_t m4_app_stream[{max(len(words), 1)}] = {{",
        rows(words or [0], "{}u", 16), "};", ""])


def parse_app_output(text: str) -> AppDigest | None:
    """The digest from the M4 driver's three lines, or None if one is missing."""
    m = {k: r.search(text) for k, r in _LINES.items()}
    if any(v is None for v in m.values()):
        return None
    a = [int(g) for g in m["app"].groups()]  # type: ignore[union-attr]
    trace = tuple((int(x), int(y), int(z)) for x, y, z in re.findall(r"LCE_APP_T (\d+) (\d+) (\d+)", text))
    return AppDigest(*a,
                     tuple(int(v) for v in m["can"].group(1).split()),  # type: ignore[union-attr]
                     tuple(int(v) for v in m["vision"].group(1).split()), trace)  # type: ignore[union-attr]


def task_differences(a: AppDigest, b: AppDigest) -> dict[str, int | None]:
    """Where two traced runs part: the first task that differs (None: none) and, per part
    (flags + RS485 octets, core inputs, core outputs), the number of tasks that differ."""
    if len(a.task_crcs) != len(b.task_crcs) or not a.task_crcs:
        raise ValueError(f"need two traces of the same length, got {len(a.task_crcs)} and {len(b.task_crcs)} tasks")
    diff = [tuple(x != y for x, y in zip(ta, tb)) for ta, tb in zip(a.task_crcs, b.task_crcs)]
    first = next((k for k, d in enumerate(diff) if any(d)), None)
    return {"first": first, **{name: sum(d[i] for d in diff) for i, name in enumerate(("tx", "inputs", "outputs"))}}


def run_apps_on_m4(recs: list[AppRecording], *, opt: str = "-O2", timeout_s: float = 120.0) -> list[AppDigest]:
    """Build ``m4_app_main.c`` for the Cortex-M4F once per recording and run each under QEMU: the digests.

    The firmware and the core are compiled once (arm-none-eabi-gcc takes ~10 s for the
    generated core at -O2, QEMU ~0.3 s for a 150-tick table); each recording only adds its
    table's object and a link.  All recordings must come from the same core.
    """
    check_opt(opt)
    if any(r.core_sources != recs[0].core_sources for r in recs[1:]):
        raise ValueError("the recordings come from different cores: run them one at a time")
    why = missing_tools()
    if why:
        raise M4ToolMissing(why)
    src, host = FIRMWARE_DIR / "src", FIRMWARE_DIR / "host"
    out: list[AppDigest] = []
    with tempfile.TemporaryDirectory(prefix="lce-m4-app-") as tmp:
        folder = Path(tmp)
        for name, text in recs[0].core_sources.items() if recs else ():
            (folder / name).write_text(text)
        cc = [ARM_CC, *M4_FLAGS, opt, f"-I{src}", f"-I{host}", f"-I{folder}", f"-I{HARNESS_DIR}"]
        sources = [HARNESS_DIR / "m4_start.c", HARNESS_DIR / "m4_app_main.c", host / "fw_hal_host.c",
                   host / "fw_host.c", host / "fw_host_app.c", *(src / f for f in APP_SOURCES),
                   *(folder / f for f in CORE_C)]
        objects = [folder / f"obj_{k}_{s.stem}.o" for k, s in enumerate(sources)]
        for s, o in zip(sources, objects):
            _check_cc(cc + ["-c", str(s), "-o", str(o)], f"the Cortex-M4F build of {s.name}")
        for n, rec in enumerate(recs):
            table, elf = folder / f"m4_app_table_{n}.c", folder / f"app_{n}.elf"
            table.write_text(app_table_c(rec))
            _check_cc(cc + ["-T", str(HARNESS_DIR / "m4_qemu.ld"), *(str(o) for o in objects), str(table),
                            "-lgcc", "-o", str(elf)], f"the Cortex-M4F link of {rec.label}")
            try:
                r = run_tool([QEMU, *QEMU_ARGS, "-kernel", str(elf)], timeout_s)
            except subprocess.TimeoutExpired:
                raise M4RunError(f"{QEMU} did not finish the application ({rec.label}) in {timeout_s:g} s") from None
            text = r.stdout + "\n" + r.stderr  # semihosting writes to QEMU's stderr
            d = parse_app_output(text)
            if d is None or r.returncode != 0:
                raise M4RunError(f"{QEMU} exited with {r.returncode} without the application's digest "
                                 f"({rec.label}; output: {text.strip()[-300:]!r})")
            out.append(d)
    return out


def run_app_on_m4(rec: AppRecording, *, opt: str = "-O2", timeout_s: float = 120.0) -> AppDigest:
    """:func:`run_apps_on_m4` for one recording."""
    return run_apps_on_m4([rec], opt=opt, timeout_s=timeout_s)[0]


def _check_cc(cmd: list[str], what: str) -> None:
    r = run_tool(cmd)
    if r.returncode != 0 or r.stderr.strip():
        raise M4RunError(f"{what} failed:\n{r.stderr.strip()}")
