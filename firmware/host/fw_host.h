/*
 * fw_host.h - host-only entry points (ctypes binding lce_ctrl/firmware/binding.py and the
 * fuzz driver).  Not part of the target build.  All octet buffers are uint16_t.
 */
#ifndef FW_HOST_H
#define FW_HOST_H

#include <stdint.h>

/* host HAL */
void fw_host_hal_reset(void);
void fw_host_set_time_us(uint32_t t);
/* from now on every hal_time_us() read returns the time, then advances it by step (0: constant) */
void fw_host_set_time_step_us(uint32_t step);
uint32_t fw_host_dropped(void);
uint16_t fw_host_can_push(uint32_t id, uint16_t flags, uint16_t dlc, const uint16_t *data);
uint16_t fw_host_sci_push(const uint16_t *data, uint16_t n);
uint16_t fw_host_rs485_take(uint16_t *out, uint16_t max);
/* what waits in the receive queues: CAN frames + SCI octets */
uint32_t fw_host_rx_pending(void);
/* the n-th hal_can_read() from now first runs fw_app_control_task(), as a Timer0 interrupt
 * nested in the task's receive path would (0: never) */
void fw_host_nest_task_at_can_read(uint16_t n);

/* application */
uint16_t fw_host_app_init(const float *arm_gains, const float *theta_park, uint32_t outage_us, uint32_t timeout_us,
                      uint32_t vision_timeout_us, uint16_t slave, uint16_t max_obstacles);
/* fw_app_init with that configuration (no HAL reset: fw_host_app_init does both) */
uint16_t fw_host_app_configure(const float *arm_gains, const float *theta_park, uint32_t outage_us,
                               uint32_t timeout_us, uint32_t vision_timeout_us, uint16_t slave,
                               uint16_t max_obstacles);
void fw_host_task(void);
/* fw_app_default_config's arm gains into out (LCE_CORE_IN_ARM_GAINS_SIZE of them); their count */
uint16_t fw_host_default_arm_gains(float *out);
uint16_t fw_host_n_joints(void);  /* FW_N_JOINTS: the park angles fw_host_app_init reads */
uint16_t fw_host_n_arm_gains(void);  /* the arm gains fw_host_app_init and fw_host_default_arm_gains use */
/* the FPU treats subnormal operands and results as zero from now on (on != 0), as the C28x's
 * FPU32 always does, or follows IEEE-754 again (on == 0): 1 if this host can do it (x86 SSE:
 * MXCSR DAZ and FTZ), else 0.  Tests only: restore it before returning to other code. */
uint16_t fw_host_flush_denormals(uint16_t on);
/* CRC-16/CCITT octet updates so far (built with -DFW_HOST_COUNTERS; else 0xFFFFFFFF) */
uint32_t fw_host_crc_updates(void);
/* status words: ran_core, flags, tx_len, seq, rx_frames, rx_octets, crc_checks, parse_steps;
 * counters: tasks, holds, no_feedback_tasks, vision_frames, reentries, encode_failures,
 * tx_overflows, drive_fault_tasks */
void fw_host_status(uint16_t *words8, uint32_t *counters8);
/* the core's fault_flags of the last step it ran (LCE_CORE_FAULT_*); tasks where it held on a
 * non-finite input, state or result (FW_FLAG_CORE_NONFINITE) */
uint16_t fw_host_core_faults(uint32_t *nonfinite_tasks);
/* tests only: overwrite state word i of the core (a corrupted memory word) */
void fw_host_poke_state(uint16_t i, float value);
void fw_host_vectors(float *in, float *out, float *state);
void fw_host_app_stats(uint32_t *can13, uint32_t *vision7);
/* the vision estimate: pose, velocity; per obstacle x, y, vx, vy, radius (FW_N_SLOTS x 5);
 * the number of obstacles, or 0xFFFF before the first packet */
uint16_t fw_host_vision_estimate(float *pose_vel6, float *obs, uint32_t *prev_ts);

/* codecs one message at a time */
uint16_t fw_host_can_decode(uint32_t id, uint16_t flags, uint16_t dlc, uint32_t mdl, uint32_t mdh, int32_t *raw2,
                            uint16_t *status_counter, float *pos_vel);
uint16_t fw_host_can_encode(uint16_t joint, int32_t position_raw, int16_t velocity_raw, uint16_t status,
                            uint16_t counter, uint32_t *mdl_mdh);
uint16_t fw_host_mb_encode(const float *theta, const float *theta_dot, uint16_t n, uint16_t seq, uint16_t slave,
                           uint16_t *out);
uint16_t fw_host_mb_decode(const uint16_t *frame, uint16_t len, uint16_t *slave_seq_n, float *theta,
                           float *theta_dot);
uint16_t fw_host_mb_encode_response(uint16_t address, uint16_t count, uint16_t slave, uint16_t *out);
uint16_t fw_host_mb_decode_response(const uint16_t *frame, uint16_t len, uint16_t *words4);
uint16_t fw_host_vis_encode(uint16_t seq, uint32_t ts, const float *pose, uint16_t n, const float *obs,
                            uint16_t *out);
/* a standalone CAN assembler and vision parser */
void fw_host_asm_reset(uint16_t n_joints);
uint16_t fw_host_asm_feed(uint32_t id, uint16_t flags, uint16_t dlc, const uint16_t *data);
uint16_t fw_host_asm_snapshot(uint16_t *fresh, float *position);
void fw_host_asm_stats(uint32_t *out13);
void fw_host_vis_reset(uint16_t max_obstacles);
/* feed n octets; up to max_frames accepted frames into the arrays; the number of frames
 * (frames beyond max_frames are counted, not stored).  ends[k]: index of the octet that
 * completed frame k.  obs: 19 x 3 floats per frame. */
uint32_t fw_host_vis_feed(const uint16_t *data, uint32_t n, uint32_t max_frames, uint16_t *seq, uint32_t *ts,
                          float *pose, uint16_t *n_obs, float *obs, uint32_t *ends);
void fw_host_vis_stats(uint32_t *out7);

/* fuzzing (fw_fuzz.c): counts[0..] see fw_fuzz.c */
uint32_t fw_fuzz_run(uint32_t seed, uint32_t n_streams, uint32_t *counts); /* counts[13] */

#endif /* FW_HOST_H */
