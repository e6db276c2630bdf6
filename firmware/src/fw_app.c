/* fw_app.c - see fw_app.h.  Float only, no dynamic memory, every loop bounded. */
#include "fw_app.h"
#include "fw_bytes.h"
#include "fw_hal.h"
#include "fw_modbus.h"

/* microseconds per second: a vision timestamp step of a second or more is not a velocity sample */
#define FW_APP_US_PER_S 1000000uL

#define NJ FW_N_JOINTS
#define NS FW_N_SLOTS

typedef struct {
    fw_config_t cfg;
    fw_can_asm_t can;
    fw_vision_parser_t vis;
    fw_vision_frame_t frame;   /* decoder scratch */
    fw_status_t st;
    volatile uint16_t busy;    /* inside fw_app_control_task: a nested call is refused */
    /* joint feedback as the controller uses it */
    uint16_t rx_valid[NJ];
    uint32_t rx_us[NJ];
    uint16_t rx_expired[NJ];   /* age passed every feedback limit: sticky until new data */
    float pos[NJ];
    float last_cmd[NJ];
    float ref_cmd[NJ];         /* last_cmd when the joint's angle was measured */
    /* vision estimate (Remark 2) and its watchdog */
    fw_vision_estimate_t est;
    uint32_t vision_rx_us;
    uint16_t vision_expired;   /* age passed vision_timeout_us: sticky until a new packet */
    uint16_t task_vision;      /* packets accepted since the previous task */
    /* the core's vectors and the command frame */
    float in[LCE_CORE_N_INPUTS];
    float out[LCE_CORE_N_OUTPUTS];
    float state[LCE_CORE_N_STATE];
    uint16_t tx[FW_MB_MAX_FRAME];
} fw_app_t;

static fw_app_t g;

/* the controller file's [arm_avoid] gains, as lce-codegen exported them (lce_core.h) */
#ifndef LCE_CORE_CONFIG_ARM_GAINS
#error "lce_core.h has no LCE_CORE_CONFIG_ARM_GAINS: export the core again with this lce-codegen"
#endif
static const float fw_config_arm_gains_[LCE_CORE_IN_ARM_GAINS_SIZE] = LCE_CORE_CONFIG_ARM_GAINS;

void fw_app_default_config(fw_config_t *cfg)
{
    uint16_t i;
    for (i = 0u; i < (uint16_t)LCE_CORE_IN_ARM_GAINS_SIZE; ++i) {
        cfg->arm_gains[i] = fw_config_arm_gains_[i];
    }
    for (i = 0u; i < (uint16_t)NJ; ++i) {
        cfg->theta_park[i] = 0.0f;
    }
    cfg->feedback_outage_us = 10000uL;
    cfg->feedback_timeout_us = 50000uL;
    cfg->vision_timeout_us = 50000uL;
    cfg->slave = 1u;
    cfg->max_obstacles = (uint16_t)NS;
}

/* finite: x - x is 0 for every finite x, NaN for an infinity or a NaN */
/* by the exponent bits, not by a compare: the C28x FPU does not compare NaN the IEEE way */
static uint16_t finite_(float x) { return fw_f32_bits_finite(fw_f32_bits(x)); }

uint16_t fw_app_check_config(const fw_config_t *cfg)
{
    uint16_t i;
    uint16_t bad = FW_CFG_OK;
    if (cfg->slave < 1u || cfg->slave > FW_MB_MAX_SLAVE) {
        bad |= FW_CFG_BAD_SLAVE;
    }
    if (cfg->max_obstacles > (uint16_t)NS) {
        bad |= FW_CFG_TOO_MANY_OBSTACLES;
    }
    if (cfg->feedback_outage_us == 0uL || cfg->feedback_timeout_us == 0uL || cfg->vision_timeout_us == 0uL) {
        bad |= FW_CFG_ZERO_TIMEOUT;
    }
    for (i = 0u; i < (uint16_t)LCE_CORE_IN_ARM_GAINS_SIZE; ++i) {
        if (!finite_(cfg->arm_gains[i]) || cfg->arm_gains[i] < 0.0f) {
            bad |= FW_CFG_BAD_GAINS;
        }
    }
    for (i = 0u; i < (uint16_t)NJ; ++i) {
        if (!finite_(cfg->theta_park[i])) {
            bad |= FW_CFG_BAD_PARK;
        }
    }
    return bad;
}

