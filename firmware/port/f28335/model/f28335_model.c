/*
 * f28335_model.c - the registers of DSP28x_Project.h (model) in RAM, with the side effects
 * listed in f28335_model.h.  Host test code only.
 */
#include "f28335_model.h"

volatile struct ECAN_REGS ECanaRegs;
volatile struct ECAN_MBOXES ECanaMboxes;
volatile struct SCI_REGS SciaRegs;
volatile struct SCI_REGS ScibRegs;
volatile struct CPUTIMER_REGS CpuTimer0Regs;
volatile struct CPUTIMER_REGS CpuTimer1Regs;
volatile struct GPIO_CTRL_REGS GpioCtrlRegs;
volatile struct GPIO_DATA_REGS GpioDataRegs;
volatile struct PIE_CTRL_REGS PieCtrlRegs;
volatile struct SYS_CTRL_REGS SysCtrlRegs;
volatile struct PIE_VECT_TABLE PieVectTable;
volatile uint16_t IER;
volatile uint16_t IFR;

#define FIFO 16u
#define CANMC_CCR ((uint32_t)0x00001000uL)
#define CANES_CCE ((uint32_t)0x00000010uL)
#define SCIFF_ST 0x1F00u
#define SCIFF_LEVEL 0x001Fu
#define SCIFF_IENA 0x0020u
#define SCIFF_FIFORESET 0x2000u
#define SCIFFRX_OVRCLR 0x4000u
#define SCIFFRX_OVF 0x8000u
#define SCICTL1_SWRESET 0x0020u
#define SCICTL1_RXERRINTENA 0x0040u
#define TCR_TSS 0x0010u
#define TCR_TRB 0x0020u
#define TCR_TIE 0x4000u
#define TCR_TIF 0x8000u

static fw_model_state_t st;
static uint16_t eallow;
static uint16_t rx_fifo[FIFO];
static uint16_t rx_len;
static uint16_t rx_ovf;
static uint16_t rx_error;
static uint16_t tx_fifo[FIFO];
static uint16_t tx_len;
static uint16_t shift_busy;   /* SCICTL2 reads until the shift register is empty */
static uint16_t shift_polls = 3u;
/* fw_model_can_land_at_read / _at_access: frames armed to land at chosen eCAN register accesses */
#define LANDINGS 64u
static uint32_t data_reads;              /* mailbox data-register reads since the reset */
static uint32_t ecan_accesses;           /* eCAN register accesses (reads and writes) since the reset */
static uint16_t landings;                /* armed, not yet landed: slots 0 .. landings - 1, in arming order */
static uint32_t land_at[LANDINGS];       /* the counter value whose access they land during */
static uint16_t land_kind[LANDINGS];     /* 0: counts data_reads, 1: ecan_accesses */
static uint32_t land_frame[LANDINGS][4]; /* id, dlc, mdl, mdh */

#define IS16(r, field) ((r) == &(field).all)

/* whether r lies in the register block that starts at base and is n bytes long */
static uint16_t in_block(volatile void *r, volatile void *base, uintptr_t n)
{
    uintptr_t at = (uintptr_t)r;
    uintptr_t b = (uintptr_t)base;
    return (uint16_t)(at >= b && at < b + n);
}

/* EALLOW-protected: all of the system control and the GPIO control registers, and of the
 * eCAN's, CANMC, CANBTC, CANGIM, CANMIM, CANTIOC and CANRIOC (and CANTSC, not used) */
static uint16_t protected16(volatile uint16_t *r)
{
    return in_block(r, &SysCtrlRegs, sizeof SysCtrlRegs);
}

static uint16_t protected32(volatile uint32_t *r)
{
    return (uint16_t)(r == &ECanaRegs.CANMC.all || r == &ECanaRegs.CANBTC.all || r == &ECanaRegs.CANTIOC.all
                      || r == &ECanaRegs.CANRIOC.all || r == &ECanaRegs.CANMIM.all || r == &ECanaRegs.CANGIM.all
                      || r == &ECanaRegs.CANTSC || in_block(r, &GpioCtrlRegs, sizeof GpioCtrlRegs));
}

