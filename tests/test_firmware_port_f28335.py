"""The F28335 board port (firmware/port/f28335) against its register model.

Each feature of the port on its own (peripheral set-up, the eCAN mailbox pairs, the SCI-A
receive path and its faults, the RS485 transmit path and its driver enable, the time base,
the control task's interrupt nesting), then the whole firmware: bench recordings replayed
through port and application give the host library's digest (lce_ctrl/firmware/f28335_port.py).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from lce_ctrl.firmware.build import FIRMWARE_DIR
from lce_ctrl.firmware import f28335_port as regs
from lce_ctrl.firmware.f28335_port import (BOARD_MAIN, MODEL_DIR, PORT_DIR, SCIRXINTA, SCITXINTB, TINT0,
                                           PortModel, replay_on_port_model)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                                reason="no C compiler for the port's host build")

M_INT1, M_INT9 = 0x0001, 0x0100
CANMC_ABO, CANMC_DBO, CANMC_CCR, CANMC_SCB = 0x80, 0x400, 0x1000, 0x2000
SCIFF_IENA = 0x0020


class CanFrame(ctypes.Structure):
    """fw_can_frame_t (fw_can.h)."""

    _fields_ = [("id", ctypes.c_uint32), ("flags", ctypes.c_uint16), ("dlc", ctypes.c_uint16),
                ("mdl", ctypes.c_uint32), ("mdh", ctypes.c_uint32)]


@pytest.fixture(scope="module")
def port_lib():
    return PortModel()


@pytest.fixture
def port(port_lib):
    assert port_lib.power_on() == 0
    lib = port_lib.lib
    lib.hal_can_read.argtypes = [ctypes.POINTER(CanFrame)]
    lib.hal_sci_read.argtypes = [ctypes.c_void_p, ctypes.c_uint16]
    lib.hal_rs485_write.argtypes = [ctypes.c_void_p, ctypes.c_uint16]
    return port_lib


def _read_frames(port) -> list[tuple[int, int, int, int, int]]:
    out, f = [], CanFrame()
    while port.lib.hal_can_read(ctypes.byref(f)):
        out.append((f.id, f.flags, f.dlc, f.mdl, f.mdh))
    return out


def _read_octets(port, max_n: int = 4096) -> bytes:
    buf = np.zeros(max_n, np.uint16)
    n = port.lib.hal_sci_read(buf.ctypes.data, max_n)
    return bytes(buf[:n].astype(np.uint8))


def _rs485_write(port, data: bytes) -> int:
    buf = np.frombuffer(data, np.uint8).astype(np.uint16)
    return int(port.lib.hal_rs485_write(buf.ctypes.data, len(buf)))


def _fn_address(lib, name: str) -> int:
    return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value


# ---- the register model's layout ------------------------------------------------------------

def _word_offsets(struct: type) -> dict[str, int]:
    """member -> offset in the C28x's 16-bit words (the host's uint16_t is 2 bytes, uint32_t 4)."""
    return {name: getattr(struct, name).offset // 2 for name, *_ in struct._fields_}


def test_the_model_puts_each_register_the_port_uses_at_tis_offset():
    """Word offsets of C2000Ware's DSP2833x headers (the F2833x memory map): the model's structs
    (mirrored by f28335_port.py) keep TI's order, so a register is where the silicon has it."""
    ecan = _word_offsets(regs.EcanRegs)
    assert [ecan[n] for n in ("CANME", "CANRMP", "CANRML", "CANMC", "CANBTC", "CANES", "CANGIF0", "CANGIM",
                              "CANGIF1", "CANMIM", "CANMIL", "CANOPC", "CANTIOC", "CANRIOC", "CANTSC", "CANTOS")] \
        == [0x00, 0x0C, 0x0E, 0x14, 0x16, 0x18, 0x1E, 0x20, 0x22, 0x24, 0x26, 0x28, 0x2A, 0x2C, 0x2E, 0x32]
    assert _word_offsets(regs.Mbox) == {"MSGID": 0, "MSGCTRL": 2, "MDL": 4, "MDH": 6}
    sci = _word_offsets(regs.SciRegs)
    assert [sci[n] for n in ("SCICCR", "SCICTL1", "SCIHBAUD", "SCILBAUD", "SCICTL2", "SCIRXST", "SCIRXBUF",
                             "SCITXBUF", "SCIFFTX", "SCIFFRX", "SCIFFCT", "SCIPRI")] \
        == [0x0, 0x1, 0x2, 0x3, 0x4, 0x5, 0x7, 0x9, 0xA, 0xB, 0xC, 0xF]
    assert _word_offsets(regs.CpuTimerRegs) == {"TIM": 0, "PRD": 2, "TCR": 4, "rsvd1": 5, "TPR": 6, "TPRH": 7}
    pie = _word_offsets(regs.PieCtrlRegs)
    assert (pie["PIECTRL"], pie["PIEACK"], pie["PIEIER1"], pie["PIEIER9"], pie["PIEIFR12"]) == (0, 1, 2, 0x12, 0x19)
    gpio = _word_offsets(regs.GpioCtrlRegs)
    assert (gpio["GPAMUX1"], gpio["GPAMUX2"], gpio["GPADIR"]) == (0x06, 0x08, 0x0A)
    data = _word_offsets(regs.GpioDataRegs)
    assert (data["GPADAT"], data["GPASET"], data["GPACLEAR"]) == (0x0, 0x2, 0x4)
    assert _word_offsets(regs.SysCtrlRegs)["LOSPCP"] == 0x0B
    vec = {n: getattr(regs.PieVectTable, n).offset // ctypes.sizeof(ctypes.c_void_p) for n, *_ in
           regs.PieVectTable._fields_}
    assert (vec["TINT0"], vec["SCIRXINTA"], vec["SCITXINTB"], vec["ECAN0INTA"]) == (38, 96, 99, 100)
    assert ctypes.sizeof(regs.PieVectTable) == 128 * ctypes.sizeof(ctypes.c_void_p)


