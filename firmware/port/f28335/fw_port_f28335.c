/*
 * fw_port_f28335.c - fw_hal.h on the TMS320F28335: eCAN-A, SCI-A, SCI-B + RS485 driver
 * enable, CPU Timers 0 and 1 (fw_port_f28335.h for the choices, README.md for the board).
 *
 * Registers are named as in C2000Ware's DSP2833x headers and reached only through
 * fw_port_regs.h; the bit values below carry the names of the F2833x reference guides
 * (eCAN: SPRUEU1, SCI: SPRUFZ5, CPU timers: SPRUFB0).  The host test runs this file
 * against a register model (tests/test_firmware_port_f28335.py); it has not run on a board.
 */
#include "fw_port_f28335.h"
#include "fw_port_regs.h"
#include "fw_app.h"
#include "fw_hal.h"

/* ---- register bits ------------------------------------------------------------------ */
#define CANMC_ABO 0x00000080uL      /* auto bus-on after bus-off */
#define CANMC_DBO 0x00000400uL      /* data byte order: least significant byte first */
#define CANMC_CCR 0x00001000uL      /* change configuration request (bit timing) */
#define CANMC_SCB 0x00002000uL      /* eCAN mode (32 mailboxes) */
#define CANES_CCE 0x00000010uL      /* change configuration enabled */
#define CANIOC_FUNC 0x00000008uL    /* CANTIOC.TXFUNC / CANRIOC.RXFUNC: the pins are CAN pins */
#define CANGIM_I0EN 0x00000001uL    /* mailbox interrupts on line ECAN0INT */
#define MSGID_IDE 0x80000000uL
#define MSGID_STD_SHIFT 18u         /* a standard identifier sits in MSGID bits 28..18 */
#define MSGCTRL_DLC 0x0000000FuL
#define MSGCTRL_RTR 0x00000010uL
/* 1 Mbit/s from the 75 MHz eCAN clock (SYSCLKOUT / 2): BRP = 5, 15 time quanta per bit
 * (TSEG1 = 11, TSEG2 = 3, sync 1: sample point 80 %), SJW = 2.  CANBTC fields: BRPREG 23..16,
 * SJWREG 9..8, SAM 7, TSEG1REG 6..3, TSEG2REG 2..0, each the value minus one.  BRPREG, TSEG1REG
 * and TSEG2REG are those of C2000Ware's InitECana at 150 MHz; InitECana leaves SJW at 1 quantum
 * and sets SAM (three samples): here SJW = 2 (<= TSEG2) and one sample, the usual choice at
 * 1 Mbit/s */
#define CANBTC_1MBIT ((4uL << 16) | (1uL << 8) | (10uL << 3) | 2uL)
#define ECAN_CCE_POLLS 100000uL
#define CAN_READ_TRIES 4u          /* reads of an unprotected mailbox per interrupt round */

#define SCICCR_8N1 0x0007u          /* 8 data bits, 1 stop bit, no parity, idle-line mode */
#define SCICCR_PARITYENA 0x0020u
#define SCICCR_EVEN 0x0040u
/* Modbus RTU's default character: 8 data bits, even parity, 1 stop bit (11 bits) */
#define SCICCR_8E1 (SCICCR_8N1 | SCICCR_PARITYENA | SCICCR_EVEN)
#define SCICTL1_RXENA 0x0001u
#define SCICTL1_TXENA 0x0002u
#define SCICTL1_SWRESET 0x0020u
#define SCICTL1_RXERRINTENA 0x0040u
#define SCICTL2_TXEMPTY 0x0040u
#define SCIRXST_RXERROR 0x0080u
#define SCIFF_LEVEL 0x001Fu         /* TXFFIL / RXFFIL */
#define SCIFF_IENA 0x0020u          /* TXFFIENA / RXFFIENA */
#define SCIFF_INTCLR 0x0040u        /* TXFFINTCLR / RXFFINTCLR (write 1) */
#define SCIFF_ST 0x1F00u            /* TXFFST / RXFFST: octets in the FIFO */
#define SCIFF_ST_SHIFT 8u
#define SCIFF_FIFORESET 0x2000u     /* TXFIFOXRESET / RXFIFORESET: 0 holds the FIFO in reset */
#define SCIFFTX_SCIFFENA 0x4000u
#define SCIFFTX_SCIRST 0x8000u
#define SCIFFRX_OVRCLR 0x4000u
#define SCIFFRX_OVF 0x8000u
#define SCI_FIFO_DEPTH 16u
#define TX_REFILL_LEVEL 4u          /* refill when 4 octets are left: no gap between characters */

