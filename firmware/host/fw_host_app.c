/*
 * fw_host_app.c - the application's host entry points that need no HAL: its configuration,
 * the task, and read-only views of its status, vectors, estimate and statistics (fw_host.h).
 * Linked with the host HAL into the bench's library, and with the F28335 port and its
 * register model into the port's test library (lce_ctrl/firmware/f28335_port.py).
 */
#include "fw_host.h"
#include "fw_app.h"

uint16_t fw_host_app_configure(const float *arm_gains, const float *theta_park, uint32_t outage_us,
                               uint32_t timeout_us, uint32_t vision_timeout_us, uint16_t slave,
                               uint16_t max_obstacles)
{
    fw_config_t cfg;
    uint16_t i;
    fw_app_default_config(&cfg);
    for (i = 0u; i < (uint16_t)LCE_CORE_IN_ARM_GAINS_SIZE; ++i) {
        cfg.arm_gains[i] = arm_gains[i];
    }
    for (i = 0u; i < (uint16_t)FW_N_JOINTS; ++i) {
        cfg.theta_park[i] = theta_park[i];
    }
    cfg.feedback_outage_us = outage_us;
    cfg.feedback_timeout_us = timeout_us;
    cfg.vision_timeout_us = vision_timeout_us;
    cfg.slave = slave;
    cfg.max_obstacles = max_obstacles;
    return fw_app_init(&cfg);
}

void fw_host_task(void) { fw_app_control_task(); }

uint16_t fw_host_n_joints(void) { return (uint16_t)FW_N_JOINTS; }

uint16_t fw_host_n_arm_gains(void) { return (uint16_t)LCE_CORE_IN_ARM_GAINS_SIZE; }

uint16_t fw_host_default_arm_gains(float *out)
{
    fw_config_t cfg;
    uint16_t i;
    fw_app_default_config(&cfg);
    for (i = 0u; i < (uint16_t)LCE_CORE_IN_ARM_GAINS_SIZE; ++i) {
        out[i] = cfg.arm_gains[i];
    }
    return (uint16_t)LCE_CORE_IN_ARM_GAINS_SIZE;
}

void fw_host_status(uint16_t *words8, uint32_t *counters8)
{
    const fw_status_t *s = fw_app_status();
    uint16_t i;
    for (i = 0u; i < 8u; ++i) {
        words8[i] = 0u;
        counters8[i] = 0uL;
    }
    words8[0] = s->ran_core;
    words8[1] = s->flags;
    words8[2] = s->tx_len;
    words8[3] = s->seq;
    words8[4] = s->rx_frames;
    words8[5] = s->rx_octets;
    words8[6] = s->crc_checks;
    words8[7] = s->parse_steps;
    counters8[0] = s->tasks;
    counters8[1] = s->holds;
    counters8[2] = s->no_feedback_tasks;
    counters8[3] = s->vision_frames;
    counters8[4] = s->reentries;
    counters8[5] = s->encode_failures;
    counters8[6] = s->tx_overflows;
    counters8[7] = s->drive_fault_tasks;
}

uint16_t fw_host_core_faults(uint32_t *nonfinite_tasks)
{
    *nonfinite_tasks = fw_app_status()->core_nonfinite_tasks;
    return fw_app_status()->core_faults;
}

void fw_host_poke_state(uint16_t i, float value)
{
    /* the state array itself is not const (fw_app.c owns it): only the view is */
    if (i < (uint16_t)LCE_CORE_N_STATE) {
        ((float *)fw_app_state())[i] = value;
    }
}

void fw_host_vectors(float *in, float *out, float *state)
{
    uint16_t i;
    for (i = 0u; i < (uint16_t)LCE_CORE_N_INPUTS; ++i) {
        in[i] = fw_app_inputs()[i];
    }
    for (i = 0u; i < (uint16_t)LCE_CORE_N_OUTPUTS; ++i) {
        out[i] = fw_app_outputs()[i];
    }
    for (i = 0u; i < (uint16_t)LCE_CORE_N_STATE; ++i) {
        state[i] = fw_app_state()[i];
    }
}

uint16_t fw_host_vision_estimate(float *pose_vel6, float *obs, uint32_t *prev_ts)
{
    const fw_vision_estimate_t *e = fw_app_vision_estimate();
    uint16_t i;
    for (i = 0u; i < 3u; ++i) {
        pose_vel6[i] = e->pose[i];
        pose_vel6[3u + i] = e->vel[i];
    }
    for (i = 0u; i < e->n_obs && i < (uint16_t)FW_N_SLOTS; ++i) {
        obs[5u * i] = e->obs_pos[i][0];
        obs[5u * i + 1u] = e->obs_pos[i][1];
        obs[5u * i + 2u] = e->obs_vel[i][0];
        obs[5u * i + 3u] = e->obs_vel[i][1];
        obs[5u * i + 4u] = e->obs_r[i];
    }
    prev_ts[0] = e->prev_ts;
    return e->valid != 0u ? e->n_obs : 0xFFFFu;
}

void fw_host_app_stats(uint32_t *can13, uint32_t *vision7)
{
    uint16_t i;
    for (i = 0u; i < (uint16_t)FW_CAN_N_STATS; ++i) {
        can13[i] = fw_app_can()->stats[i];
    }
    for (i = 0u; i < (uint16_t)FW_VIS_N_STATS; ++i) {
        vision7[i] = fw_app_vision()->stats[i];
    }
}
