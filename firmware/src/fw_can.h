/*
 * fw_can.h - CAN joint-state feedback (lce_ctrl/protocols/joint_feedback.dbc).
 *
 * Frame JointState_{j+1}: standard id 0x101 + j, DLC 8, little-endian:
 *   bytes 0..3 int32 Position * 1e-6 rad, 4..5 int16 Velocity * 1e-3 rad/s,
 *   byte 6 bit0 Enabled, bit1 Fault, bit2 Limit, byte 7 bits 0..3 Counter.
 * Mailbox data: MDL holds bytes 0..3 and MDH bytes 4..7, byte 0 in MDL bits
 * 0..7 (eCAN with CANMC.DBO = 1, "least significant byte first"; see
 * firmware/README.md).  Golden vector 101#60E3160006FF0507 <-> MDL 0x0016E360,
 * MDH 0x0705FF06.
 *
 * Physical values: position = (float)raw / 1.0e6f, velocity = (float)raw /
 * 1000.0f.  With a correctly rounded division (IEEE-754 hosts, Cortex-M4F) this
 * equals float32(raw * 1e-6) computed in 64-bit floating point, which is what the
 * Python harness feeds the core; the C28x's division routine is not guaranteed
 * correctly rounded and may differ by 1 ULP (firmware/README.md).
 */
#ifndef FW_CAN_H
#define FW_CAN_H

#include <stdint.h>

#define FW_CAN_BASE_ID 0x100uL
#define FW_CAN_MAX_JOINTS 8u
#define FW_CAN_DLC 8u
/* a classic frame's 4-bit DLC codes 9..15 also mean 8 data octets (ISO 11898-1), as the
 * Python stack (SocketCAN, python-can) delivers them: accepted like DLC 8 */
#define FW_CAN_DLC_CODE_MAX 15u

/* byte 6 of JointState: the drive's status bits (DriveStatus in lce_ctrl/protocols/can_feedback.py) */
#define FW_CAN_STATUS_ENABLED 0x01u
#define FW_CAN_STATUS_FAULT 0x02u
#define FW_CAN_STATUS_LIMIT 0x04u

#define FW_CAN_FLAG_EXT 0x01u
#define FW_CAN_FLAG_RTR 0x02u
#define FW_CAN_FLAG_ERR 0x04u

/* one mailbox: identifier, flags, DLC and the two 32-bit data registers */
typedef struct {
    uint32_t id;
    uint16_t flags;
    uint16_t dlc;
    uint32_t mdl;
    uint32_t mdh;
} fw_can_frame_t;

typedef struct {
    uint16_t joint;        /* 0-based */
    int32_t position_raw;
    int16_t velocity_raw;
    uint16_t status;       /* byte 6 & 0x07 */
    uint16_t counter;      /* byte 7 & 0x0F */
    float position;        /* rad */
    float velocity;        /* rad/s */
} fw_joint_state_t;

/* fw_can_decode results */
#define FW_CAN_OK 0u
#define FW_CAN_NOT_OURS 1u    /* not a JointState identifier */
#define FW_CAN_BAD_LENGTH 2u  /* JointState identifier, DLC below 8 (or not a 4-bit code) */
#define FW_CAN_BAD_FRAME 3u   /* extended / remote / error frame with a JointState id */

uint16_t fw_can_joint_index(uint32_t id, uint16_t *joint);
uint16_t fw_can_decode(const fw_can_frame_t *f, fw_joint_state_t *s);
/* 0 on success, 1 if joint > 7 or status has bits other than 0x07 */
uint16_t fw_can_encode(uint16_t joint, int32_t position_raw, int16_t velocity_raw, uint16_t status,
                       uint16_t counter, fw_can_frame_t *f);

/* FeedbackAssembler of lce_ctrl.protocols.can_feedback, statistic for statistic */
enum {
    FW_CAN_ST_FRAMES = 0,
    FW_CAN_ST_ACCEPTED,
    FW_CAN_ST_IGNORED_ID,
    FW_CAN_ST_JOINT_OUT_OF_RANGE,
    FW_CAN_ST_BAD_LENGTH,
    FW_CAN_ST_BAD_FRAME,
    FW_CAN_ST_REPEATED,
    FW_CAN_ST_SKIPPED,
    FW_CAN_ST_MISSED_FRAMES,
    FW_CAN_ST_SUPERSEDED,
    FW_CAN_ST_VECTORS,
    FW_CAN_ST_SNAPSHOTS,
    FW_CAN_ST_STALE,
    FW_CAN_N_STATS
};

typedef struct {
    uint16_t n_joints;
    uint16_t seen[FW_CAN_MAX_JOINTS];
    uint16_t fresh[FW_CAN_MAX_JOINTS];
    uint16_t counter[FW_CAN_MAX_JOINTS];
    uint16_t status[FW_CAN_MAX_JOINTS];
    float position[FW_CAN_MAX_JOINTS];
    float velocity[FW_CAN_MAX_JOINTS];
    /* fresh flags of the complete vectors handed out by feed since the last snapshot
     * (cleared by the snapshot, which counts a joint as stale only if neither flag is set) */
    uint16_t vector_fresh[FW_CAN_MAX_JOINTS];
    uint32_t stats[FW_CAN_N_STATS];
} fw_can_asm_t;

void fw_can_asm_init(fw_can_asm_t *a, uint16_t n_joints);
/* 1 when the frame completed a vector (all joints fresh; fresh flags cleared) */
uint16_t fw_can_asm_feed(fw_can_asm_t *a, const fw_can_frame_t *f);
/* 1 when every joint was seen once: fresh[] gets the flags, which are cleared */
uint16_t fw_can_asm_snapshot(fw_can_asm_t *a, uint16_t *fresh);

#endif /* FW_CAN_H */