#define TCR_TSS 0x0010u             /* stop */
#define TCR_TRB 0x0020u             /* reload TIM from PRD, the prescaler from TPR/TPRH */
#define TCR_TIE 0x4000u
#define TCR_TIF 0x8000u             /* write 1 to clear */
#define PIEIER1_TINT0 0x0040u       /* INTx7 */
#define PIEIER9_SCIRXINTA 0x0001u   /* INTx1 */
#define PIEIER9_SCITXINTB 0x0008u   /* INTx4 */
#define PIEIER9_ECAN0INTA 0x0010u   /* INTx5 */

#define RX_MAILBOXES (2u * FW_CAN_MAX_JOINTS)          /* j + 8 (protected) and j, j = 0..7 */
#define RX_MASK ((1uL << RX_MAILBOXES) - 1uL)
#define PROTECTED_MASK (RX_MASK & ~((1uL << FW_CAN_MAX_JOINTS) - 1uL))
#define DE_BIT (1uL << FW_PORT_DE_GPIO)

#if FW_PORT_DE_GPIO > 31u
#error "FW_PORT_DE_GPIO must be a GPIO of port A (0..31)"
#endif

/* ---- queues: one interrupt writes head, the control task writes tail (16-bit: atomic) ----
 * The slots are volatile too: C orders volatile accesses only among themselves, so with plain
 * slots the compiler may move hal_rs485_write's stores past its tx_head store (the interrupt,
 * which preempts the task, would send stale octets), or the task's slot reads past its tail
 * store (the interrupt could refill the slot first). */
static volatile fw_can_frame_t can_q[FW_PORT_CAN_Q];
static volatile uint16_t can_head;
static volatile uint16_t can_tail;
static volatile uint16_t sci_q[FW_PORT_SCI_Q];
static volatile uint16_t sci_head;
static volatile uint16_t sci_tail;
static volatile uint16_t tx_q[FW_PORT_TX_Q];
static volatile uint16_t tx_head;   /* written by hal_rs485_write (the task) */
static volatile uint16_t tx_tail;   /* written by the SCI-B transmit interrupt */
static fw_port_stats_t stats;

static volatile struct MBOX *mailbox(uint16_t k)
{
    return &((volatile struct MBOX *)(volatile void *)&ECanaMboxes)[k];
}