uint16_t fw_app_init(const fw_config_t *cfg)
{
    uint16_t i;
    uint16_t bad = fw_app_check_config(cfg);
    g.cfg = *cfg;
    if (g.cfg.max_obstacles > (uint16_t)NS) {
        g.cfg.max_obstacles = (uint16_t)NS;
    }
    fw_can_asm_init(&g.can, (uint16_t)NJ);
    fw_vision_init(&g.vis, g.cfg.max_obstacles);
    g.st.ran_core = 0u;
    g.st.flags = 0u;
    g.st.tx_len = 0u;
    g.st.seq = 0u;
    g.st.tasks = 0uL;
    g.st.holds = 0uL;
    g.st.no_feedback_tasks = 0uL;
    g.st.vision_frames = 0uL;
    g.st.reentries = 0uL;
    g.st.encode_failures = 0uL;
    g.st.tx_overflows = 0uL;
    g.st.drive_fault_tasks = 0uL;
    g.st.core_nonfinite_tasks = 0uL;
    g.st.core_faults = 0u;
    g.st.rx_frames = 0u;
    g.st.rx_octets = 0u;
    g.st.crc_checks = 0u;
    g.st.parse_steps = 0u;
    g.busy = 0u;
    for (i = 0u; i < (uint16_t)NJ; ++i) {
        g.rx_valid[i] = 0u;
        g.rx_us[i] = 0uL;
        g.rx_expired[i] = 0u;
        g.pos[i] = 0.0f;
        g.last_cmd[i] = g.cfg.theta_park[i];
        g.ref_cmd[i] = g.cfg.theta_park[i];
    }
    g.est.valid = 0u;
    g.vision_rx_us = 0uL;
    g.vision_expired = 0u;
    g.est.prev_ts = 0uL;
    for (i = 0u; i < 3u; ++i) {
        g.est.pose[i] = 0.0f;
        g.est.vel[i] = 0.0f;
    }
    g.est.n_obs = 0u;
    for (i = 0u; i < (uint16_t)NS; ++i) {
        g.est.obs_pos[i][0] = 0.0f;
        g.est.obs_pos[i][1] = 0.0f;
        g.est.obs_vel[i][0] = 0.0f;
        g.est.obs_vel[i][1] = 0.0f;
        g.est.obs_r[i] = 0.0f;
    }
    g.task_vision = 0u;
    for (i = 0u; i < (uint16_t)LCE_CORE_N_INPUTS; ++i) {
        g.in[i] = 0.0f;
    }
    for (i = 0u; i < (uint16_t)LCE_CORE_N_OUTPUTS; ++i) {
        g.out[i] = 0.0f;
    }
    for (i = 0u; i < (uint16_t)FW_MB_MAX_FRAME; ++i) {
        g.tx[i] = 0u;
    }
    lce_core_init(g.state);
    return bad;
}

/* attitude difference wrapped to about (-pi, pi] (exact for |d| < pi, the usual case) */
static float wrap_pi(float d)
{
    const float two_pi_hi = 6.28318548f;     /* float32(2 pi) */
    const float two_pi_lo = -1.74845553e-7f; /* 2 pi - two_pi_hi */
    float k = 0.0f;
    if (d >= 3.14159274f) {
        k = d > 9.42477796f ? 2.0f : 1.0f;
    } else if (d <= -3.14159274f) {
        k = d < -9.42477796f ? -2.0f : -1.0f;
    }
    if (k == 0.0f) {
        return d;
    }
    return (d - k * two_pi_hi) - k * two_pi_lo;
}

/* VisionEstimate.update (lce_ctrl/bench/estimator.py does these float32 operations in this
 * order): velocities from position differences over camera time */