def test_the_model_header_itself_puts_each_register_at_tis_offset(tmp_path):
    """The same offsets taken from model/DSP28x_Project.h by the C compiler (offsetof), not from
    the Python mirror: the test above reads only the mirror, so a model header with CANRMP and
    CANRML swapped (the port's CANRMP then at TI's CANRML) passed it and every other test here."""
    cc = shutil.which("gcc") or shutil.which("cc")
    members = {"ECAN_REGS": regs.EcanRegs, "MBOX": regs.Mbox, "SCI_REGS": regs.SciRegs,
               "CPUTIMER_REGS": regs.CpuTimerRegs, "GPIO_CTRL_REGS": regs.GpioCtrlRegs,
               "GPIO_DATA_REGS": regs.GpioDataRegs, "PIE_CTRL_REGS": regs.PieCtrlRegs,
               "SYS_CTRL_REGS": regs.SysCtrlRegs, "PIE_VECT_TABLE": regs.PieVectTable}
    lines = []
    for struct, mirror in members.items():
        unit = "sizeof(PINT)" if struct == "PIE_VECT_TABLE" else "2u"
        for name, *_ in mirror._fields_:
            lines.append(f'    printf("{struct} {name} %u\\n", (unsigned)(offsetof(struct {struct}, {name}) / {unit}));')
        lines.append(f'    printf("{struct} sizeof %u\\n", (unsigned)(sizeof(struct {struct}) / {unit}));')
    probe = tmp_path / "offsets.c"
    probe.write_text('#include <stddef.h>\n#include <stdio.h>\n#include "DSP28x_Project.h"\nint main(void)\n{\n'
                     + "\n".join(lines) + "\n    return 0;\n}\n")
    exe = tmp_path / "offsets"
    subprocess.run([cc, "-std=c99", f"-I{MODEL_DIR}", str(probe), "-o", str(exe)], check=True)
    got = {tuple(line.split()[:2]): int(line.split()[2])
           for line in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()}
    for struct, mirror in members.items():
        unit = ctypes.sizeof(ctypes.c_void_p) if struct == "PIE_VECT_TABLE" else 2
        want = {name: getattr(mirror, name).offset // unit for name, *_ in mirror._fields_}
        assert {name: got[(struct, name)] for name in want} == want, struct
        assert got[(struct, "sizeof")] == ctypes.sizeof(mirror) // unit, struct


# ---- set-up ------------------------------------------------------------------------------

def test_init_sets_up_ecan_for_1_mbit_with_two_mailboxes_per_joint(port):
    e = port.ecan
    assert e.CANMC & (CANMC_SCB | CANMC_DBO | CANMC_ABO) == CANMC_SCB | CANMC_DBO | CANMC_ABO
    assert e.CANMC & CANMC_CCR == 0 and e.CANES & 0x10 == 0           # configuration mode left
    # 75 MHz / (BRP 5 x 15 quanta) = 1 Mbit/s; TSEG1 = 11, TSEG2 = 3 quanta, SJW 2: sample point 80 %
    brp, sjw, tseg1, tseg2 = (e.CANBTC >> 16 & 0xFF) + 1, (e.CANBTC >> 8 & 3) + 1, (e.CANBTC >> 3 & 0xF) + 1, \
        (e.CANBTC & 7) + 1
    assert (brp, sjw, tseg1, tseg2) == (5, 2, 11, 3) and 75e6 / (brp * (1 + tseg1 + tseg2)) == 1e6
    ids = [getattr(port.mbox, f"MBOX{k}").MSGID for k in range(16)]
    assert ids == [(0x101 + k % 8) << 18 for k in range(16)]           # standard ids, no mask, no auto-answer
    assert (e.CANME, e.CANMD, e.CANOPC, e.CANMIM, e.CANMIL, e.CANGIM) == (0xFFFF, 0xFFFF, 0xFF00, 0xFFFF, 0, 1)
    assert e.CANTIOC & 8 and e.CANRIOC & 8
    # the mailboxes' MSGCTRL come up random (the model: 0x5A5A5A5A); the receive mailboxes are cleared
    assert all(getattr(port.mbox, f"MBOX{k}").MSGCTRL == 0 for k in range(32))
    st = port.model_state()
    assert st.eallow_violations == 0 and st.config_violations == 0 and port.stats()["ecan_config_timeouts"] == 0
    assert st.gpio_init_calls == 3                                     # C2000Ware's InitECanaGpio, InitSci{a,b}Gpio


def test_init_sets_up_both_scis_for_1_mbaud_and_the_timers(port):
    assert port.sysctrl.LOSPCP == 0                                    # LSPCLK = 150 MHz (reset value 2: 37.5)
    for sci, ccr in ((port.scia, 0x0007), (port.scib, 0x0067)):   # vision 8N1, Modbus 8E1
        assert (sci.SCICCR, sci.SCIHBAUD, sci.SCILBAUD) == (ccr, 0, 18)   # 150 MHz / (19 x 8)
    assert port.scia.SCICTL1 == 0x0061                                 # RXENA, RXERRINTENA, out of reset
    assert port.scia.SCIFFRX == 0x2021                                 # FIFO running, interrupt at 1 octet
    assert port.scib.SCICTL1 == 0x0022 and port.scib.SCIFFTX == 0xE000  # TXENA; FIFO on, interrupt off
    assert (port.timer1.PRD, port.timer1.TPR, port.timer1.TPRH, port.timer1.TCR) == (0xFFFFFFFF, 149, 0, 0)
    assert (port.timer0.PRD, port.timer0.TPR, port.timer0.TCR) == (19999, 149, 0x4000)   # 20 ms, TIE, running
    assert not port.de and port.gpio_ctrl.GPADIR >> 20 & 1 and port.gpio_ctrl.GPAMUX2 >> 8 & 3 == 0


def test_init_puts_the_port_routines_in_the_vector_table_and_enables_them(port):
    lib, v = port.lib, port.vectors
    assert (v.TINT0, v.ECAN0INTA, v.SCIRXINTA, v.SCITXINTB) == tuple(
        _fn_address(lib, n) for n in ("fw_port_timer0_isr", "fw_port_ecan0_isr", "fw_port_scia_rx_isr",
                                      "fw_port_scib_tx_isr"))
    assert port.pie.PIEIER1 == 0x0040 and port.pie.PIEIER9 == 0x0019
    assert port.ier.value == M_INT1 | M_INT9


# ---- CAN ---------------------------------------------------------------------------------

def test_a_frame_reaches_the_application_with_its_bytes_in_dbo_order(port):
    assert port.can_frame(0x101, bytes.fromhex("60E3160006FF0507")) == 8      # the protected mailbox first
    assert _read_frames(port) == [(0x101, 0, 8, 0x0016E360, 0x0705FF06)]     # fw_can.h's golden vector
    assert port.ecan.CANRMP == 0 and port.model_state().pie_acks[8] >= 1
    assert port.can_frame(0x108, bytes(8), remote=True) == 15
    assert port.can_frame(0x105, bytes(3), dlc=3) == 12
    assert _read_frames(port) == [(0x108, 2, 8, 0, 0), (0x105, 0, 3, 0, 0)]
    assert port.can_frame(0x100, bytes(8)) == -1 and port.can_frame(0x109, bytes(8)) == -1   # filtered
    assert _read_frames(port) == [] and port.stats()["can_frames"] == 3


def test_a_joints_second_frame_before_the_interrupt_waits_in_its_pair_and_a_third_is_counted(port):
    lib = port.lib
    data = [bytes([k]) * 8 for k in (1, 2, 3)]
    mbs = [lib.fw_model_can_deliver(0x103, 0, 8, int.from_bytes(d[:4], "little"), int.from_bytes(d[4:], "little"))
           for d in data]
    assert mbs == [10, 2, 2]                            # j + 8, then j, then j again (overwritten: CANRML)
    port.service()
    frames = _read_frames(port)
    assert [f[3] for f in frames] == [0x01010101, 0x03030303]   # the older one first
    assert port.stats()["can_overwritten"] == 1 and port.stats()["can_frames"] == 2
    assert port.ecan.CANRML == 0


def test_frames_that_land_while_a_mailbox_is_read_are_read_whole(port):
    """Joint 3's frames 1 and 2 wait in mailboxes 10 and 2. While the interrupt reads mailbox 2's
    MDH (the 6th data-register read: MSGCTRL, MDL, MDH of 10, then of 2), frame 4 arrives twice:
    into the freed mailbox 10, then over mailbox 2 (CANRML). Mailbox 2 is read again, so no
    frame reaches the application torn (frame 2's MDL with frame 4's MDH)."""
    lib = port.lib
    lib.fw_model_can_deliver_at_read.argtypes = [ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint32,
                                                 ctypes.c_uint16, ctypes.c_uint32, ctypes.c_uint32]
    for k in (1, 2):
        lib.fw_model_can_deliver(0x103, 0, 8, 0x01010101 * k, 0x01010101 * k)
    lib.fw_model_can_deliver_at_read(6, 2, 0x103, 8, 0x04040404, 0x04040404)
    port.service()
    frames = [(f[3], f[4]) for f in _read_frames(port)]
    assert frames == [(0x01010101, 0x01010101), (0x04040404, 0x04040404), (0x04040404, 0x04040404)]
    assert port.stats()["can_overwritten"] == 1 and port.ecan.CANRMP == 0
    # one copy, mid-read: it goes into the freed mailbox 10 and the interrupt's second round takes it
    lib.fw_model_can_deliver(0x103, 0, 8, 1, 1)
    lib.fw_model_can_deliver(0x103, 0, 8, 2, 2)
    lib.fw_model_can_deliver_at_read(6, 1, 0x103, 8, 3, 3)
    assert port.service() == 1
    assert [(f[3], f[4]) for f in _read_frames(port)] == [(1, 1), (2, 2), (3, 3)]


@pytest.mark.parametrize("waiting", [1, 2, 3])
def test_no_frame_reaches_the_application_torn_wherever_frames_land(port, waiting):
    """Joint 3's frames 1..``waiting`` wait in its mailboxes (3: mailbox 2 already overwritten);
    then a frame lands ``copies`` times at each data-register read the interrupt makes in turn.
    Every frame the application gets is one frame whole (its MDL and MDH of one frame). Before,
    a frame that landed while an overwritten mailbox was read again tore that second read (the
    3rd frame's MDL with the new one's MDH), and was cleared with it unseen."""
    lib = port.lib
    lib.fw_model_can_deliver_at_read.argtypes = [ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint32,
                                                 ctypes.c_uint16, ctypes.c_uint32, ctypes.c_uint32]
    for reads in range(1, 13):
        for copies in (1, 2, 3):
            assert port.power_on() == 0
            for k in range(1, waiting + 1):
                lib.fw_model_can_deliver(0x103, 0, 8, 0x01010101 * k, 0x01010101 * k)
            lib.fw_model_can_deliver_at_read(reads, copies, 0x103, 8, 0x09090909, 0x09090909)
            port.service()
            frames = [(f[3], f[4]) for f in _read_frames(port)]
            assert all(lo == hi for lo, hi in frames), (reads, copies, frames)
            assert port.ecan.CANRMP == 0


def _seq_frames(port, fid: int = 0x103) -> list[tuple[int, int]]:
    """(MDL, MDH) of the frames of ``fid`` the application gets (the tests' frames: MDL = n, MDH = n | 0x100)."""
    out, f = [], CanFrame()
    while port.lib.hal_can_read(ctypes.byref(f)):
        if f.id == fid:
            out.append((f.mdl, f.mdh))
    return out


def test_a_mailbox_that_keeps_changing_through_every_re_read_is_left_pending(port):
    """Joint 3's frames 1 and 2 wait in mailboxes 10 and 2; then a new frame lands at every mailbox
    data-register read of one whole interrupt, so mailbox 2 changes while each of its
    CAN_READ_TRIES reads is made, in both rounds. The interrupt must give up on it: mailbox 2 left
    pending (its CANRMP bit still set), nothing torn delivered, the frames it did deliver in order,
    and every frame delivered, still in a mailbox or lost (counted, or held in CANRML). Once the bus is quiet,
    the next interrupt delivers the two frames still in the mailboxes, in order, and the count
    closes: delivered + can_overwritten + the losses CANRML cannot show (the model counts those)
    = sent. A port that, after its last read, delivered that read instead (a `break` for the
    `return`) passed every test here: the model landed frames at only one read."""
    lib = port.lib
    for n in (1, 2):
        lib.fw_model_can_deliver(0x103, 0, 8, n, n | 0x100)
    port.land_at_reads([(r, 0x103, 2 + r, (2 + r) | 0x100) for r in range(1, 65)])
    assert lib.fw_model_dispatch(regs.ECAN0INTA) == 1
    left = lib.fw_model_can_disarm()
    assert 0 < left < 64                                    # the frames kept coming to the interrupt's end
    sent = 2 + 64 - left
    assert port.ecan.CANRMP & 0x0404 == 0x0404              # mailboxes 10 and 2 still pending
    first = _seq_frames(port)
    assert first and all(hi == lo | 0x100 for lo, hi in first), first           # none torn
    assert [lo for lo, _ in first] == sorted({lo for lo, _ in first})            # in order
    st = port.stats()   # (a loss CANRML holds is counted when mailbox 2 is next read)
    assert len(first) + 2 + st["can_overwritten"] + (port.ecan.CANRML >> 2 & 1) + port.model_state().rml_hidden \
        == sent
    assert port.service() == 1 and port.ecan.CANRMP == 0
    second = _seq_frames(port)
    assert len(second) == 2 and all(hi == lo | 0x100 for lo, hi in second)
    assert first[-1][0] < second[0][0] < second[1][0] == sent                    # the newest last
    st = port.stats()
    assert len(first) + len(second) + st["can_overwritten"] + port.model_state().rml_hidden == sent


def _joint3_after(port, waiting: int, at_reads=(), at_accesses=(), other=()) -> tuple[list[int], int]:
    """Joint 3's frames 1..``waiting`` wait in its mailboxes, one frame of each of ``other`` in
    theirs; frames waiting + 1, ... land at ``at_reads`` (mailbox data-register reads), then at
    ``at_accesses`` (eCAN register accesses), numbered in that order; every interrupt is taken.
    The frames joint 3's mailboxes gave the application (whole, numbered) and the number sent."""
    lib = port.lib
    for n in range(1, waiting + 1):
        lib.fw_model_can_deliver(0x103, 0, 8, n, n | 0x100)
    for fid in other:
        lib.fw_model_can_deliver(fid, 0, 8, 0xAA, 0xAA)
    n = waiting
    for every, ats in ((False, at_reads), (True, at_accesses)):
        port.land_at_reads([(a, 0x103, n + k, (n + k) | 0x100) for k, a in enumerate(ats, 1)], every_access=every)
        n += len(ats)
    port.service()
    assert lib.fw_model_can_landings_left() == 0 and port.ecan.CANRMP == 0
    frames = _seq_frames(port)
    assert all(hi == lo | 0x100 for lo, hi in frames), frames
    return [lo for lo, _ in frames], n


def _lost(port) -> int:
    """Frames lost in the mailboxes: counted by the port, and those CANRML could not show (model)."""
    return port.stats()["can_overwritten"] + port.model_state().rml_hidden


def test_a_frame_that_lands_in_the_freed_protected_mailbox_during_a_re_read_comes_first(port):
    """Frames 1 and 2 wait in mailboxes 10 and 2. While mailbox 2 is read (its MSGCTRL, the 4th
    data-register read), frame 3 lands in the freed mailbox 10 and frame 4 over mailbox 2. Frame 3
    is the older: the port takes mailbox 10 before it reads mailbox 2 again. It read mailbox 2
    again first, and the application got 1, 4, 3."""
    got, sent = _joint3_after(port, 2, at_reads=(4, 4))
    assert got == [1, 3, 4] and len(got) + _lost(port) == sent == 4


def test_a_frame_that_lands_in_the_unprotected_mailbox_after_the_snapshot_is_taken_with_its_pair(port):
    """Frame 1 waits in mailbox 10, and joint 4's frame in mailbox 11. Frame 2 lands while mailbox
    10 is read (mailbox 10 full: into mailbox 2, after the interrupt read CANRMP); frame 3 at the
    next data-register read, into the freed mailbox 10. The port looks at CANRMP again once
    mailbox 10 is freed and takes mailbox 2 at once. It went by its first look: mailbox 2 waited
    for the second round, behind frame 3 in mailbox 10 (1, 3, 2)."""
    got, sent = _joint3_after(port, 1, at_reads=(2, 4), other=(0x104,))
    assert got == [1, 2, 3] and len(got) + _lost(port) == sent == 3


def test_a_frame_that_lands_while_a_changed_mailbox_is_read_again_is_delivered_or_counted(port):
    """Frames 1 and 2 wait in mailboxes 10 and 2; frames 3 and 4 land during mailbox 2's first read
    (its 4th and 5th data-register reads: 3 into the freed mailbox 10, 4 over mailbox 2), and frame
    5 at the ``at``-th eCAN access, from the one after frame 4 to the interrupt's last (26: its
    second round finds nothing pending), mailbox 2's re-read with them.
    Whatever the access, every frame is delivered in order or counted as lost. Mailbox 2 was read
    again while mailbox 10 was full: frame 5, landing between that read's CANRML read and its clear
    (access 15 then), overwrote frame 4 and the clear erased the CANRML bit (4 lost, not counted),
    and 5 came before 3. Now mailbox 10 is taken first, so frame 5 goes there."""
    for at in range(13, 27):
        assert port.power_on() == 0
        got, sent = _joint3_after(port, 2, at_reads=(4, 5), at_accesses=(at,))
        assert got == sorted(set(got)) and got[0] == 1 and got[-1] == 5, (at, got)
        assert len(got) + _lost(port) == sent == 5, (at, got)


def test_two_frames_wherever_they_land_in_order_and_counted_but_in_the_known_window(port):
    """Joint 3's frames 1..``waiting`` wait (1 to 3), then two frames land at any two of the
    interrupts' first 30 eCAN accesses. No frame is ever torn; all are delivered in order or
    counted as lost, except when both land from the access after mailbox 10 is freed (its clear
    is access 6) to mailbox 2's clear (access 10): a CANRMP read, mailbox 2's MSGID and CANRML
    reads, the clear. The first refills mailbox 10, the second goes over mailbox 2 before it is
    read: newer than mailbox 10's, and delivered first (README.md, "Known limits"). This pins that
    window: a change that moved or closed it shows here."""
    import itertools

    window = range(7, 11)
    for waiting in (1, 2, 3):
        for a, b in itertools.combinations_with_replacement(range(1, 31), 2):
            assert port.power_on() == 0
            lib = port.lib
            for n in range(1, waiting + 1):
                lib.fw_model_can_deliver(0x103, 0, 8, n, n | 0x100)
            port.land_at_reads([(a, 0x103, waiting + 1, (waiting + 1) | 0x100),
                                (b, 0x103, waiting + 2, (waiting + 2) | 0x100)], every_access=True)
            port.service()
            sent = waiting + 2 - lib.fw_model_can_disarm()
            frames = _seq_frames(port)
            assert all(hi == lo | 0x100 for lo, hi in frames), (waiting, a, b, frames)
            got = [lo for lo, _ in frames]
            right = got == sorted(got) and len(got) + _lost(port) == sent and port.ecan.CANRMP == 0
            assert right or (a in window and b in window), (waiting, a, b, got)
    # the window is real: frames 3 and 4 there, behind 1 and 2
    assert port.power_on() == 0
    got, sent = _joint3_after(port, 2, at_accesses=(7, 10))
    assert got == [1, 4, 3] and len(got) + _lost(port) == sent - 1   # and frame 2 lost uncounted


def test_a_full_can_queue_drops_and_counts_the_newest(port):
    for k in range(40):
        port.can_frame(0x101 + k % 7, k.to_bytes(4, "little") + bytes(4))
    frames = _read_frames(port)
    assert [f[3] for f in frames] == list(range(32))
    assert port.stats()["can_dropped"] == 8 and port.stats()["can_frames"] == 40


# ---- SCI-A (vision) ------------------------------------------------------------------------

def test_vision_octets_arrive_in_order_whatever_the_chunks(port):
    data = bytes(range(256)) * 2
    for chunk in (1, 5, 16):
        port.sci_octets(data, chunk=chunk)
        assert _read_octets(port) == data
    assert port.stats()["sci_octets"] == 3 * len(data) and port.stats()["sci_fifo_overflows"] == 0


def test_a_fifo_overflow_and_a_framing_error_are_counted_and_cleared(port):
    lib = port.lib
    burst = np.arange(20, dtype=np.uint16)
    assert lib.fw_model_sci_rx(burst.ctypes.data, 20) == 16        # 4 octets found the FIFO full
    assert lib.fw_model_pending(SCIRXINTA)
    port.service()
    assert _read_octets(port) == bytes(range(16)) and port.stats()["sci_fifo_overflows"] == 1
    lib.fw_model_sci_rx_error()
    port.sci_octets(b"\x10\x20")
    assert _read_octets(port) == b"\x10\x20"                       # kept: the parser's CRC judges them
    assert port.stats()["sci_errors"] == 1 and not lib.fw_model_pending(SCIRXINTA)
    assert port.scia.SCICTL1 & 0x20                                  # back out of the software reset
    port.sci_octets(b"\x30")
    assert _read_octets(port) == b"\x30" and port.stats()["sci_errors"] == 1
    assert port.stats()["sci_fifo_overflows"] == 1                 # the flag was cleared with the first


def test_a_full_vision_queue_drops_and_counts(port):
    port.sci_octets(bytes(1100))
    assert len(_read_octets(port)) == 1024 and port.stats()["sci_dropped"] == 76


# ---- SCI-B (RS485 commands) ------------------------------------------------------------------

def test_a_command_frame_leaves_whole_with_the_driver_enabled_until_its_last_stop_bit(port):
    frame = bytes((7 * k + 3) & 0xFF for k in range(77))      # the longest: 8 joints
    assert _rs485_write(port, frame) == 77 and port.de
    assert port.lib.fw_model_pending(SCITXINTB)
    port.service()
    assert bytes(port.line) == frame and not port.de
    assert port.scib.SCIFFTX & SCIFF_IENA == 0                        # interrupt off until the next frame
    st = port.model_state()
    assert st.tx_fifo_overflows == 0 and st.clear_while_sending == 0
    assert port.stats()["rs485_frames"] == 1 and port.stats()["rs485_de_timeouts"] == 0


def test_the_transmit_interrupt_comes_only_to_refill_and_to_release_the_driver(port):
    """With the line taking one octet between two looks at the interrupts: 77 octets take the
    first fill (16), a refill each time 4 are left (up to 12 each: 6 refills for the other 61),
    one interrupt when the FIFO runs empty (the FIFO level is set to 0 once the queue is empty)
    and none in between."""
    frame = bytes(range(77))
    assert _rs485_write(port, frame) == 77
    taken = port.service(shift=1)
    assert bytes(port.line) == frame and not port.de
    assert taken == 1 + 6 + 1


def test_the_transmitter_takes_a_frame_whole_or_not_at_all(port):
    assert _rs485_write(port, bytes(200)) == 200
    assert _rs485_write(port, bytes(100)) == 0                       # 56 octets of room: none taken
    assert port.stats()["rs485_refused"] == 1
    port.service()
    assert len(port.line) == 200
    assert _rs485_write(port, bytes(range(100))) == 100
    port.service()
    assert bytes(port.line[200:]) == bytes(range(100))


def test_the_driver_is_released_after_a_bounded_wait_if_txempty_never_comes(port):
    port.lib.fw_model_set_shift_polls(3)
    _rs485_write(port, b"\x01\x02")
    port.service()
    assert not port.de and port.stats()["rs485_de_timeouts"] == 0 and port.model_state().clear_while_sending == 0
    port.lib.fw_model_set_shift_polls(60000)                       # a stuck shift register
    _rs485_write(port, b"\x03")
    port.service()
    assert not port.de and port.stats()["rs485_de_timeouts"] == 1 and port.model_state().clear_while_sending == 1


# ---- time base and control task --------------------------------------------------------------

def test_the_microsecond_clock_counts_up_from_timer_1s_count_down(port):
    lib = port.lib
    for t in (0, 1, 20000, 2 ** 31, 2 ** 32 - 1):
        lib.fw_model_set_time_us(t)
        assert lib.hal_time_us() == t
        assert port.timer1.TIM == 0xFFFFFFFF - t


def test_the_control_task_runs_in_timer_0s_interrupt_preemptible_by_group_9_only(port):
    acks = port.model_state().pie_acks[0]
    port.task(20000)
    st = port.model_state()
    assert st.pie_acks[0] == acks + 1                              # group 1 acknowledged
    assert (st.ier_at_clock, st.intm_at_clock) == (M_INT9, 0)       # while the task reads its clock
    assert port.ier.value == M_INT1 | M_INT9 and st.intm == 1        # restored on return
    assert port.lib.fw_model_pending(TINT0)


def test_every_routine_acknowledges_its_pie_group_or_the_group_stops(port):
    """The PIE sends no interrupt of a group whose PIEACK bit is set (the model too, now: it counted
    the writes but let the next interrupt through, so a routine that forgot its PIEACK passed every
    test here, while on the part it stops CAN, vision and RS485 at once)."""
    port.pie.PIEACK = 0x0100                                      # group 9 waiting for its acknowledgement
    port.lib.fw_model_sci_rx(np.ones(1, np.uint16).ctypes.data, 1)
    assert port.lib.fw_model_pending(SCIRXINTA) and port.lib.fw_model_dispatch(SCIRXINTA) == 0
    port.pie.PIEACK = 0
    port.sci_octets(b"\x02")
    _rs485_write(port, bytes(40))
    port.can_frame(0x104, bytes(8))
    assert _read_octets(port) == b"\x01\x02" and len(_read_frames(port)) == 1 and bytes(port.line) == bytes(40)
    port.task(20000)
    port.task(40000)                                              # group 1 acknowledged by the first
    assert port.pie.PIEACK == 0


# ---- the whole firmware --------------------------------------------------------------------

@pytest.fixture(scope="module")
def recordings():
    from lce_ctrl.firmware.app_replay import record_bench_run

    return {name: record_bench_run("fig12", name, 3.0) for name in (None, "all")}


@pytest.mark.parametrize("faults", [None, "all"])
def test_a_bench_recording_through_port_and_application_gives_the_host_digest(recordings, faults):
    """fig12 for 3 s (150 ticks), fault-free and under ``all`` (its outages moved into the run):
    the application, fed through the port's mailboxes, FIFOs and queues, computes and sends the
    same octets as on the host library the bench ran."""
    rec = recordings[faults]
    port = PortModel(rec.core_sources)
    d = replay_on_port_model(rec, port)
    assert d == rec.digest and d.tasks == 150 and d.tx_octets > 10000
    st = port.stats()
    assert st["can_frames"] == d.can_frames and st["sci_octets"] == d.sci_octets
    assert st["rs485_frames"] * 69 == d.tx_octets                     # 7 joints: 69-octet frames
    assert st["can_dropped"] == st["sci_dropped"] == st["can_overwritten"] == st["rs485_de_timeouts"] == 0
    if faults is None:   # and the replay can tell: one octet changed changes the digest
        changed = replay_on_port_model(rec.with_sci_octet_changed(100), port)
        assert changed.crc32 != rec.digest.crc32


def test_a_recording_with_a_remote_frame_gives_the_host_digest_on_the_port(recordings):
    """A remote frame of joint 3's identifier reaches the application through its mailbox (RTR set),
    as on the host library and with --core f28335; the replay dropped it, so its digest differed."""
    import dataclasses

    from lce_ctrl.firmware.app_replay import replay_on_host

    rec = recordings[None]
    at = [k for k, e in enumerate(rec.events) if e[0] == "task"][10]
    events = rec.events[:at] + [("can", 0x103, 2, 0, b"")] + rec.events[at:]
    rec2 = dataclasses.replace(rec, label=rec.label + ", remote frame", events=events, digest=None)
    host = replay_on_host(rec2)
    assert host != rec.digest
    assert replay_on_port_model(rec2) == host


# ---- builds ---------------------------------------------------------------------------------

def _port_files() -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(PORT_DIR.iterdir()) if p.suffix in (".c", ".h")}


