/* fw_vision.c - see fw_vision.h. */
#include "fw_vision.h"
#include "fw_bytes.h"

#define RING_MASK (FW_VIS_RING - 1u)

#define K_NO 0u
#define K_MORE 1u
#define K_BAD_LENGTH 2u
#define K_BAD_CRC 3u
#define K_OK 4u

#define XPOW_N (FW_VIS_MAX_PACKET - 3u)  /* CRC spans of 0..248 octets */

/* xpow[n] = x^(8 n) mod P, P = x^16 + x^12 + x^5 + 1 (CRC-16/CCITT): the CRC register
 * update of n zero octets.  Filled by fw_vision_init (the same values every time). */
static uint16_t xpow[XPOW_N];

static uint16_t at(const fw_vision_parser_t *p, uint16_t i)
{
    return p->buf[(uint16_t)(p->head + i) & RING_MASK];
}

static uint16_t pre_at(const fw_vision_parser_t *p, uint16_t i)
{
    return p->crc_pre[(uint16_t)(p->head + i) & RING_MASK];
}

/* a * b mod P in GF(2)[x] (the CRC register algebra), 16 shift-and-add steps */
static uint16_t gf_mul(uint16_t a, uint16_t b)
{
    uint16_t r = 0u;
    uint16_t k;
    for (k = 0u; k < 16u; ++k) {
        uint16_t top = (uint16_t)(r & 0x8000u);
        r = (uint16_t)((uint16_t)(r << 1) & 0xFFFFu);
        if (top != 0u) {
            r = (uint16_t)(r ^ 0x1021u);
        }
        if (((uint16_t)(b >> (15u - k)) & 1u) != 0u) {
            r = (uint16_t)(r ^ a);
        }
    }
    return r;
}

static uint16_t len_ok(uint16_t length)
{
    return (uint16_t)(length >= FW_VIS_FIXED_PAYLOAD
                      && length <= FW_VIS_FIXED_PAYLOAD + FW_VIS_OBSTACLE_SIZE * FW_VIS_WIRE_MAX_OBSTACLES
                      && ((uint16_t)(length - FW_VIS_FIXED_PAYLOAD) % FW_VIS_OBSTACLE_SIZE) == 0u);
}

/* CRC of the candidate at buffer offset i with total length total: 1 if it matches.
 * The register is linear: update(c, b) = c x^8 + b x^16 mod P, so with Z(s) the register
 * (from 0) before stream octet s, the CRC over octets [a, e) from init I is
 * Z(e) + (I + Z(a)) x^(8 (e - a)) mod P.  Here a = i + 2 (LEN), e = i + total - 2 (the
 * first CRC octet, buffered since the candidate is complete), I = 0xFFFF. */
static uint16_t crc_ok_at(fw_vision_parser_t *p, uint16_t i, uint16_t total)
{
    uint16_t za = pre_at(p, (uint16_t)(i + 2u));
    uint16_t ze = pre_at(p, (uint16_t)(i + total - 2u));
    uint16_t crc = (uint16_t)(ze ^ gf_mul((uint16_t)(0xFFFFu ^ za), xpow[total - 4u]));
    uint16_t rx = (uint16_t)(at(p, (uint16_t)(i + total - 2u)) | (uint16_t)(at(p, (uint16_t)(i + total - 1u)) << 8));
    p->crc_checks += 1uL;
    return (uint16_t)(crc == rx);
}

static uint16_t classify_head(fw_vision_parser_t *p, uint16_t *total)
{
    uint16_t length;
    *total = 0u;
    if (at(p, 0u) != FW_VIS_SYNC0) {
        return K_NO;
    }
    if (p->len < 2u) {
        return K_MORE;
    }
    if (at(p, 1u) != FW_VIS_SYNC1) {
        return K_NO;
    }
    if (p->len < 3u) {
        return K_MORE;
    }
    length = at(p, 2u);
    if (len_ok(length) == 0u) {
        return K_BAD_LENGTH;
    }
    *total = (uint16_t)(length + 5u);
    if (p->len < *total) {
        return K_MORE;
    }
    return crc_ok_at(p, 0u, *total) != 0u ? K_OK : K_BAD_CRC;
}

/* a complete CRC-valid candidate starts at a buffer offset in [start, stop) */
static uint16_t valid_after(const fw_vision_parser_t *p, uint16_t start, uint16_t stop)
{
    uint16_t k;
    for (k = 0u; k < p->n_valid; ++k) {
        uint32_t rel = p->valid_pos[k] - p->head_pos;
        if (rel >= (uint32_t)start && rel < (uint32_t)stop && rel < (uint32_t)p->len) {
            return 1u;
        }
    }
    return 0u;
}

static void drop(fw_vision_parser_t *p, uint16_t n)
{
    p->head = (uint16_t)((uint16_t)(p->head + n) & RING_MASK);
    p->len = (uint16_t)(p->len - n);
    p->head_pos += (uint32_t)n;
    p->stats[FW_VIS_ST_GARBAGE_BYTES] += (uint32_t)n;
}

