/*
 * fw_app.h - the controller application: inputs -> core -> RS485 command.
 *
 *   fw_app_init(cfg)        once, before the interrupts are enabled; returns the
 *                           FW_CFG_* problems of cfg (0: none; otherwise do not enable the
 *                           interrupts: the application runs, but not as configured)
 *   fw_app_control_task()   the 20 ms task (CPU Timer 0 interrupt): receive path (drain the
 *                           CAN mailboxes and the SCI receive buffer into the decoders, at
 *                           most FW_SERVICE_MAX_FRAMES frames and FW_SERVICE_MAX_CHUNKS x
 *                           FW_SERVICE_SCI_CHUNK octets), snapshot of the joint feedback,
 *                           watchdogs, core step, Modbus command, fault flags
 *
 * One context only: the decoders, the estimates and the core state belong to the control
 * task, and nothing else in the application touches them.  The receive interrupts of the
 * board port only move mailbox contents and SCI octets into the port's own buffers, which
 * the task drains through hal_can_read / hal_sci_read (fw_hal.h).  There is no receive
 * entry point for the background loop or other interrupts: a second caller would re-enter
 * the parsers on the same state.  A nested call of the task itself (an overrunning task
 * with interrupt nesting enabled) returns at once and counts fw_status_t.reentries.
 *
 * The task mirrors lce_ctrl/bench/harness.py (Harness.tick) step for step, so a bench
 * run with the firmware in the loop reproduces the Python controller's run.
 */
#ifndef FW_APP_H
#define FW_APP_H

#include <stdint.h>
#include "fw_can.h"
#include "fw_vision.h"
#include "lce_core.h"

#define FW_N_JOINTS LCE_CORE_IN_THETA_MEAS_SIZE
#define FW_N_SLOTS (LCE_CORE_IN_OBSTACLES_SIZE / 6)
/* The CAN feedback (one JointState frame per joint) and the Modbus command carry at most
 * FW_CAN_MAX_JOINTS joints: a core exported for a longer arm stops the build here, with one
 * line, instead of with out-of-bounds loop warnings deep in fw_app.c. */
#if FW_N_JOINTS > FW_CAN_MAX_JOINTS
#error "lce_core.h was exported for more joints than the firmware carries (8): export the core for a robot of at most 8 joints"
#endif
/*
 * Receive work per task, bounded whatever arrives (what is left waits for the next task):
 * at most FW_SERVICE_MAX_FRAMES CAN frames and N = FW_SERVICE_MAX_CHUNKS x
 * FW_SERVICE_SCI_CHUNK = 512 SCI octets, twice the largest camera stream (252-octet
 * packets at 50 Hz).  The vision parser's cost per octet does not depend on the data
 * (fw_vision.h), so for any stream a task does at most N = 512 CRC register updates,
 * 2 (N + 251) / 3 + 2 = 510 candidate CRC checks (one 16-step GF(2) product each),
 * 22 N + 251 = 11515 parser steps (look-ahead probes + head-loop iterations) and N + 251
 * octet drops; fw_status_t counts each task's.  Estimated at ~15 cycles per step, ~60 per
 * CRC update, ~120 per check (not measured on the target): ~0.3 million cycles, 2 ms at
 * 150 MHz, before the core step.  (Before: each check walked its candidate, up to 248 CRC
 * updates; a stream of sync + LEN 247 every 3 octets cost ~85,000 CRC updates per 512
 * octets, ~5 million cycles.)  A fault-free period (7 frames, one 72-octet packet) costs
 * about a seventh of the bound.
 */
#define FW_SERVICE_SCI_CHUNK 16u   /* octets per hal_sci_read (the SCI FIFO depth) */
#define FW_SERVICE_MAX_FRAMES 32u  /* CAN frames drained per control task */
#define FW_SERVICE_MAX_CHUNKS 32u  /* SCI chunks per control task */

/* watchdog flag bits (lce_ctrl.bench.watchdog.FLAG_BITS) and application faults */
#define FW_FLAG_FEEDBACK_STALE 0x0001u
#define FW_FLAG_FEEDBACK_OUTAGE 0x0002u
#define FW_FLAG_FEEDBACK_TIMEOUT 0x0004u
#define FW_FLAG_VISION_STALE 0x0008u
#define FW_FLAG_VISION_TIMEOUT 0x0010u
#define FW_FLAG_HOLD 0x0020u
#define FW_FLAG_NO_FEEDBACK_YET 0x0040u
#define FW_FLAG_NO_VISION_YET 0x0080u
#define FW_FLAG_ENCODE_FAILED 0x0100u  /* non-finite command: nothing sent this period */
#define FW_FLAG_TX_OVERFLOW 0x0200u    /* no room in the RS485 transmitter: nothing sent */
#define FW_FLAG_DRIVE_FAULT 0x0400u    /* some joint reports its Fault bit */
#define FW_FLAG_CORE_NONFINITE 0x0800u /* the core held its command: a non-finite input, state or result */

