/*
 * f28335_model.h - a register model of the F28335 peripherals the port uses, for its host
 * test (never linked into the target).  fw_port_regs.h routes every access of the port here;
 * the test (lce_ctrl/firmware/f28335_port.py) plays the other side: the CAN controller's
 * acceptance, the SCI lines, the clock, and the CPU's interrupt entry.
 *
 * Side effects modelled (F2833x reference guides): CANRMP, CANTA, CANGIF0/1, CANAA, PIEACK and
 * the timers' TIF are write-one-to-clear; the PIE sets a group's PIEACK bit as it sends one of
 * the group's interrupts and sends no other of that group until the bit is cleared; clearing an RMP bit clears its RML bit; CANES.CCE
 * follows CANMC.CCR; CANBTC is written only while CCE is set; a mailbox's MSGID only while it
 * is disabled, its MSGCTRL, MDL and MDH only while it is disabled or transmits;
 * EALLOW-protected registers only between EALLOW and EDIS (otherwise the write is ignored and
 * counted); SCIRXBUF reads pop the 16-deep receive FIFO and SCITXBUF writes push the transmit
 * FIFO; SCIFFRX.RXFFST / SCIFFTX.TXFFST count them; RXFFOVF is set when an octet finds the
 * receive FIFO full; SCICTL2.TXEMPTY is clear while octets wait or the last one is in the
 * shift register; GPASET / GPACLEAR set and clear GPADAT bits.
 *
 * Not modelled: the EALLOW protection of the PIE vector table (the port writes it directly,
 * not through fw_port_regs.h; it does so inside its EALLOW block), the reset values of the
 * eCAN (CANMC.CCR and CANES.CCE come up set on the part, 0 here), an RXFFIL of 0, timing.
 */
#ifndef F28335_MODEL_H
#define F28335_MODEL_H

#include <stdint.h>
#include "DSP28x_Project.h"

/* the accesses of fw_port_regs.h */
uint16_t fw_model_rd16(volatile uint16_t *reg);
void fw_model_wr16(volatile uint16_t *reg, uint16_t v);
uint32_t fw_model_rd32(volatile uint32_t *reg);
void fw_model_wr32(volatile uint32_t *reg, uint32_t v);

/* interrupt lines of fw_model_pending / fw_model_dispatch */
#define FW_MODEL_TINT0 0u
#define FW_MODEL_ECAN0INTA 1u
#define FW_MODEL_SCIRXINTA 2u
#define FW_MODEL_SCITXINTB 3u

typedef struct {
    uint32_t eallow_violations;   /* protected-register writes outside EALLOW (ignored) */
    uint32_t config_violations;   /* CANBTC without CCE, MSGID of an enabled mailbox, MSGCTRL / MDL /
                                     MDH of an enabled receive mailbox (ignored) */
    uint32_t tx_fifo_overflows;   /* SCITXBUF written with 16 octets waiting (lost) */
    uint32_t clear_while_sending; /* GPACLEAR writes while SCI-B still had octets to send (an RS485
                                     driver released then cuts the frame's end) */
    uint32_t pie_acks[12];        /* PIEACK writes per group */
    uint32_t gpio_init_calls;     /* InitECanaGpio + InitSciaGpio + InitScibGpio */
    uint16_t ier_at_clock;        /* IER and INTM when hal_time_us last read Timer 1 */
    uint16_t intm_at_clock;
    uint16_t intm;                /* 1: interrupts disabled */
    uint32_t rml_hidden;          /* frames overwritten in a mailbox whose CANRML bit was set already:
                                     lost, and no register shows it (one RML bit per mailbox) */
} fw_model_state_t;

void fw_model_reset(void);
const fw_model_state_t *fw_model_state(void);
/* the eCAN's acceptance of a standard frame: the highest-numbered enabled receive mailbox with
 * this identifier whose previous frame was read, else (overwrite protection off) the one it
 * overwrites (CANRML); the mailbox number, or -1 if none takes it */
int16_t fw_model_can_deliver(uint32_t std_id, uint16_t rtr, uint16_t dlc, uint32_t mdl, uint32_t mdh);
/* frames that land while the interrupt reads a mailbox: one standard data frame arriving during the
 * port's `reads`-th read from now (1 = the next) of a mailbox data register (MSGCTRL, MDL, MDH;
 * MSGID reads are not counted), before the read returns.  Up to 64 may be armed at once, at
 * different reads or at the same one (they land in the order armed); each lands once, through
 * fw_model_can_deliver.  1 if armed, 0 if the table is full or reads is 0.  A reset disarms all. */
uint16_t fw_model_can_land_at_read(uint16_t reads, uint32_t std_id, uint16_t dlc, uint32_t mdl, uint32_t mdh);
/* the same at the port's `accesses`-th eCAN register access from now, counting every read and write
 * of ECanaRegs and ECanaMboxes: the frame lands before the access takes effect (at a CANRMP write:
 * between the port's previous access and that clear).  The two kinds share the table of 64. */
uint16_t fw_model_can_land_at_access(uint16_t accesses, uint32_t std_id, uint16_t dlc, uint32_t mdl, uint32_t mdh);
/* the same frame `copies` times at the `reads`-th read from now (fw_model_can_land_at_read) */
void fw_model_can_deliver_at_read(uint16_t reads, uint16_t copies, uint32_t std_id, uint16_t dlc, uint32_t mdl,
                                  uint32_t mdh);
uint16_t fw_model_can_landings_left(void);   /* armed frames whose read has not come yet */
uint16_t fw_model_can_disarm(void);          /* disarms them all: how many there were */
/* octets arriving on SCI-A's receive line: the number that found room in the FIFO */
uint16_t fw_model_sci_rx(const uint16_t *octets, uint16_t n);
void fw_model_sci_rx_error(void);   /* a framing error: SCIRXST.RXERROR until a software reset */
/* up to max octets leave SCI-B's transmit FIFO on the line; the last one then stays in the
 * shift register for `busy_polls` reads of SCICTL2 (fw_model_set_shift_polls, default 3) */
uint16_t fw_model_sci_tx_shift(uint16_t *out, uint16_t max);
void fw_model_set_shift_polls(uint16_t busy_polls);
void fw_model_set_time_us(uint32_t t_us);   /* Timer 1: TIM = 0xFFFFFFFF - t_us */
/* whether the line's interrupt condition holds (the peripheral side; TINT0: Timer 0 running
 * with TIE set), and the PIE sending it (its group's PIEACK bit set) and the CPU taking it:
 * IER, INTM and EALLOW saved, the group's IER bit cleared, INTM set, EALLOW cleared, the PIE
 * vector called, all three restored (1), or 0 when the PIE (PIEIER, or the group's PIEACK bit
 * not yet cleared) or IER masks it */
uint16_t fw_model_pending(uint16_t line);
uint16_t fw_model_dispatch(uint16_t line);

#endif /* F28335_MODEL_H */