static void reject(fw_vision_parser_t *p, uint16_t reason)
{
    p->stats[reason] += 1uL;
    drop(p, 1u);
}

/* the binary32 pattern of the 4 little-endian octets at buffer offset i */
static uint32_t bits_at(const fw_vision_parser_t *p, uint16_t i)
{
    uint16_t b[4];
    b[0] = at(p, i);
    b[1] = at(p, (uint16_t)(i + 1u));
    b[2] = at(p, (uint16_t)(i + 2u));
    b[3] = at(p, (uint16_t)(i + 3u));
    return fw_get_u32le(b);
}

/* range checks on bit patterns of finite values (fw_vision.h): no float comparison */
static uint16_t abs_above(uint32_t u, uint32_t limit_bits)
{
    return (uint16_t)((u & 0x7FFFFFFFuL) > limit_bits);
}

static uint16_t radius_bad(uint32_t u)
{
    return (uint16_t)(u == 0uL || u > FW_VIS_RADIUS_MAX_BITS);  /* also any sign bit set */
}

/* the head is a complete CRC-valid packet of length total: decode and check it.
 * 0 accepted, else the statistic of the rejection */
static uint16_t decode_head(const fw_vision_parser_t *p, uint16_t total, fw_vision_frame_t *f)
{
    uint16_t b[6];
    uint16_t n = at(p, 21u);
    uint16_t k;
    uint16_t finite = 1u;
    uint16_t bad = 0u;
    uint32_t ux;
    uint32_t uy;
    uint32_t uphi;
    if ((uint32_t)at(p, 2u) != (uint32_t)FW_VIS_FIXED_PAYLOAD + (uint32_t)FW_VIS_OBSTACLE_SIZE * n) {
        return FW_VIS_ST_BAD_LENGTH;
    }
    (void)total;
    for (k = 0u; k < 6u; ++k) {
        b[k] = at(p, (uint16_t)(3u + k));
    }
    ux = bits_at(p, 9u);
    uy = bits_at(p, 13u);
    uphi = bits_at(p, 17u);
    f->seq = fw_get_u16le(&b[0]);
    f->timestamp_us = fw_get_u32le(&b[2]);
    f->x = fw_f32_from_bits(ux);
    f->y = fw_f32_from_bits(uy);
    f->phi = fw_f32_from_bits(uphi);
    f->n_obstacles = n;
    finite = (uint16_t)(fw_f32_bits_finite(ux) & fw_f32_bits_finite(uy) & fw_f32_bits_finite(uphi));
    bad = (uint16_t)(abs_above(ux, FW_VIS_COORD_LIMIT_BITS) | abs_above(uy, FW_VIS_COORD_LIMIT_BITS)
                     | abs_above(uphi, FW_VIS_PHI_LIMIT_BITS));
    for (k = 0u; k < n; ++k) {  /* n <= 19: LEN was checked */
        uint16_t o = (uint16_t)(22u + 12u * k);
        uint32_t u0 = bits_at(p, o);
        uint32_t u1 = bits_at(p, (uint16_t)(o + 4u));
        uint32_t u2 = bits_at(p, (uint16_t)(o + 8u));
        f->obstacle[k][0] = fw_f32_from_bits(u0);
        f->obstacle[k][1] = fw_f32_from_bits(u1);
        f->obstacle[k][2] = fw_f32_from_bits(u2);
        finite = (uint16_t)(finite & fw_f32_bits_finite(u0) & fw_f32_bits_finite(u1) & fw_f32_bits_finite(u2));
        bad = (uint16_t)(bad | abs_above(u0, FW_VIS_COORD_LIMIT_BITS) | abs_above(u1, FW_VIS_COORD_LIMIT_BITS)
                         | radius_bad(u2));
    }
    if (n > p->max_obstacles || finite == 0u || bad != 0u) {
        return FW_VIS_ST_OUT_OF_RANGE;
    }
    return 0u;
}

void fw_vision_init(fw_vision_parser_t *p, uint16_t max_obstacles)
{
    uint16_t k;
    for (k = 0u; k < FW_VIS_RING; ++k) {
        p->buf[k] = 0u;
    }
    p->head = 0u;
    p->len = 0u;
    p->head_pos = 0uL;
    p->n_valid = 0u;
    for (k = 0u; k <= FW_VIS_WIRE_MAX_OBSTACLES; ++k) {
        p->valid_pos[k] = 0uL;
    }
    for (k = 0u; k < FW_VIS_RING; ++k) {
        p->crc_pre[k] = 0u;
    }
    p->crc_end = 0u;
    p->octets = 0uL;
    p->crc_checks = 0uL;
    p->steps = 0uL;
    xpow[0] = 1u;
    for (k = 1u; k < XPOW_N; ++k) {
        xpow[k] = fw_crc16_ccitt_update(xpow[k - 1u], 0u);
    }
    p->max_obstacles = max_obstacles <= FW_VIS_WIRE_MAX_OBSTACLES ? max_obstacles : FW_VIS_WIRE_MAX_OBSTACLES;
    p->have_seq = 0u;
    p->last_seq = 0u;
    for (k = 0u; k < (uint16_t)FW_VIS_N_STATS; ++k) {
        p->stats[k] = 0uL;
    }
}

