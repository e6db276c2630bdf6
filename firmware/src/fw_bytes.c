/* fw_bytes.c - see fw_bytes.h. */
#include "fw_bytes.h"

uint16_t fw_get_u16le(const uint16_t *b)
{
    return (uint16_t)(FW_OCTET(b[0]) | (uint16_t)(FW_OCTET(b[1]) << 8));
}

uint32_t fw_get_u32le(const uint16_t *b)
{
    return (uint32_t)FW_OCTET(b[0]) | ((uint32_t)FW_OCTET(b[1]) << 8) | ((uint32_t)FW_OCTET(b[2]) << 16)
        | ((uint32_t)FW_OCTET(b[3]) << 24);
}

uint16_t fw_get_u16be(const uint16_t *b)
{
    return (uint16_t)((uint16_t)(FW_OCTET(b[0]) << 8) | FW_OCTET(b[1]));
}

uint32_t fw_get_u32be(const uint16_t *b)
{
    return ((uint32_t)FW_OCTET(b[0]) << 24) | ((uint32_t)FW_OCTET(b[1]) << 16) | ((uint32_t)FW_OCTET(b[2]) << 8)
        | (uint32_t)FW_OCTET(b[3]);
}

void fw_put_u16le(uint16_t *b, uint16_t v)
{
    b[0] = FW_OCTET(v);
    b[1] = FW_OCTET(v >> 8);
}

void fw_put_u32le(uint16_t *b, uint32_t v)
{
    b[0] = FW_OCTET(v);
    b[1] = FW_OCTET(v >> 8);
    b[2] = FW_OCTET(v >> 16);
    b[3] = FW_OCTET(v >> 24);
}

void fw_put_u16be(uint16_t *b, uint16_t v)
{
    b[0] = FW_OCTET(v >> 8);
    b[1] = FW_OCTET(v);
}

void fw_put_u32be(uint16_t *b, uint32_t v)
{
    b[0] = FW_OCTET(v >> 24);
    b[1] = FW_OCTET(v >> 16);
    b[2] = FW_OCTET(v >> 8);
    b[3] = FW_OCTET(v);
}

int32_t fw_s32_from_u32(uint32_t u)
{
    if ((u & 0x80000000uL) != 0uL) {
        return -(int32_t)(~u & 0x7FFFFFFFuL) - 1L;
    }
    return (int32_t)u;
}

int16_t fw_s16_from_u16(uint16_t u)
{
    if ((u & 0x8000u) != 0u) {
        return (int16_t)(-(int16_t)((uint16_t)~u & 0x7FFFu) - 1);
    }
    return (int16_t)u;
}

uint32_t fw_u32_from_s32(int32_t s)
{
    if (s < 0L) {
        return ~(uint32_t)(-(s + 1L));
    }
    return (uint32_t)s;
}

uint16_t fw_u16_from_s16(int16_t s)
{
    if (s < 0) {
        return (uint16_t)~(uint16_t)(-(s + 1));
    }
    return (uint16_t)s;
}

typedef union {
    float f;
    uint32_t u;
} fw_f32_pun_t;

float fw_f32_from_bits(uint32_t u)
{
    fw_f32_pun_t p;
    p.u = u;
    return p.f;
}

uint32_t fw_f32_bits(float f)
{
    fw_f32_pun_t p;
    p.f = f;
    return p.u;
}

uint16_t fw_f32_bits_finite(uint32_t u)
{
    return (uint16_t)(((u >> 23) & 0xFFuL) != 0xFFuL);
}

uint16_t fw_crc16_modbus_update(uint16_t crc, uint16_t octet)
{
    uint16_t k;
    crc = (uint16_t)(crc ^ FW_OCTET(octet));
    for (k = 0u; k < 8u; ++k) {
        if ((crc & 1u) != 0u) {
            crc = (uint16_t)((uint16_t)(crc >> 1) ^ 0xA001u);
        } else {
            crc = (uint16_t)(crc >> 1);
        }
    }
    return crc;
}

#ifdef FW_HOST_COUNTERS
uint32_t fw_crc_ccitt_updates;
#endif

uint16_t fw_crc16_ccitt_update(uint16_t crc, uint16_t octet)
{
    uint16_t k;
#ifdef FW_HOST_COUNTERS
    fw_crc_ccitt_updates += 1uL;
#endif
    crc = (uint16_t)(crc ^ (uint16_t)(FW_OCTET(octet) << 8));
    for (k = 0u; k < 8u; ++k) {
        if ((crc & 0x8000u) != 0u) {
            crc = (uint16_t)(((uint16_t)(crc << 1) ^ 0x1021u) & 0xFFFFu);
        } else {
            crc = (uint16_t)((uint16_t)(crc << 1) & 0xFFFFu);
        }
    }
    return crc;
}

uint16_t fw_crc16_modbus(const uint16_t *b, uint16_t n)
{
    uint16_t crc = 0xFFFFu;
    uint16_t i;
    for (i = 0u; i < n; ++i) {
        crc = fw_crc16_modbus_update(crc, b[i]);
    }
    return crc;
}

uint16_t fw_crc16_ccitt_false(const uint16_t *b, uint16_t n)
{
    uint16_t crc = 0xFFFFu;
    uint16_t i;
    for (i = 0u; i < n; ++i) {
        crc = fw_crc16_ccitt_update(crc, b[i]);
    }
    return crc;
}