/* the mailbox a register of ECanaMboxes belongs to (-1: not a mailbox register), and which one */
static int16_t mailbox_of(volatile uint32_t *r, uint16_t *field)
{
    uintptr_t base = (uintptr_t)(volatile void *)&ECanaMboxes;
    uintptr_t at = (uintptr_t)(volatile void *)r;
    if (at < base || at >= base + sizeof ECanaMboxes) {
        return -1;
    }
    *field = (uint16_t)(((at - base) % sizeof(struct MBOX)) / sizeof(uint32_t));
    return (int16_t)((at - base) / sizeof(struct MBOX));
}

static volatile struct MBOX *mbox(uint16_t k)
{
    return &((volatile struct MBOX *)(volatile void *)&ECanaMboxes)[k];
}

void fw_model_eallow(uint16_t on) { eallow = on; }
void fw_model_intm(uint16_t disabled) { st.intm = disabled; }

void InitSysCtrl(void) {}
void InitPieCtrl(void) {}
void InitPieVectTable(void) {}
void InitECanaGpio(void) { st.gpio_init_calls += 1uL; }
void InitSciaGpio(void) { st.gpio_init_calls += 1uL; }
void InitScibGpio(void) { st.gpio_init_calls += 1uL; }

void fw_model_reset(void)
{
    fw_model_state_t zero = {0uL, 0uL, 0uL, 0uL, {0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL, 0uL}, 0uL, 0u, 0u, 1u,
                             0uL};
    static const struct ECAN_REGS e0;   /* static: all zero */
    static const struct ECAN_MBOXES m0;
    static const struct SCI_REGS s0;
    static const struct CPUTIMER_REGS t0;
    static const struct GPIO_CTRL_REGS g0;
    static const struct GPIO_DATA_REGS d0;
    static const struct PIE_CTRL_REGS p0;
    static const struct SYS_CTRL_REGS c0;
    static const struct PIE_VECT_TABLE v0;
    uint16_t k;
    st = zero;
    ECanaRegs = e0;
    ECanaMboxes = m0;
    for (k = 0u; k < 32u; ++k) {
        mbox(k)->MSGCTRL.all = 0x5A5A5A5AuL;   /* random after reset: the port must clear it */
    }
    SciaRegs = s0;
    ScibRegs = s0;
    CpuTimer0Regs = t0;
    CpuTimer1Regs = t0;
    CpuTimer0Regs.TCR.all = TCR_TSS;   /* ... and stopped, as after reset */
    CpuTimer1Regs.TCR.all = TCR_TSS;
    GpioCtrlRegs = g0;
    GpioDataRegs = d0;
    PieCtrlRegs = p0;
    SysCtrlRegs = c0;
    SysCtrlRegs.HISPCP.all = 0x0001u;   /* after reset: HSPCLK = SYSCLKOUT / 2 */
    SysCtrlRegs.LOSPCP.all = 0x0002u;   /* after reset: LSPCLK = SYSCLKOUT / 4 */
    PieVectTable = v0;
    IER = 0u;
    eallow = 0u;
    rx_len = rx_ovf = rx_error = 0u;
    tx_len = shift_busy = 0u;
    shift_polls = 3u;
    data_reads = ecan_accesses = 0uL;
    landings = 0u;
}

const fw_model_state_t *fw_model_state(void) { return &st; }

static uint16_t arm_landing(uint16_t kind, uint16_t n, uint32_t std_id, uint16_t dlc, uint32_t mdl, uint32_t mdh)
{
    if (n == 0u || landings >= LANDINGS) {
        return 0u;
    }
    land_kind[landings] = kind;
    land_at[landings] = (kind == 0u ? data_reads : ecan_accesses) + n;
    land_frame[landings][0] = std_id;
    land_frame[landings][1] = dlc;
    land_frame[landings][2] = mdl;
    land_frame[landings][3] = mdh;
    landings = (uint16_t)(landings + 1u);
    return 1u;
}