static void ecan_init(void)
{
    uint16_t k;
    uint32_t polls;
    FW_WR32(ECanaRegs.CANTIOC.all, CANIOC_FUNC);
    FW_WR32(ECanaRegs.CANRIOC.all, CANIOC_FUNC);
    FW_WR32(ECanaRegs.CANMC.all, FW_RD32(ECanaRegs.CANMC.all) | CANMC_SCB | CANMC_DBO | CANMC_ABO);
    FW_WR32(ECanaRegs.CANME.all, 0uL);               /* identifiers are written while disabled */
    for (k = 0u; k < 32u; ++k) {
        FW_WR32(mailbox(k)->MSGCTRL.all, 0uL);       /* random after reset */
    }
    FW_WR32(ECanaRegs.CANTA.all, 0xFFFFFFFFuL);      /* write one to clear */
    FW_WR32(ECanaRegs.CANRMP.all, 0xFFFFFFFFuL);
    FW_WR32(ECanaRegs.CANGIF0.all, 0xFFFFFFFFuL);
    FW_WR32(ECanaRegs.CANGIF1.all, 0xFFFFFFFFuL);
    /* bit timing: only with the change-configuration handshake */
    FW_WR32(ECanaRegs.CANMC.all, FW_RD32(ECanaRegs.CANMC.all) | CANMC_CCR);
    for (polls = 0uL; (FW_RD32(ECanaRegs.CANES.all) & CANES_CCE) == 0uL; ++polls) {
        if (polls >= ECAN_CCE_POLLS) {
            stats.ecan_config_timeouts += 1uL;
            break;
        }
    }
    FW_WR32(ECanaRegs.CANBTC.all, CANBTC_1MBIT);
    FW_WR32(ECanaRegs.CANMC.all, FW_RD32(ECanaRegs.CANMC.all) & ~CANMC_CCR);
    for (polls = 0uL; (FW_RD32(ECanaRegs.CANES.all) & CANES_CCE) != 0uL; ++polls) {
        if (polls >= ECAN_CCE_POLLS) {
            stats.ecan_config_timeouts += 1uL;
            break;
        }
    }
    for (k = 0u; k < RX_MAILBOXES; ++k) {
        uint32_t id = FW_CAN_BASE_ID + 1uL + (uint32_t)(k % FW_CAN_MAX_JOINTS);
        FW_WR32(mailbox(k)->MSGID.all, id << MSGID_STD_SHIFT);   /* IDE = AME = AAM = 0: this id only */
    }
    FW_WR32(ECanaRegs.CANMD.all, RX_MASK);           /* receive */
    FW_WR32(ECanaRegs.CANOPC.all, PROTECTED_MASK);   /* j + 8 keeps its frame; j takes the next */
    FW_WR32(ECanaRegs.CANMIL.all, 0uL);              /* line 0 */
    FW_WR32(ECanaRegs.CANMIM.all, RX_MASK);
    FW_WR32(ECanaRegs.CANGIM.all, CANGIM_I0EN);
    FW_WR32(ECanaRegs.CANME.all, RX_MASK);
}

static void sci_vision_init(void)
{
    FW_WR16(SciaRegs.SCICTL1.all, 0u);                          /* in software reset */
    FW_WR16(SciaRegs.SCICCR.all, SCICCR_8N1);
    FW_WR16(SciaRegs.SCIHBAUD, 0u);
    FW_WR16(SciaRegs.SCILBAUD, FW_PORT_SCI_BRR);
    FW_WR16(SciaRegs.SCICTL2.all, 0u);                          /* the FIFO interrupts instead */
    FW_WR16(SciaRegs.SCIFFTX.all, SCIFFTX_SCIRST | SCIFFTX_SCIFFENA);
    FW_WR16(SciaRegs.SCIFFRX.all, SCIFF_IENA | 1u);             /* interrupt at every octet (held in reset) */
    FW_WR16(SciaRegs.SCIFFCT.all, 0u);
    FW_WR16(SciaRegs.SCICTL1.all, SCICTL1_RXENA | SCICTL1_RXERRINTENA | SCICTL1_SWRESET);
    FW_WR16(SciaRegs.SCIFFRX.all, SCIFF_FIFORESET | SCIFFRX_OVRCLR | SCIFF_INTCLR | SCIFF_IENA | 1u);
}

static void sci_rs485_init(void)
{
    FW_WR16(ScibRegs.SCICTL1.all, 0u);
    FW_WR16(ScibRegs.SCICCR.all, SCICCR_8E1);
    FW_WR16(ScibRegs.SCIHBAUD, 0u);
    FW_WR16(ScibRegs.SCILBAUD, FW_PORT_SCI_BRR);
    FW_WR16(ScibRegs.SCICTL2.all, 0u);
    FW_WR16(ScibRegs.SCIFFTX.all, SCIFFTX_SCIRST | SCIFFTX_SCIFFENA);   /* interrupt off until a frame */
    FW_WR16(ScibRegs.SCIFFRX.all, 0u);              /* the drives' echo is not read */
    FW_WR16(ScibRegs.SCIFFCT.all, 0u);
    FW_WR16(ScibRegs.SCICTL1.all, SCICTL1_TXENA | SCICTL1_SWRESET);
    FW_WR16(ScibRegs.SCIFFTX.all, SCIFFTX_SCIRST | SCIFFTX_SCIFFENA | SCIFF_FIFORESET | SCIFF_INTCLR);
}