def test_the_port_follows_the_firmware_c_rules():
    from test_firmware_build import _rule_violations

    files = _port_files()
    assert {"fw_port_f28335.c", "fw_port_f28335.h", "fw_port_regs.h", BOARD_MAIN} <= set(files)
    # the board's main returns int, as C99 has it (the only int)
    files[BOARD_MAIN] = files[BOARD_MAIN].replace("int main(void)", "main(void)")
    assert [v for name, text in files.items() for v in _rule_violations(name, text)] == []


def test_the_queues_shared_with_the_interrupts_are_volatile_slots_and_indices():
    """C orders volatile accesses only among themselves: with plain slots the compiler may store
    hal_rs485_write's octets after its tx_head store (the transmit interrupt, preempting the task,
    would send stale octets) or read a CAN / SCI slot after the task's tail store (the receive
    interrupt could refill it first)."""
    import re

    text = (PORT_DIR / "fw_port_f28335.c").read_text()
    for name in ("can_q", "can_head", "can_tail", "sci_q", "sci_head", "sci_tail", "tx_q", "tx_head", "tx_tail"):
        decl = re.search(rf"^static ([^;=]*)\b{name}\b[^;]*;", text, re.M)
        assert decl is not None and "volatile" in decl.group(1).split(), (name, decl and decl.group(0))