uint16_t fw_model_can_land_at_read(uint16_t reads, uint32_t std_id, uint16_t dlc, uint32_t mdl, uint32_t mdh)
{
    return arm_landing(0u, reads, std_id, dlc, mdl, mdh);
}

uint16_t fw_model_can_land_at_access(uint16_t accesses, uint32_t std_id, uint16_t dlc, uint32_t mdl, uint32_t mdh)
{
    return arm_landing(1u, accesses, std_id, dlc, mdl, mdh);
}

void fw_model_can_deliver_at_read(uint16_t reads, uint16_t copies, uint32_t std_id, uint16_t dlc, uint32_t mdl,
                                  uint32_t mdh)
{
    uint16_t k;
    for (k = 0u; k < copies; ++k) {
        (void)arm_landing(0u, reads, std_id, dlc, mdl, mdh);
    }
}

uint16_t fw_model_can_landings_left(void) { return landings; }

uint16_t fw_model_can_disarm(void)
{
    uint16_t left = landings;
    landings = 0u;
    return left;
}

/* an eCAN register access by the port (data: a mailbox data-register read): the frames armed for
 * it land, in arming order, before the access takes effect */
static void ecan_access(uint16_t data)
{
    uint16_t k;
    uint16_t kept = 0u;
    ecan_accesses += 1uL;
    data_reads += data;
    for (k = 0u; k < landings; ++k) {
        if (land_at[k] == (land_kind[k] == 0u ? data_reads : ecan_accesses) && (land_kind[k] != 0u || data != 0u)) {
            (void)fw_model_can_deliver(land_frame[k][0], 0u, (uint16_t)land_frame[k][1], land_frame[k][2],
                                       land_frame[k][3]);
        } else {
            uint16_t w;
            land_kind[kept] = land_kind[k];
            land_at[kept] = land_at[k];
            for (w = 0u; w < 4u; ++w) {
                land_frame[kept][w] = land_frame[k][w];
            }
            kept = (uint16_t)(kept + 1u);
        }
    }
    landings = kept;
}

static uint16_t is_ecan(volatile uint32_t *r)
{
    return (uint16_t)(in_block(r, &ECanaRegs, sizeof ECanaRegs) || in_block(r, &ECanaMboxes, sizeof ECanaMboxes));
}

uint32_t fw_model_rd32(volatile uint32_t *r)
{
    uint16_t field = 0u;
    if (is_ecan(r)) {
        ecan_access((uint16_t)(mailbox_of(r, &field) >= 0 && field > 0u));
    }
    if (r == &GpioDataRegs.GPASET.all || r == &GpioDataRegs.GPACLEAR.all || r == &GpioDataRegs.GPATOGGLE.all) {
        return 0uL;
    }
    if (r == &CpuTimer1Regs.TIM.all) {
        st.ier_at_clock = IER;
        st.intm_at_clock = st.intm;
    }
    return *r;
}

void fw_model_wr32(volatile uint32_t *r, uint32_t v)
{
    uint16_t field = 0u;
    int16_t k;
    if (is_ecan(r)) {
        ecan_access(0u);
    }
    k = mailbox_of(r, &field);
    if (protected32(r) && !eallow) {
        st.eallow_violations += 1uL;
        return;
    }
    /* SPRU074 / SPRUEU1 mailbox layout: MSGID only while the mailbox is disabled; MSGCTRL,
     * MDL and MDH while it is disabled or a transmit mailbox */
    if (k >= 0 && (ECanaRegs.CANME.all & (1uL << k)) != 0uL
        && (field == 0u || (ECanaRegs.CANMD.all & (1uL << k)) != 0uL)) {
        st.config_violations += 1uL;
        return;
    }
    if (r == &ECanaRegs.CANRMP.all) {
        ECanaRegs.CANRMP.all &= ~v;
        ECanaRegs.CANRML.all &= ~v;
    } else if (r == &ECanaRegs.CANTA.all || r == &ECanaRegs.CANAA.all || r == &ECanaRegs.CANGIF0.all
               || r == &ECanaRegs.CANGIF1.all) {
        *r &= ~v;
    } else if (r == &ECanaRegs.CANMC.all) {
        *r = v;
        ECanaRegs.CANES.all = (v & CANMC_CCR) != 0uL ? (ECanaRegs.CANES.all | CANES_CCE)
                                                      : (ECanaRegs.CANES.all & ~CANES_CCE);
    } else if (r == &ECanaRegs.CANBTC.all) {
        if ((ECanaRegs.CANES.all & CANES_CCE) == 0uL) {
            st.config_violations += 1uL;
        } else {
            *r = v;
        }
    } else if (r == &ECanaRegs.CANES.all || r == &ECanaRegs.CANRML.all) {
        /* read-only */
    } else if (r == &GpioDataRegs.GPASET.all) {
        GpioDataRegs.GPADAT.all |= v;
    } else if (r == &GpioDataRegs.GPACLEAR.all) {
        if (v != 0uL && (tx_len > 0u || shift_busy > 0u)) {
            st.clear_while_sending += 1uL;
        }
        GpioDataRegs.GPADAT.all &= ~v;
    } else if (r == &GpioDataRegs.GPATOGGLE.all) {
        GpioDataRegs.GPADAT.all ^= v;
    } else {
        *r = v;
    }
}