static void de_pin_init(void)
{
    uint16_t shift = (uint16_t)((FW_PORT_DE_GPIO % 16u) * 2u);
    FW_WR32(GpioDataRegs.GPACLEAR.all, DE_BIT);                 /* receive (driver off) first */
    if (FW_PORT_DE_GPIO < 16u) {
        FW_WR32(GpioCtrlRegs.GPAMUX1.all, FW_RD32(GpioCtrlRegs.GPAMUX1.all) & ~(3uL << shift));
    } else {
        FW_WR32(GpioCtrlRegs.GPAMUX2.all, FW_RD32(GpioCtrlRegs.GPAMUX2.all) & ~(3uL << shift));
    }
    FW_WR32(GpioCtrlRegs.GPADIR.all, FW_RD32(GpioCtrlRegs.GPADIR.all) | DE_BIT);
}

static void timers_init(void)
{
    /* Timer 1: free-running microseconds, counting down from 0xFFFFFFFF (fw_hal.h) */
    FW_WR16(CpuTimer1Regs.TCR.all, TCR_TSS);
    FW_WR16(CpuTimer1Regs.TPR.all, FW_PORT_TIMER_TDDR);
    FW_WR16(CpuTimer1Regs.TPRH.all, 0u);
    FW_WR32(CpuTimer1Regs.PRD.all, 0xFFFFFFFFuL);
    FW_WR16(CpuTimer1Regs.TCR.all, TCR_TSS | TCR_TRB);
    /* Timer 0: the control period, PRD + 1 ticks of 1 us */
    FW_WR16(CpuTimer0Regs.TCR.all, TCR_TSS);
    FW_WR16(CpuTimer0Regs.TPR.all, FW_PORT_TIMER_TDDR);
    FW_WR16(CpuTimer0Regs.TPRH.all, 0u);
    FW_WR32(CpuTimer0Regs.PRD.all, FW_PORT_PERIOD_US - 1uL);
    FW_WR16(CpuTimer0Regs.TCR.all, TCR_TSS | TCR_TRB | TCR_TIF | TCR_TIE);
    /* start both (TSS = 0) */
    FW_WR16(CpuTimer1Regs.TCR.all, 0u);
    FW_WR16(CpuTimer0Regs.TCR.all, TCR_TIE);
}

static void interrupts_init(void)
{
    PieVectTable.TINT0 = &fw_port_timer0_isr;
    PieVectTable.ECAN0INTA = &fw_port_ecan0_isr;
    PieVectTable.SCIRXINTA = &fw_port_scia_rx_isr;
    PieVectTable.SCITXINTB = &fw_port_scib_tx_isr;
    FW_WR16(PieCtrlRegs.PIEIER1.all, FW_RD16(PieCtrlRegs.PIEIER1.all) | PIEIER1_TINT0);
    FW_WR16(PieCtrlRegs.PIEIER9.all, FW_RD16(PieCtrlRegs.PIEIER9.all) | PIEIER9_SCIRXINTA | PIEIER9_SCITXINTB
                                         | PIEIER9_ECAN0INTA);
    IER |= M_INT1 | M_INT9;
}

void fw_port_init(void)
{
    fw_port_stats_t zero = {0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL};
    stats = zero;
    can_head = can_tail = 0u;
    sci_head = sci_tail = 0u;
    tx_head = tx_tail = 0u;
    InitECanaGpio();   /* C2000Ware: pin mux and qualification of CANRXA / CANTXA, SCIRXDA, SCITXDB */
    InitSciaGpio();
    InitScibGpio();
    EALLOW;
    FW_WR16(SysCtrlRegs.LOSPCP.all, 0u);   /* LSPCLK = SYSCLKOUT: 1 Mbaud needs it (SPI, McBSP too) */
    ecan_init();
    de_pin_init();
    interrupts_init();
    EDIS;
    sci_vision_init();
    sci_rs485_init();
    timers_init();
}

const fw_port_stats_t *fw_port_stats(void) { return &stats; }

uint32_t fw_port_rx_pending(void)
{
    return (uint32_t)(uint16_t)(can_head - can_tail) + (uint32_t)(uint16_t)(sci_head - sci_tail);
}