/* problems fw_app_check_config finds in a fw_config_t (a sum of bits; 0: none) */
#define FW_CFG_OK 0x0000u
#define FW_CFG_BAD_SLAVE 0x0001u       /* slave outside 1..247: every command fails to encode */
#define FW_CFG_TOO_MANY_OBSTACLES 0x0002u  /* max_obstacles > FW_N_SLOTS: clamped to the slots */
#define FW_CFG_ZERO_TIMEOUT 0x0004u    /* a watchdog limit of 0 us: every task holds */
#define FW_CFG_BAD_GAINS 0x0008u       /* an arm gain negative, NaN or infinite */
#define FW_CFG_BAD_PARK 0x0010u        /* a park angle NaN or infinite */

typedef struct {
    float arm_gains[LCE_CORE_IN_ARM_GAINS_SIZE];
    float theta_park[FW_N_JOINTS];  /* the command assumed before the first one is sent */
    uint32_t feedback_outage_us;    /* 10000 */
    uint32_t feedback_timeout_us;   /* 50000 */
    uint32_t vision_timeout_us;     /* 50000 */
    uint16_t slave;                 /* Modbus address of the drive-chain master (1) */
    uint16_t max_obstacles;         /* accepted by the vision parser, <= FW_N_SLOTS */
} fw_config_t;

typedef struct {
    uint16_t ran_core;              /* 1 if the last task ran the core (tx_len > 0: and sent its command) */
    uint16_t flags;                 /* FW_FLAG_* of the last task */
    uint16_t tx_len;                /* octets of the command frame the last task sent (0: none) */
    uint16_t seq;                   /* SEQ of the next command */
    uint32_t tasks;
    uint32_t holds;
    uint32_t no_feedback_tasks;
    uint32_t vision_frames;
    uint32_t reentries;             /* nested calls of fw_app_control_task (refused) */
    /* tasks that raised an application fault flag (the flags hold only the last task's) */
    uint32_t encode_failures;       /* FW_FLAG_ENCODE_FAILED: no command sent */
    uint32_t tx_overflows;          /* FW_FLAG_TX_OVERFLOW: no command sent */
    uint32_t drive_fault_tasks;     /* FW_FLAG_DRIVE_FAULT */
    uint32_t core_nonfinite_tasks;  /* FW_FLAG_CORE_NONFINITE */
    uint16_t core_faults;           /* the core's fault_flags (FAULT_BITS) of the last step it ran */
    /* receive work of the last task (bounds in the comment above FW_SERVICE_SCI_CHUNK) */
    uint16_t rx_frames;             /* CAN frames read */
    uint16_t rx_octets;             /* SCI octets read (= CRC register updates) */
    uint16_t crc_checks;            /* vision candidate CRC checks */
    uint16_t parse_steps;           /* vision parser steps */
} fw_status_t;

/* the Remark-2 vision estimate: lce_ctrl/bench/estimator.py (VisionEstimate) does the same
 * float32 operations in the same order, so both give the same bits */
typedef struct {
    uint16_t valid;                 /* a packet was accepted */
    uint32_t prev_ts;               /* camera timestamp of the last packet [us] */
    float pose[3];                  /* x, y [mm], phi [rad] */
    float vel[3];                   /* [mm/s, mm/s, rad/s] */
    uint16_t n_obs;
    float obs_pos[FW_N_SLOTS][2];
    float obs_vel[FW_N_SLOTS][2];
    float obs_r[FW_N_SLOTS];
} fw_vision_estimate_t;

/* arm gains of the exported controller file (LCE_CORE_CONFIG_ARM_GAINS), park angles 0, watchdog
 * limits 10 / 50 / 50 ms, slave 1, every obstacle slot */
void fw_app_default_config(fw_config_t *cfg);
uint16_t fw_app_check_config(const fw_config_t *cfg);
uint16_t fw_app_init(const fw_config_t *cfg);  /* fw_app_check_config(cfg) */
void fw_app_control_task(void);

/* read-only views for the debugger, telemetry and the host tests */
const fw_status_t *fw_app_status(void);
const float *fw_app_inputs(void);   /* LCE_CORE_N_INPUTS: the inputs of the last core step */
const float *fw_app_outputs(void);  /* LCE_CORE_N_OUTPUTS */
const float *fw_app_state(void);    /* LCE_CORE_N_STATE */
const uint16_t *fw_app_tx_frame(void);
const fw_can_asm_t *fw_app_can(void);
const fw_vision_parser_t *fw_app_vision(void);
const fw_vision_estimate_t *fw_app_vision_estimate(void);

#endif /* FW_APP_H */