static void vision_update(const fw_vision_frame_t *f, uint32_t now)
{
    uint16_t j;
    uint32_t dus = f->timestamp_us - g.est.prev_ts;
    uint16_t ok = (uint16_t)(g.est.valid != 0u && dus > 0uL && dus < FW_APP_US_PER_S);
    /* v = d / (dus * 1e-6) as d * (1e6f / dus); dus < 2^24 converts exactly */
    float q = ok != 0u ? 1.0e6f / (float)dus : 0.0f;
    uint16_t n = f->n_obstacles <= (uint16_t)NS ? f->n_obstacles : (uint16_t)NS;
    if (ok != 0u) {
        g.est.vel[0] = (f->x - g.est.pose[0]) * q;
        g.est.vel[1] = (f->y - g.est.pose[1]) * q;
        g.est.vel[2] = wrap_pi(f->phi - g.est.pose[2]) * q;
    } else {
        g.est.vel[0] = 0.0f;
        g.est.vel[1] = 0.0f;
        g.est.vel[2] = 0.0f;
    }
    for (j = 0u; j < n; ++j) {
        if (ok != 0u && g.est.n_obs == n) {
            g.est.obs_vel[j][0] = (f->obstacle[j][0] - g.est.obs_pos[j][0]) * q;
            g.est.obs_vel[j][1] = (f->obstacle[j][1] - g.est.obs_pos[j][1]) * q;
        } else {
            g.est.obs_vel[j][0] = 0.0f;
            g.est.obs_vel[j][1] = 0.0f;
        }
        g.est.obs_pos[j][0] = f->obstacle[j][0];
        g.est.obs_pos[j][1] = f->obstacle[j][1];
        g.est.obs_r[j] = f->obstacle[j][2];
    }
    g.est.n_obs = n;
    g.est.pose[0] = f->x;
    g.est.pose[1] = f->y;
    g.est.pose[2] = f->phi;
    g.est.prev_ts = f->timestamp_us;
    g.est.valid = 1u;
    g.vision_rx_us = now;
    g.vision_expired = 0u;
    g.task_vision = (uint16_t)(g.task_vision < 0xFFFFu ? g.task_vision + 1u : g.task_vision);
    g.st.vision_frames += 1uL;
}

/* the receive path; now: the time of the task that drains it (received data is as old
 * as the task that reads it; a later clock reading would make it younger than now).
 * Bounded per task (fw_app.h): what is left waits in the HAL's queues for the next task. */
static void service_at(uint32_t now)
{
    fw_can_frame_t f;
    uint16_t chunk[FW_SERVICE_SCI_CHUNK];
    uint16_t k;
    uint16_t c;
    uint16_t frames = 0u;
    uint16_t octets = 0u;
    uint32_t checks0 = g.vis.crc_checks;
    uint32_t steps0 = g.vis.steps;
    for (k = 0u; k < FW_SERVICE_MAX_FRAMES; ++k) {
        if (hal_can_read(&f) == 0u) {
            break;
        }
        frames = (uint16_t)(frames + 1u);
        (void)fw_can_asm_feed(&g.can, &f);  /* a complete vector leaves vector_fresh set */
    }
    for (c = 0u; c < FW_SERVICE_MAX_CHUNKS; ++c) {
        uint16_t n = hal_sci_read(chunk, FW_SERVICE_SCI_CHUNK);
        if (n == 0u) {
            break;
        }
        for (k = 0u; k < n && k < FW_SERVICE_SCI_CHUNK; ++k) {
            octets = (uint16_t)(octets + 1u);
            if (fw_vision_feed(&g.vis, chunk[k], &g.frame) != 0u) {
                vision_update(&g.frame, now);
            }
        }
    }
    g.st.rx_frames = frames;
    g.st.rx_octets = octets;
    g.st.crc_checks = (uint16_t)(g.vis.crc_checks - checks0);  /* bounded far below 2^16 */
    g.st.parse_steps = (uint16_t)(g.vis.steps - steps0);
}

/* The age of data received at rx_us: now - rx_us while it is below limit (the largest
 * threshold it is compared with), then FW_AGE_EXPIRED until new data clears *expired.
 * The clock wraps after 2^32 us (71.6 min): a plain difference would make data silent for
 * that long look new again and release the hold.  Exact as long as two tasks are never
 * more than 2^32 us - limit apart (the Python watchdog's float ages never wrap). */
#define FW_AGE_EXPIRED 0xFFFFFFFFuL
static uint32_t age_us(uint32_t now, uint32_t rx_us, uint16_t *expired, uint32_t limit)
{
    uint32_t age = now - rx_us;
    if (*expired == 0u && age > limit) {
        *expired = 1u;
    }
    return *expired != 0u ? FW_AGE_EXPIRED : age;
}