/* ---- fw_hal.h ----------------------------------------------------------------------- */
uint16_t hal_can_read(fw_can_frame_t *f)
{
    if (can_tail == can_head) {
        return 0u;
    }
    {
        const volatile fw_can_frame_t *q = &can_q[can_tail % FW_PORT_CAN_Q];
        f->id = q->id;
        f->flags = q->flags;
        f->dlc = q->dlc;
        f->mdl = q->mdl;
        f->mdh = q->mdh;
    }
    can_tail = (uint16_t)(can_tail + 1u);
    return 1u;
}

uint16_t hal_can_write(const fw_can_frame_t *f)
{
    (void)f;   /* the controller sends no CAN traffic */
    return 0u;
}

uint16_t hal_sci_read(uint16_t *buf, uint16_t max)
{
    uint16_t n = 0u;
    while (n < max && sci_tail != sci_head) {
        buf[n] = sci_q[sci_tail % FW_PORT_SCI_Q];
        sci_tail = (uint16_t)(sci_tail + 1u);
        n = (uint16_t)(n + 1u);
    }
    return n;
}

uint16_t hal_rs485_write(const uint16_t *buf, uint16_t n)
{
    uint16_t k;
    uint16_t used = (uint16_t)(tx_head - tx_tail);
    if (n == 0u) {
        return 0u;
    }
    if (n > (uint16_t)(FW_PORT_TX_Q - used)) {
        stats.rs485_refused += 1uL;
        return 0u;   /* all or none (fw_hal.h) */
    }
    for (k = 0u; k < n; ++k) {
        tx_q[(uint16_t)(tx_head + k) % FW_PORT_TX_Q] = (uint16_t)(buf[k] & 0xFFu);
    }
    tx_head = (uint16_t)(tx_head + n);   /* the frame is complete before the interrupt sees it */
    stats.rs485_frames += 1uL;
    FW_WR32(GpioDataRegs.GPASET.all, DE_BIT);
    /* the FIFO interrupt at <= 4 octets: it comes at once, the FIFO being empty or nearly */
    FW_WR16(ScibRegs.SCIFFTX.all, (uint16_t)((FW_RD16(ScibRegs.SCIFFTX.all) & (SCIFFTX_SCIRST | SCIFFTX_SCIFFENA
                                              | SCIFF_FIFORESET)) | SCIFF_INTCLR | SCIFF_IENA | TX_REFILL_LEVEL));
    return n;
}

uint32_t hal_time_us(void)
{
    return 0xFFFFFFFFuL - FW_RD32(CpuTimer1Regs.TIM.all);
}

/* ---- interrupts --------------------------------------------------------------------- */
__interrupt void fw_port_timer0_isr(void)
{
    /* the CPU saved IER on entry and restores it on return */
    IER = M_INT9;                                    /* only the receive / transmit group may preempt */
    FW_WR16(PieCtrlRegs.PIEACK.all, PIEACK_GROUP1);
    EINT;
    fw_app_control_task();
    DINT;
}

/* one mailbox's frame into the queue (or counted as dropped) */
static void put_frame(uint32_t id, uint32_t ctrl, uint32_t mdl, uint32_t mdh)
{
    stats.can_frames += 1uL;
    if ((uint16_t)(can_head - can_tail) >= FW_PORT_CAN_Q) {
        stats.can_dropped += 1uL;
        return;
    }
    {
        volatile fw_can_frame_t *f = &can_q[can_head % FW_PORT_CAN_Q];
        f->id = (id & MSGID_IDE) != 0uL ? (id & 0x1FFFFFFFuL) : ((id >> MSGID_STD_SHIFT) & 0x7FFuL);
        f->flags = (uint16_t)(((id & MSGID_IDE) != 0uL ? FW_CAN_FLAG_EXT : 0u)
                              | ((ctrl & MSGCTRL_RTR) != 0uL ? FW_CAN_FLAG_RTR : 0u));
        f->dlc = (uint16_t)(ctrl & MSGCTRL_DLC);
        f->mdl = mdl;
        f->mdh = mdh;
    }
    can_head = (uint16_t)(can_head + 1u);
}