static uint16_t fifo_rx_view(void)
{
    uint16_t kept = (uint16_t)(SciaRegs.SCIFFRX.all & (SCIFF_LEVEL | SCIFF_IENA | SCIFF_FIFORESET));
    uint16_t level = (uint16_t)(kept & SCIFF_LEVEL);
    return (uint16_t)(kept | (uint16_t)(rx_len << 8) | (rx_ovf ? SCIFFRX_OVF : 0u)
                      | (level != 0u && rx_len >= level ? 0x0080u : 0u));
}

static uint16_t fifo_tx_view(void)
{
    uint16_t kept = (uint16_t)(ScibRegs.SCIFFTX.all & 0xE03Fu);
    uint16_t level = (uint16_t)(kept & SCIFF_LEVEL);
    return (uint16_t)(kept | (uint16_t)(tx_len << 8) | (tx_len <= level ? 0x0080u : 0u));
}

uint16_t fw_model_rd16(volatile uint16_t *r)
{
    if (IS16(r, SciaRegs.SCIRXBUF)) {
        uint16_t v = 0u;
        uint16_t k;
        if (rx_len > 0u) {
            v = rx_fifo[0];
            for (k = 1u; k < rx_len; ++k) {
                rx_fifo[k - 1u] = rx_fifo[k];
            }
            rx_len = (uint16_t)(rx_len - 1u);
        }
        return v;
    }
    if (IS16(r, SciaRegs.SCIFFRX)) {
        return fifo_rx_view();
    }
    if (IS16(r, SciaRegs.SCIRXST)) {
        return rx_error ? 0x0090u : 0u;   /* RXERROR | FE */
    }
    if (IS16(r, ScibRegs.SCIFFTX)) {
        return fifo_tx_view();
    }
    if (IS16(r, ScibRegs.SCICTL2)) {
        uint16_t empty = 0u;
        if (tx_len == 0u) {
            if (shift_busy > 0u) {
                shift_busy = (uint16_t)(shift_busy - 1u);
            } else {
                empty = 1u;
            }
        }
        return (uint16_t)((empty ? 0x0040u : 0u) | (tx_len < FIFO ? 0x0080u : 0u));
    }
    return *r;
}

