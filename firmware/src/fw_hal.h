/*
 * fw_hal.h - the hardware the application layer needs, and nothing else.
 *
 * Implemented by firmware/host/fw_hal_host.c (queues driven by the bench through
 * ctypes) and, on the TMS320F28335, by firmware/port/f28335 (eCAN mailboxes 0..15 as
 * receive mailboxes with CANMC.DBO = 1, SCI-A RX FIFO, SCI-B + RS485 driver enable
 * for the drives, CPU Timer 1 as the microsecond time base; its README).
 * All functions are non-blocking.  Octets are uint16_t values 0..255.
 *
 * The application calls these from the control task only (fw_app.h).  A port that fills
 * software queues in its receive interrupts (the 16-deep SCI FIFO holds less than one
 * packet: it has to) shares each queue between one producer (the interrupt, which only
 * writes its head) and one consumer (hal_*_read in the task, which only writes its tail);
 * 16-bit indices are read and written atomically on the C28x, so no lock is needed (the slots
 * are volatile like the indices: C orders only volatile accesses among themselves).  Size
 * the queues for one task period of input plus margin and count what they drop.
 */
#ifndef FW_HAL_H
#define FW_HAL_H

#include <stdint.h>
#include "fw_can.h"

/* Read one received frame from the CAN mailboxes: 1 if *f was filled, 0 if none pending. */
uint16_t hal_can_read(fw_can_frame_t *f);
/* Queue one frame for transmission (MDL/MDH as in fw_can.h): 1 if accepted. */
uint16_t hal_can_write(const fw_can_frame_t *f);
/* Up to max received SCI octets into buf: the number read. */
uint16_t hal_sci_read(uint16_t *buf, uint16_t max);
/* Queue the n octets of one frame on the RS485 transmitter (the port drives DE), all or none:
 * n if they fit, else 0 and nothing queued.  A Modbus RTU frame cut short is no frame, and the
 * next one would follow it without the 3.5-character silence that delimits RTU frames.
 * All or none keeps frames whole; it does not space them: a frame queued while the one before
 * is still going out follows it without that silence.  The control task writes one frame per
 * period, and a frame (77 octets at most: 0.85 ms at the port's 1 Mbaud 8E1) takes well under one,
 * so the silence is the rest of the period; a task that overruns its period can break it. */
uint16_t hal_rs485_write(const uint16_t *buf, uint16_t n);
/* Free-running microseconds, counting up (wraps modulo 2^32; compare by unsigned difference).
 * The F28335's CPU timers count down: with Timer 1 at PRD = 0xFFFFFFFF and a 1 MHz tick
 * (prescaler TDDRH:TDDR = 149 at SYSCLKOUT = 150 MHz) return 0xFFFFFFFF - TIM; the raw TIM
 * would make every age wrap to about 2^32 us and hold for ever. */
uint32_t hal_time_us(void);

#endif /* FW_HAL_H */