def test_the_port_is_warning_free_with_a_16_bit_int_and_the_board_main_compiles():
    from test_firmware_build import INT16_FLAGS, STRICT, _int16_cc

    inc = [f"-I{d}" for d in (PORT_DIR, MODEL_DIR, FIRMWARE_DIR / "src", FIRMWARE_DIR / "generated")]
    srcs = [str(PORT_DIR / "fw_port_f28335.c"), str(MODEL_DIR / "f28335_model.c")]
    gcc = shutil.which("gcc")
    if gcc is not None:
        r = subprocess.run([gcc, *STRICT, "-ffreestanding", "-fsyntax-only", "-DFW_PORT_REG_MODEL", *inc,
                            str(PORT_DIR / BOARD_MAIN)], capture_output=True, text=True)
        assert r.returncode == 0 and r.stderr == "", r.stderr
    cc = _int16_cc()
    if cc is None:
        pytest.skip("no clang with the MSP430 target (Debian: apt-get install clang)")
    r = subprocess.run([cc, *INT16_FLAGS, "-DFW_PORT_REG_MODEL", *inc, *srcs, str(PORT_DIR / BOARD_MAIN)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr


# ---- the bench with the port in the loop (--core f28335) ---------------------------------------

def _bench_run(tmp_path, core: str, faults: str | None) -> tuple[bytes, bytes, dict]:
    from lce_ctrl.bench.run import BenchOptions, run_bench
    from lce_ctrl.firmware.app_replay import fault_profile
    from lce_ctrl.transports.can_bus import resolve_link

    out = tmp_path / f"{core}-{faults}"
    m = run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", fault_profile(faults, 2.0),
                               faults_spec=faults, out=out, core=core, duration_s=2.0))
    return (out / "states.csv").read_bytes(), (out / "rs485_tx.bin").read_bytes(), m


