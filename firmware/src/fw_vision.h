/*
 * fw_vision.h - SCI vision packets (docs/protocols.md 3) and their streaming parser.
 *
 * Packet: A5 5A LEN SEQ(u16 LE) T_US(u32 LE) x y phi (f32 LE) N_OBS, N_OBS x
 * (x, y, radius) f32 LE, CRC-16/CCITT-FALSE over LEN..last obstacle byte, low
 * byte first.  LEN = 19 + 12n, n <= 19 (largest packet 252 octets).
 *
 * The parser is lce_ctrl.protocols.vision_packet.VisionParser fed one octet at
 * a time: same acceptance order, same resynchronisation (drop the first byte of
 * a rejected candidate), same statistics.  Its look-ahead ("a CRC-valid packet
 * starts later in the buffer") is bounded: with one octet per call a new
 * complete packet can only end at the octet just received, so at most 20
 * positions (one per LEN) are tested per octet, and only where the sync pair
 * and that LEN are present.  256-entry uint16_t ring buffer, no dynamic memory.
 *
 * Fixed cost per octet: every candidate's CRC comes from two stored prefix states
 * (crc_pre[]: the CRC register, started at 0, before each buffered octet) in one
 * 16-step GF(2) product with x^(8n) mod P (a 249-entry table made by fw_vision_init),
 * not from a pass over its up to 248 octets.  So a stream crafted to offer many
 * candidates (sync + LEN every 3 octets) costs what any stream costs: per octet one
 * CRC register update, at most 20 look-ahead probes and, over any N consecutive
 * octets, at most 2 (N + 251) / 3 + 2 candidate checks (each stream position is checked
 * at most once as a look-ahead candidate and once as the head; candidates start at
 * least 3 octets apart).  The work counters count them.
 */
#ifndef FW_VISION_H
#define FW_VISION_H

#include <stdint.h>

#define FW_VIS_SYNC0 0xA5u
#define FW_VIS_SYNC1 0x5Au
#define FW_VIS_FIXED_PAYLOAD 19u
#define FW_VIS_OBSTACLE_SIZE 12u
#define FW_VIS_WIRE_MAX_OBSTACLES 19u
#define FW_VIS_MAX_PACKET (24u + 12u * FW_VIS_WIRE_MAX_OBSTACLES)  /* 252 */
#define FW_VIS_RING 256u
/* Range limits as binary32 bit patterns.  The checks compare patterns, not floats: for a
 * finite v, |v| <= L exactly when (bits(v) & 0x7FFFFFFF) <= bits(L), and 0 < r <= R exactly
 * when bits(r) is in 1 .. bits(R), so the verdict does not depend on how the FPU treats
 * subnormals (the C28x's FPU32 reads them as zero: a float test r > 0.0f rejected a
 * subnormal radius that Python and IEEE hosts accept). */
#define FW_VIS_COORD_LIMIT_MM 2000.0f
#define FW_VIS_RADIUS_MAX_MM 500.0f
#define FW_VIS_COORD_LIMIT_BITS 0x44FA0000uL  /* 2000.0f */
#define FW_VIS_RADIUS_MAX_BITS 0x43FA0000uL   /* 500.0f */
#define FW_VIS_PHI_LIMIT_BITS 0x40C90FDBuL    /* float32 nearest 2 pi, 6.28318548f */

enum {
    FW_VIS_ST_FRAMES_OK = 0,
    FW_VIS_ST_BAD_LENGTH,
    FW_VIS_ST_BAD_CRC,
    FW_VIS_ST_OUT_OF_RANGE,
    FW_VIS_ST_TRUNCATED,
    FW_VIS_ST_GARBAGE_BYTES,
    FW_VIS_ST_SEQ_GAPS,
    FW_VIS_N_STATS
};

typedef struct {
    uint16_t seq;
    uint32_t timestamp_us;
    float x;
    float y;
    float phi;
    uint16_t n_obstacles;
    float obstacle[FW_VIS_WIRE_MAX_OBSTACLES][3];  /* x, y, radius [mm] */
} fw_vision_frame_t;

typedef struct {
    uint16_t buf[FW_VIS_RING];
    uint16_t head;        /* ring index of the oldest buffered octet */
    uint16_t len;         /* octets buffered */
    uint32_t head_pos;    /* stream position of buf[head] */
    uint16_t n_valid;     /* complete CRC-valid candidates ending at the newest octet */
    uint32_t valid_pos[FW_VIS_WIRE_MAX_OBSTACLES + 1u];
    uint16_t max_obstacles;
    uint16_t have_seq;
    uint16_t last_seq;
    uint16_t crc_pre[FW_VIS_RING];  /* CRC-16 register (from 0) before each buffered octet */
    uint16_t crc_end;     /* ... after the newest octet */
    uint32_t stats[FW_VIS_N_STATS];
    uint32_t octets;      /* work counters: octets fed, */
    uint32_t crc_checks;  /* candidate CRCs checked, */
    uint32_t steps;       /* look-ahead probes + head-loop iterations */
} fw_vision_parser_t;

void fw_vision_init(fw_vision_parser_t *p, uint16_t max_obstacles);
/* Feed one octet; 1 if it completed an accepted packet (written to *frame). */
uint16_t fw_vision_feed(fw_vision_parser_t *p, uint16_t octet, fw_vision_frame_t *frame);
/* Encode a frame (no range checks: like encode_vision(validate=False)); length or 0. */
uint16_t fw_vision_encode(const fw_vision_frame_t *frame, uint16_t *out);

#endif /* FW_VISION_H */