static uint16_t judge(uint32_t now, const uint16_t *fresh)
{
    uint32_t feedback_limit = g.cfg.feedback_outage_us > g.cfg.feedback_timeout_us ? g.cfg.feedback_outage_us
                                                                                   : g.cfg.feedback_timeout_us;
    uint16_t flags = 0u;
    uint16_t j;
    uint16_t all_valid = 1u;
    for (j = 0u; j < (uint16_t)NJ; ++j) {
        if (g.rx_valid[j] == 0u) {
            all_valid = 0u;
        }
    }
    if (all_valid == 0u) {
        flags |= FW_FLAG_NO_FEEDBACK_YET;
    } else {
        uint32_t amin = 0xFFFFFFFFuL;
        uint32_t amax = 0uL;
        uint16_t all_fresh = 1u;
        for (j = 0u; j < (uint16_t)NJ; ++j) {
            uint32_t age = age_us(now, g.rx_us[j], &g.rx_expired[j], feedback_limit);
            amin = age < amin ? age : amin;
            amax = age > amax ? age : amax;
            if (fresh[j] == 0u) {
                all_fresh = 0u;
            }
        }
        if (all_fresh == 0u) {
            flags |= FW_FLAG_FEEDBACK_STALE;
        }
        if (amin > g.cfg.feedback_outage_us) {
            flags |= FW_FLAG_FEEDBACK_OUTAGE;
        }
        if (amax > g.cfg.feedback_timeout_us) {
            flags |= FW_FLAG_FEEDBACK_TIMEOUT;
        }
    }
    if (g.est.valid == 0u) {
        flags |= FW_FLAG_NO_VISION_YET;
    } else {
        if (g.task_vision == 0u) {
            flags |= FW_FLAG_VISION_STALE;
        }
        if (age_us(now, g.vision_rx_us, &g.vision_expired, g.cfg.vision_timeout_us) > g.cfg.vision_timeout_us) {
            flags |= FW_FLAG_VISION_TIMEOUT;
        }
    }
    if ((flags & (uint16_t)~(FW_FLAG_FEEDBACK_STALE | FW_FLAG_VISION_STALE)) != 0u) {
        flags |= FW_FLAG_HOLD;
    }
    return flags;
}