/* A joint's mailboxes: j + 8 has overwrite protection, j none.  The eCAN puts a frame into the
 * highest-numbered free one, so into j + 8 first, and with both full it overwrites j (CANRML):
 * while both are full, j + 8 holds the older frame.  Freeing j + 8 while j holds a frame would
 * break that (the next frame goes into j + 8, newer than j's), so once j + 8 is freed CANRMP is
 * read again and j, if full, taken at once; and j + 8 is taken before j is read again.  Frames
 * still come out of order, or one is lost uncounted, if two frames of the joint land between
 * the clearing of j + 8 and that of j (README.md, "Known limits"). */

/* j + 8: its frame cannot change while it is read; freed after */
static void take_protected(uint16_t k)
{
    volatile struct MBOX *mb = mailbox(k);
    uint32_t id = FW_RD32(mb->MSGID.all);
    uint32_t ctrl = FW_RD32(mb->MSGCTRL.all);
    uint32_t mdl = FW_RD32(mb->MDL.all);
    uint32_t mdh = FW_RD32(mb->MDH.all);
    FW_WR32(ECanaRegs.CANRMP.all, 1uL << k);         /* write one to clear */
    put_frame(id, ctrl, mdl, mdh);
}

/* j: a frame that lands while j is read tears what is read, and one that lands between the read
 * and the clearing of CANRMP would be cleared with it, unseen.  So j is freed first, then read,
 * then CANRMP is looked at again: a frame that landed meanwhile set it, and j is read again (what
 * was read before is counted as overwritten: the newer frame replaces it).  That frame found
 * j + 8 full, so j + 8's frame is the older one: it is taken first.  After CAN_READ_TRIES such
 * reads both are left pending, in that order, for the next round or interrupt. */
static void take_unprotected(uint16_t j)
{
    volatile struct MBOX *mb = mailbox(j);
    uint32_t bit = 1uL << j;
    uint32_t id = FW_RD32(mb->MSGID.all);
    uint32_t ctrl;
    uint32_t mdl;
    uint32_t mdh;
    uint16_t tries = 0u;
    for (;;) {
        uint32_t rmp;
        if ((FW_RD32(ECanaRegs.CANRML.all) & bit) != 0uL) {
            stats.can_overwritten += 1uL;            /* lost before this read (CANRML) */
        }
        FW_WR32(ECanaRegs.CANRMP.all, bit);          /* free j (CANRML with it), then read it */
        ctrl = FW_RD32(mb->MSGCTRL.all);
        mdl = FW_RD32(mb->MDL.all);
        mdh = FW_RD32(mb->MDH.all);
        rmp = FW_RD32(ECanaRegs.CANRMP.all);
        if ((rmp & bit) == 0uL) {
            break;                                   /* nothing landed: read whole */
        }
        stats.can_overwritten += 1uL;                /* maybe torn: the newer frame replaces it */
        tries = (uint16_t)(tries + 1u);
        if (tries >= CAN_READ_TRIES) {
            return;                                  /* j + 8 full too: the next round, in order */
        }
        if ((rmp & (bit << FW_CAN_MAX_JOINTS)) != 0uL) {
            take_protected((uint16_t)(j + FW_CAN_MAX_JOINTS));   /* older than j's new frame */
        }
    }
    put_frame(id, ctrl, mdl, mdh);
}

__interrupt void fw_port_ecan0_isr(void)
{
    uint16_t j;
    uint16_t rounds;
    for (rounds = 0u; rounds < 2u; ++rounds) {
        uint32_t pending = FW_RD32(ECanaRegs.CANRMP.all) & RX_MASK;
        if (pending == 0uL) {
            break;
        }
        for (j = 0u; j < FW_CAN_MAX_JOINTS; ++j) {
            uint32_t lo = 1uL << j;
            uint32_t hi = lo << FW_CAN_MAX_JOINTS;
            if ((pending & hi) != 0uL) {
                take_protected((uint16_t)(j + FW_CAN_MAX_JOINTS));
                pending |= FW_RD32(ECanaRegs.CANRMP.all) & lo;   /* j, also if it filled meanwhile */
            }
            if ((pending & lo) != 0uL) {
                take_unprotected(j);
            }
        }
    }
    FW_WR16(PieCtrlRegs.PIEACK.all, PIEACK_GROUP9);   /* frames still pending interrupt again */
}