@pytest.mark.parametrize("faults", [None, "all"])
def test_a_bench_run_with_the_port_in_the_loop_equals_the_firmware_core(tmp_path, faults):
    states, tx, m = _bench_run(tmp_path, "f28335", faults)
    states_fw, tx_fw, _ = _bench_run(tmp_path, "firmware", faults)
    assert states == states_fw and tx == tx_fw and len(tx) > 6000
    fw = m["bench"]["parser_stats"]["firmware"]
    port = fw["port_f28335"]
    assert port["can_frames"] == fw["can_feedback"]["frames"] > 0 and port["filtered_frames"] == 0
    assert fw["mismatch"]["inputs"] == 0 and 90 <= port["rs485_frames"] <= fw["status"]["tasks"] == 100
    if faults is None:   # (rs485_tx.bin also holds the noise octets a fault profile injects on the line)
        assert port["rs485_frames"] * 69 == len(tx)


def test_the_port_core_counts_the_frames_its_mailboxes_filter(cfg):
    from lce_ctrl.core import make_core
    from lce_ctrl.law.default import build_paper_law

    core = make_core("f28335", build_paper_law(cfg))
    core.attach(None, None, 0.01, 0.05, 0.05, 4)
    core.can_rx(0.0, 0x101, bytes(8))
    core.can_rx(0.0, 0x101, bytes(8), extended=True)
    core.can_rx(0.0, 0x100, bytes(8))                  # the drive chain's heartbeat: no mailbox takes it
    core.can_rx(0.0, 0x101, bytes(8), error=True)
    r = core.control_task(0.02)
    s = core.stats()
    assert s["port_f28335"]["filtered_frames"] == 3 and s["can_feedback"]["frames"] == 1
    assert r.rx_left == 0 and not r.ran
    with pytest.raises(ValueError, match="slave"):
        core.attach(None, None, 0.01, 0.05, 0.05, 4, slave=0)