void fw_model_wr16(volatile uint16_t *r, uint16_t v)
{
    if (protected16(r) && !eallow) {
        st.eallow_violations += 1uL;
        return;
    }
    if (r == &ScibRegs.SCITXBUF) {
        if (tx_len >= FIFO) {
            st.tx_fifo_overflows += 1uL;
        } else {
            tx_fifo[tx_len] = (uint16_t)(v & 0xFFu);
            tx_len = (uint16_t)(tx_len + 1u);
        }
        ScibRegs.SCITXBUF = v;
    } else if (IS16(r, ScibRegs.SCIFFTX)) {
        ScibRegs.SCIFFTX.all = (uint16_t)(v & 0xE03Fu);
        if ((v & SCIFF_FIFORESET) == 0u) {
            tx_len = 0u;
        }
    } else if (IS16(r, SciaRegs.SCIFFRX)) {
        SciaRegs.SCIFFRX.all = (uint16_t)(v & (SCIFF_LEVEL | SCIFF_IENA | SCIFF_FIFORESET));
        if ((v & SCIFFRX_OVRCLR) != 0u) {
            rx_ovf = 0u;
        }
        if ((v & SCIFF_FIFORESET) == 0u) {
            rx_len = 0u;
        }
    } else if (IS16(r, SciaRegs.SCICTL1)) {
        SciaRegs.SCICTL1.all = v;
        if ((v & SCICTL1_SWRESET) == 0u) {
            rx_error = 0u;
        }
    } else if (IS16(r, SciaRegs.SCIRXBUF) || IS16(r, SciaRegs.SCIRXST)) {
        /* read-only */
    } else if (IS16(r, PieCtrlRegs.PIEACK)) {
        uint16_t g;
        for (g = 0u; g < 12u; ++g) {
            if ((v & (1u << g)) != 0u) {
                st.pie_acks[g] += 1uL;
            }
        }
        PieCtrlRegs.PIEACK.all = (uint16_t)(PieCtrlRegs.PIEACK.all & (uint16_t)~v);   /* write one to clear */
    } else if (IS16(r, CpuTimer0Regs.TCR) || IS16(r, CpuTimer1Regs.TCR)) {
        volatile struct CPUTIMER_REGS *t = IS16(r, CpuTimer0Regs.TCR) ? &CpuTimer0Regs : &CpuTimer1Regs;
        t->TCR.all = (uint16_t)(v & (uint16_t)~(TCR_TIF | TCR_TRB));
        if ((v & TCR_TRB) != 0u) {
            t->TIM.all = t->PRD.all;
        }
    } else {
        *r = v;
    }
}

int16_t fw_model_can_deliver(uint32_t std_id, uint16_t rtr, uint16_t dlc, uint32_t mdl, uint32_t mdh)
{
    int16_t k;
    for (k = 31; k >= 0; --k) {
        uint32_t bit = 1uL << k;
        volatile struct MBOX *m = mbox((uint16_t)k);
        if ((ECanaRegs.CANME.all & bit) == 0uL || (ECanaRegs.CANMD.all & bit) == 0uL
            || (m->MSGID.all & 0x80000000uL) != 0uL || ((m->MSGID.all >> 18) & 0x7FFuL) != std_id) {
            continue;
        }
        if ((ECanaRegs.CANRMP.all & bit) != 0uL) {
            if ((ECanaRegs.CANOPC.all & bit) != 0uL) {
                continue;   /* protected: the next matching mailbox */
            }
            if ((ECanaRegs.CANRML.all & bit) != 0uL) {
                st.rml_hidden += 1uL;   /* lost, and RML cannot show it: it is set already */
            }
            ECanaRegs.CANRML.all |= bit;
        }
        m->MSGCTRL.all = (m->MSGCTRL.all & ~(uint32_t)0x1Fu) | (uint32_t)(dlc & 0xFu) | (rtr ? (uint32_t)0x10u : (uint32_t)0u);
        m->MDL.all = mdl;
        m->MDH.all = mdh;
        ECanaRegs.CANRMP.all |= bit;
        return k;
    }
    return -1;
}

uint16_t fw_model_sci_rx(const uint16_t *octets, uint16_t n)
{
    uint16_t k;
    for (k = 0u; k < n; ++k) {
        if (rx_len >= FIFO) {
            rx_ovf = 1u;
            return k;
        }
        rx_fifo[rx_len] = (uint16_t)(octets[k] & 0xFFu);
        rx_len = (uint16_t)(rx_len + 1u);
    }
    return n;
}

void fw_model_sci_rx_error(void) { rx_error = 1u; }