__interrupt void fw_port_scia_rx_isr(void)
{
    uint16_t ff = FW_RD16(SciaRegs.SCIFFRX.all);
    uint16_t n = (uint16_t)((ff & SCIFF_ST) >> SCIFF_ST_SHIFT);
    uint16_t k;
    for (k = 0u; k < n && k < SCI_FIFO_DEPTH; ++k) {
        uint16_t octet = (uint16_t)(FW_RD16(SciaRegs.SCIRXBUF.all) & 0xFFu);
        stats.sci_octets += 1uL;
        if ((uint16_t)(sci_head - sci_tail) >= FW_PORT_SCI_Q) {
            stats.sci_dropped += 1uL;
        } else {
            sci_q[sci_head % FW_PORT_SCI_Q] = octet;
            sci_head = (uint16_t)(sci_head + 1u);
        }
    }
    if ((ff & SCIFFRX_OVF) != 0u) {
        stats.sci_fifo_overflows += 1uL;
    }
    if ((FW_RD16(SciaRegs.SCIRXST.all) & SCIRXST_RXERROR) != 0u) {
        /* a framing / parity / overrun / break error stops the receiver until a software reset;
         * the octets in the FIFO were kept: the vision parser's CRC judges them */
        uint16_t ctl1 = FW_RD16(SciaRegs.SCICTL1.all);
        stats.sci_errors += 1uL;
        FW_WR16(SciaRegs.SCICTL1.all, ctl1 & (uint16_t)~SCICTL1_SWRESET);
        FW_WR16(SciaRegs.SCICTL1.all, ctl1 | SCICTL1_SWRESET);
    }
    FW_WR16(SciaRegs.SCIFFRX.all, (uint16_t)((ff & (SCIFF_FIFORESET | SCIFF_IENA | SCIFF_LEVEL))
                                             | SCIFFRX_OVRCLR | SCIFF_INTCLR));
    FW_WR16(PieCtrlRegs.PIEACK.all, PIEACK_GROUP9);
}

__interrupt void fw_port_scib_tx_isr(void)
{
    uint16_t keep = (uint16_t)(FW_RD16(ScibRegs.SCIFFTX.all) & (SCIFFTX_SCIRST | SCIFFTX_SCIFFENA | SCIFF_FIFORESET));
    uint16_t queued = (uint16_t)((FW_RD16(ScibRegs.SCIFFTX.all) & SCIFF_ST) >> SCIFF_ST_SHIFT);
    while (queued < SCI_FIFO_DEPTH && tx_tail != tx_head) {
        FW_WR16(ScibRegs.SCITXBUF, tx_q[tx_tail % FW_PORT_TX_Q]);
        tx_tail = (uint16_t)(tx_tail + 1u);
        queued = (uint16_t)(queued + 1u);
    }
    if (tx_tail != tx_head) {
        FW_WR16(ScibRegs.SCIFFTX.all, keep | SCIFF_INTCLR | SCIFF_IENA | TX_REFILL_LEVEL);
    } else if ((FW_RD16(ScibRegs.SCIFFTX.all) & SCIFF_ST) != 0u) {
        FW_WR16(ScibRegs.SCIFFTX.all, keep | SCIFF_INTCLR | SCIFF_IENA);   /* again when the FIFO is empty */
    } else {
        /* the last character is in the shift register: release the bus after its stop bit */
        uint16_t polls = 0u;
        while ((FW_RD16(ScibRegs.SCICTL2.all) & SCICTL2_TXEMPTY) == 0u) {
            polls = (uint16_t)(polls + 1u);
            if (polls >= FW_PORT_DE_WAIT_POLLS) {
                stats.rs485_de_timeouts += 1uL;
                break;
            }
        }
        FW_WR32(GpioDataRegs.GPACLEAR.all, DE_BIT);
        FW_WR16(ScibRegs.SCIFFTX.all, keep | SCIFF_INTCLR);                  /* interrupt off */
    }
    FW_WR16(PieCtrlRegs.PIEACK.all, PIEACK_GROUP9);
}