static void control_task_at(uint32_t now)
{
    uint16_t snap_fresh[NJ];
    uint16_t vec_fresh[NJ];
    uint16_t fresh[NJ];
    uint16_t j;
    uint16_t flags;
    uint16_t all_valid = 1u;
    uint16_t n;
    float hold;
    g.st.tasks += 1uL;
    service_at(now);  /* whatever arrived since the previous task, at this task's time */
    for (j = 0u; j < (uint16_t)NJ; ++j) {
        fresh[j] = 0u;
        snap_fresh[j] = 0u;
        vec_fresh[j] = g.can.vector_fresh[j];  /* the snapshot clears it */
    }
    if (fw_can_asm_snapshot(&g.can, snap_fresh) != 0u) {
        for (j = 0u; j < (uint16_t)NJ; ++j) {
            uint16_t fr = (uint16_t)(snap_fresh[j] != 0u || vec_fresh[j] != 0u);
            if (fr != 0u || g.rx_valid[j] == 0u) {
                fresh[j] = fr;
                g.rx_valid[j] = 1u;
                g.rx_us[j] = now;
                g.rx_expired[j] = 0u;
                g.pos[j] = g.can.position[j];
                g.ref_cmd[j] = g.last_cmd[j];
            }
        }
    }
    flags = judge(now, fresh);
    g.task_vision = 0u;
    for (j = 0u; j < (uint16_t)NJ; ++j) {
        if (g.rx_valid[j] == 0u) {
            all_valid = 0u;
        }
        if ((g.can.status[j] & FW_CAN_STATUS_FAULT) != 0u) {
            flags |= FW_FLAG_DRIVE_FAULT;
        }
    }
    if ((flags & FW_FLAG_DRIVE_FAULT) != 0u) {
        g.st.drive_fault_tasks += 1uL;
    }
    g.st.ran_core = 0u;
    g.st.tx_len = 0u;
    if (all_valid == 0u) {
        /* never command before every drive has reported once */
        g.st.no_feedback_tasks += 1uL;
        g.st.flags = flags;
        return;
    }
    hold = (flags & FW_FLAG_HOLD) != 0u ? 1.0f : 0.0f;
    if (hold != 0.0f) {
        g.st.holds += 1uL;
    }
    for (j = 0u; j < (uint16_t)LCE_CORE_N_INPUTS; ++j) {
        g.in[j] = 0.0f;
    }
    for (j = 0u; j < (uint16_t)NJ; ++j) {
        /* a stale joint: its last angle plus the motion commanded since it was measured */
        g.in[LCE_CORE_IN_THETA_MEAS_OFFSET + j] = fresh[j] != 0u ? g.pos[j] : g.pos[j] + (g.last_cmd[j] - g.ref_cmd[j]);
    }
    for (j = 0u; j < 3u; ++j) {
        g.in[LCE_CORE_IN_OBJECT_POSE_OFFSET + j] = g.est.pose[j];
        g.in[LCE_CORE_IN_OBJECT_VELOCITY_OFFSET + j] = g.est.vel[j];
    }
    for (j = 0u; j < g.est.n_obs && j < (uint16_t)NS; ++j) {
        uint16_t b = (uint16_t)(LCE_CORE_IN_OBSTACLES_OFFSET + 6u * j);
        g.in[b] = g.est.obs_pos[j][0];
        g.in[b + 1u] = g.est.obs_pos[j][1];
        g.in[b + 2u] = g.est.obs_vel[j][0];
        g.in[b + 3u] = g.est.obs_vel[j][1];
        g.in[b + 4u] = g.est.obs_r[j];
        g.in[b + 5u] = 1.0f;
    }
    for (j = 0u; j < (uint16_t)LCE_CORE_IN_ARM_GAINS_SIZE; ++j) {
        g.in[LCE_CORE_IN_ARM_GAINS_OFFSET + j] = g.cfg.arm_gains[j];
    }
    g.in[LCE_CORE_IN_HOLD_OFFSET] = hold;
    lce_core_step(g.in, g.state, g.out, g.state);  /* state_next may alias state */
    /* the core's fault bits are a sum of powers of two below 2^8, always finite: exact in a uint16_t */
    g.st.core_faults = (uint16_t)g.out[LCE_CORE_OUT_FAULT_FLAGS_OFFSET];
    if ((g.st.core_faults & (LCE_CORE_FAULT_NONFINITE_INPUT | LCE_CORE_FAULT_NONFINITE_OUTPUT)) != 0u) {
        /* held (the last command or the measured joints); a corrupted state is zeroed by the core
         * itself, so the next step restarts the law rather than holding for ever */
        flags |= FW_FLAG_CORE_NONFINITE;
        g.st.core_nonfinite_tasks += 1uL;
    }
    n = fw_mb_encode_command(&g.out[LCE_CORE_OUT_THETA_CMD_OFFSET], &g.out[LCE_CORE_OUT_THETA_DOT_CMD_OFFSET],
                             (uint16_t)NJ, g.st.seq, g.cfg.slave, g.tx);
    g.st.ran_core = 1u;
    if (n == 0u) {
        /* nothing sent: the drives keep the last command, and so does the stale-joint
         * prediction (a non-finite value here would poison every later prediction) */
        flags |= FW_FLAG_ENCODE_FAILED;
        g.st.encode_failures += 1uL;
    } else if (hal_rs485_write(g.tx, n) != n) {
        /* no room for the whole frame: the port queued none of it (fw_hal.h), so nothing was
         * sent either: no frame cut short on the bus, SEQ and the last command unchanged */
        flags |= FW_FLAG_TX_OVERFLOW;
        g.st.tx_overflows += 1uL;
    } else {
        for (j = 0u; j < (uint16_t)NJ; ++j) {
            g.last_cmd[j] = g.out[LCE_CORE_OUT_THETA_CMD_OFFSET + j];
        }
        g.st.seq = (uint16_t)((uint16_t)(g.st.seq + 1u) & 0xFFFFu);
        g.st.tx_len = n;
    }
    g.st.flags = flags;
}

void fw_app_control_task(void)
{
    if (g.busy != 0u) {
        /* nested in a running task (Timer0 nesting after an overrun): the decoders and the
         * core state are in use, so do nothing this time */
        g.st.reentries += 1uL;
        return;
    }
    g.busy = 1u;
    control_task_at(hal_time_us());  /* the only clock reading of the task */
    g.busy = 0u;
}

const fw_status_t *fw_app_status(void) { return &g.st; }
const float *fw_app_inputs(void) { return g.in; }
const float *fw_app_outputs(void) { return g.out; }
const float *fw_app_state(void) { return g.state; }
const uint16_t *fw_app_tx_frame(void) { return g.tx; }
const fw_can_asm_t *fw_app_can(void) { return &g.can; }
const fw_vision_parser_t *fw_app_vision(void) { return &g.vis; }
const fw_vision_estimate_t *fw_app_vision_estimate(void) { return &g.est; }