uint16_t fw_vision_feed(fw_vision_parser_t *p, uint16_t octet, fw_vision_frame_t *frame)
{
    uint16_t k;
    uint16_t guard;
    uint16_t got = 0u;
    if (p->len >= FW_VIS_RING) {  /* cannot happen (len <= 252 after a scan): stay safe */
        drop(p, 1u);
    }
    p->buf[(uint16_t)(p->head + p->len) & RING_MASK] = FW_OCTET(octet);
    p->crc_pre[(uint16_t)(p->head + p->len) & RING_MASK] = p->crc_end;
    p->crc_end = fw_crc16_ccitt_update(p->crc_end, octet);
    p->len = (uint16_t)(p->len + 1u);
    p->octets += 1uL;
    /* the complete CRC-valid candidates that end at this octet (bounded look-ahead) */
    p->n_valid = 0u;
    for (k = 0u; k <= FW_VIS_WIRE_MAX_OBSTACLES; ++k) {
        uint16_t total = (uint16_t)(24u + 12u * k);
        uint16_t j;
        if (total > p->len) {
            break;
        }
        p->steps += 1uL;
        j = (uint16_t)(p->len - total);
        if (at(p, j) == FW_VIS_SYNC0 && at(p, (uint16_t)(j + 1u)) == FW_VIS_SYNC1
            && at(p, (uint16_t)(j + 2u)) == (uint16_t)(total - 5u) && crc_ok_at(p, j, total) != 0u) {
            p->valid_pos[p->n_valid] = p->head_pos + (uint32_t)j;
            p->n_valid = (uint16_t)(p->n_valid + 1u);
        }
    }
    for (guard = 0u; guard <= FW_VIS_RING && p->len > 0u; ++guard) {
        uint16_t total = 0u;
        uint16_t kind;
        p->steps += 1uL;
        kind = classify_head(p, &total);
        if (kind == K_NO) {
            drop(p, 1u);
        } else if (kind == K_MORE) {
            if (total != 0u && valid_after(p, 1u, p->len) != 0u) {
                reject(p, FW_VIS_ST_TRUNCATED);
            } else {
                break;
            }
        } else if (kind == K_BAD_LENGTH) {
            reject(p, valid_after(p, 1u, 3u) != 0u ? FW_VIS_ST_TRUNCATED : FW_VIS_ST_BAD_LENGTH);
        } else if (kind == K_BAD_CRC) {
            reject(p, valid_after(p, 1u, total) != 0u ? FW_VIS_ST_TRUNCATED : FW_VIS_ST_BAD_CRC);
        } else {
            uint16_t why = decode_head(p, total, frame);
            if (why != 0u) {
                drop(p, total);
                p->stats[why] += 1uL;
            } else {
                p->head = (uint16_t)((uint16_t)(p->head + total) & RING_MASK);
                p->len = (uint16_t)(p->len - total);
                p->head_pos += (uint32_t)total;
                p->stats[FW_VIS_ST_FRAMES_OK] += 1uL;
                if (p->have_seq != 0u && frame->seq != (uint16_t)((uint16_t)(p->last_seq + 1u) & 0xFFFFu)) {
                    p->stats[FW_VIS_ST_SEQ_GAPS] += 1uL;
                }
                p->have_seq = 1u;
                p->last_seq = frame->seq;
                got = 1u;
            }
        }
    }
    return got;
}

uint16_t fw_vision_encode(const fw_vision_frame_t *frame, uint16_t *out)
{
    uint16_t n = frame->n_obstacles;
    uint16_t k;
    uint16_t total;
    uint16_t crc;
    if (n > FW_VIS_WIRE_MAX_OBSTACLES) {
        return 0u;
    }
    total = (uint16_t)(24u + 12u * n);
    out[0] = FW_VIS_SYNC0;
    out[1] = FW_VIS_SYNC1;
    out[2] = (uint16_t)(FW_VIS_FIXED_PAYLOAD + FW_VIS_OBSTACLE_SIZE * n);
    fw_put_u16le(&out[3], frame->seq);
    fw_put_u32le(&out[5], frame->timestamp_us);
    fw_put_u32le(&out[9], fw_f32_bits(frame->x));
    fw_put_u32le(&out[13], fw_f32_bits(frame->y));
    fw_put_u32le(&out[17], fw_f32_bits(frame->phi));
    out[21] = n;
    for (k = 0u; k < n; ++k) {
        fw_put_u32le(&out[22u + 12u * k], fw_f32_bits(frame->obstacle[k][0]));
        fw_put_u32le(&out[26u + 12u * k], fw_f32_bits(frame->obstacle[k][1]));
        fw_put_u32le(&out[30u + 12u * k], fw_f32_bits(frame->obstacle[k][2]));
    }
    crc = fw_crc16_ccitt_false(&out[2], (uint16_t)(total - 4u));
    fw_put_u16le(&out[total - 2u], crc);
    return total;
}