def test_the_port_core_refuses_a_robot_of_more_joints_naming_itself(cfg):
    """A 9-joint robot with --core f28335 is refused before anything is built, and the message
    names --core f28335 (it said --core firmware, which the user had not asked for)."""
    import math

    from lce_ctrl.config import ConfigError
    from lce_ctrl.firmware.f28335_port import PortFirmwareCore
    from lce_ctrl.law.default import build_paper_law

    nine = cfg.with_overrides(link_lengths_mm=(88.0,) * 9, joint_min_rad=(-math.pi / 2,) * 9,
                              joint_max_rad=(math.pi / 2,) * 9, joint_speed_max_rad_s=(3.0,) * 9,
                              source="nine.toml")
    with pytest.raises(ConfigError, match=r"expected at most 8 joints with --core f28335 .*--core c, ref32 or casadi64"):
        PortFirmwareCore(build_paper_law(nine))


def test_timer_0_runs_at_the_period_the_core_was_exported_for(cfg):
    """lce_core.h carries the dt_s it was exported for (LCE_CORE_PERIOD_US); the port's Timer 0
    takes it, so a 10 ms core is not run every 20 ms."""
    from lce_ctrl.codegen import generate
    from lce_ctrl.law.default import build_paper_law

    sources = dict(generate(build_paper_law(cfg.with_overrides(dt_s=0.01))).sources)
    assert "#define LCE_CORE_PERIOD_US 10000uL" in sources["lce_core.h"]
    port = PortModel(sources)
    assert port.power_on() == 0
    assert (port.timer0.PRD, port.timer0.TPR) == (9999, 149)
    shipped = (FIRMWARE_DIR / "generated" / "lce_core.h").read_text()
    assert "#define LCE_CORE_PERIOD_US 20000uL" in shipped