uint16_t fw_model_sci_tx_shift(uint16_t *out, uint16_t max)
{
    uint16_t n = tx_len < max ? tx_len : max;
    uint16_t k;
    for (k = 0u; k < n; ++k) {
        out[k] = tx_fifo[k];
    }
    for (k = n; k < tx_len; ++k) {
        tx_fifo[k - n] = tx_fifo[k];
    }
    tx_len = (uint16_t)(tx_len - n);
    if (n > 0u && tx_len == 0u) {
        shift_busy = shift_polls;   /* the last octet is still being shifted out */
    }
    return n;
}

void fw_model_set_shift_polls(uint16_t busy_polls) { shift_polls = busy_polls; }

void fw_model_set_time_us(uint32_t t_us) { CpuTimer1Regs.TIM.all = 0xFFFFFFFFuL - t_us; }

uint16_t fw_model_pending(uint16_t line)
{
    switch (line) {
    case FW_MODEL_TINT0:
        return (uint16_t)((CpuTimer0Regs.TCR.all & (TCR_TSS | TCR_TIE)) == TCR_TIE);
    case FW_MODEL_ECAN0INTA:
        return (uint16_t)((ECanaRegs.CANGIM.all & 1uL) != 0uL
                          && (ECanaRegs.CANRMP.all & ECanaRegs.CANMIM.all & ~ECanaRegs.CANMIL.all) != 0uL);
    case FW_MODEL_SCIRXINTA: {
        uint16_t ff = fifo_rx_view();
        return (uint16_t)(((ff & SCIFF_IENA) != 0u && (ff & 0x0080u) != 0u)
                          || (rx_error && (SciaRegs.SCICTL1.all & SCICTL1_RXERRINTENA) != 0u));
    }
    case FW_MODEL_SCITXINTB: {
        uint16_t ff = fifo_tx_view();
        return (uint16_t)((ff & SCIFF_IENA) != 0u && (ff & 0x0080u) != 0u);
    }
    default:
        return 0u;
    }
}

uint16_t fw_model_dispatch(uint16_t line)
{
    static const uint16_t group[4] = {1u, 9u, 9u, 9u};
    static const uint16_t pie_bit[4] = {0x0040u, 0x0010u, 0x0001u, 0x0008u};
    PINT vec;
    uint16_t saved_ier;
    uint16_t saved_intm;
    uint16_t saved_eallow;
    uint16_t pieier;
    if (line > FW_MODEL_SCITXINTB) {
        return 0u;
    }
    pieier = group[line] == 1u ? PieCtrlRegs.PIEIER1.all : PieCtrlRegs.PIEIER9.all;
    vec = line == FW_MODEL_TINT0 ? PieVectTable.TINT0
        : line == FW_MODEL_ECAN0INTA ? PieVectTable.ECAN0INTA
        : line == FW_MODEL_SCIRXINTA ? PieVectTable.SCIRXINTA : PieVectTable.SCITXINTB;
    if ((pieier & pie_bit[line]) == 0u || (IER & (1u << (group[line] - 1u))) == 0u || vec == 0) {
        return 0u;
    }
    /* the PIE sends no interrupt of a group whose PIEACK bit is set: it sets the bit as it sends
     * one, and only the routine's write of one to it lets the next through */
    if ((PieCtrlRegs.PIEACK.all & (uint16_t)(1u << (group[line] - 1u))) != 0u) {
        return 0u;
    }
    PieCtrlRegs.PIEACK.all = (uint16_t)(PieCtrlRegs.PIEACK.all | (uint16_t)(1u << (group[line] - 1u)));
    /* the C28x's interrupt entry (SPRU430): IER and ST1 (INTM, EALLOW) go on the stack with the
     * rest of the context, then the IER bit of the interrupt taken is cleared, INTM set and
     * EALLOW cleared; IRET restores them */
    saved_ier = IER;
    saved_intm = st.intm;
    saved_eallow = eallow;
    IER = (uint16_t)(IER & (uint16_t)~(1u << (group[line] - 1u)));
    st.intm = 1u;
    eallow = 0u;
    vec();
    IER = saved_ier;
    st.intm = saved_intm;
    eallow = saved_eallow;
    return 1u;
}
