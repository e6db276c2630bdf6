/* fw_modbus.c - see fw_modbus.h. */
#include "fw_modbus.h"
#include "fw_bytes.h"

static void put_crc(uint16_t *out, uint16_t n)
{
    uint16_t crc = fw_crc16_modbus(out, n);
    out[n] = FW_OCTET(crc);
    out[n + 1u] = FW_OCTET(crc >> 8);
}

static uint16_t crc_ok(const uint16_t *frame, uint16_t len)
{
    uint16_t rx = (uint16_t)(FW_OCTET(frame[len - 2u]) | (uint16_t)(FW_OCTET(frame[len - 1u]) << 8));
    return (uint16_t)(fw_crc16_modbus(frame, (uint16_t)(len - 2u)) == rx);
}

uint16_t fw_mb_encode_command(const float *theta_d, const float *theta_dot_d, uint16_t n, uint16_t seq,
                              uint16_t slave, uint16_t *out)
{
    uint16_t i;
    uint16_t count;
    uint16_t len;
    if (n < 1u || n > FW_MB_MAX_JOINTS || slave > FW_MB_MAX_SLAVE) {
        return 0u;
    }
    for (i = 0u; i < n; ++i) {
        if (fw_f32_bits_finite(fw_f32_bits(theta_d[i])) == 0u
            || fw_f32_bits_finite(fw_f32_bits(theta_dot_d[i])) == 0u) {
            return 0u;
        }
    }
    count = (uint16_t)(2u + 4u * n);
    out[0] = FW_OCTET(slave);
    out[1] = FW_MB_FUNC_WRITE_MULTIPLE;
    fw_put_u16be(&out[2], 0u);
    fw_put_u16be(&out[4], count);
    out[6] = FW_OCTET(2u * count);
    fw_put_u16be(&out[7], seq);
    fw_put_u16be(&out[9], n);
    for (i = 0u; i < n; ++i) {
        fw_put_u32be(&out[11u + 8u * i], fw_f32_bits(theta_d[i]));
        fw_put_u32be(&out[15u + 8u * i], fw_f32_bits(theta_dot_d[i]));
    }
    len = (uint16_t)(7u + 2u * count);
    put_crc(out, len);
    return (uint16_t)(len + 2u);
}

uint16_t fw_mb_decode_command(const uint16_t *frame, uint16_t len, fw_mb_command_t *cmd)
{
    uint16_t count;
    uint16_t nbytes;
    uint16_t n;
    uint16_t i;
    if (len < FW_MB_REQUEST_OVERHEAD) {
        return FW_MB_LENGTH_ERROR;
    }
    if (crc_ok(frame, len) == 0u) {
        return FW_MB_CRC_ERROR;
    }
    if (FW_OCTET(frame[1]) != FW_MB_FUNC_WRITE_MULTIPLE) {
        return FW_MB_FIELD_ERROR;
    }
    if (fw_get_u16be(&frame[2]) != 0u) {
        return FW_MB_FIELD_ERROR;
    }
    count = fw_get_u16be(&frame[4]);
    nbytes = FW_OCTET(frame[6]);
    if ((uint32_t)nbytes != 2uL * (uint32_t)count || (uint32_t)len != (uint32_t)FW_MB_REQUEST_OVERHEAD + nbytes) {
        return FW_MB_LENGTH_ERROR;
    }
    if (count < 2u || ((uint16_t)(count - 2u) % 4u) != 0u) {
        return FW_MB_FIELD_ERROR;
    }
    n = (uint16_t)((count - 2u) / 4u);
    if (fw_get_u16be(&frame[9]) != n || n < 1u || n > FW_MB_MAX_JOINTS) {
        return FW_MB_FIELD_ERROR;
    }
    for (i = 0u; i < 2u * n; ++i) {
        if (fw_f32_bits_finite(fw_get_u32be(&frame[11u + 4u * i])) == 0u) {
            return FW_MB_FIELD_ERROR;
        }
    }
    cmd->slave = FW_OCTET(frame[0]);
    cmd->seq = fw_get_u16be(&frame[7]);
    cmd->n_joints = n;
    for (i = 0u; i < n; ++i) {
        cmd->theta_d[i] = fw_f32_from_bits(fw_get_u32be(&frame[11u + 8u * i]));
        cmd->theta_dot_d[i] = fw_f32_from_bits(fw_get_u32be(&frame[15u + 8u * i]));
    }
    return FW_MB_OK;
}

uint16_t fw_mb_decode_response(const uint16_t *frame, uint16_t len, uint16_t *slave, uint16_t *address,
                               uint16_t *count, uint16_t *exception_code)
{
    if (len == 5u && FW_OCTET(frame[1]) == (FW_MB_FUNC_WRITE_MULTIPLE | FW_MB_EXCEPTION_BIT)) {
        if (crc_ok(frame, len) == 0u) {
            return FW_MB_CRC_ERROR;
        }
        *slave = FW_OCTET(frame[0]);
        *exception_code = FW_OCTET(frame[2]);
        return FW_MB_EXCEPTION;
    }
    if (len != FW_MB_RESPONSE_LENGTH) {
        return FW_MB_LENGTH_ERROR;
    }
    if (crc_ok(frame, len) == 0u) {
        return FW_MB_CRC_ERROR;
    }
    if (FW_OCTET(frame[1]) != FW_MB_FUNC_WRITE_MULTIPLE) {
        return FW_MB_FIELD_ERROR;
    }
    *slave = FW_OCTET(frame[0]);
    *address = fw_get_u16be(&frame[2]);
    *count = fw_get_u16be(&frame[4]);
    return FW_MB_OK;
}

uint16_t fw_mb_encode_response(uint16_t address, uint16_t count, uint16_t slave, uint16_t *out)
{
    if (slave < 1u || slave > FW_MB_MAX_SLAVE || count < 1u || count > FW_MB_MAX_READ_REGISTERS) {
        return 0u;
    }
    out[0] = FW_OCTET(slave);
    out[1] = FW_MB_FUNC_WRITE_MULTIPLE;
    fw_put_u16be(&out[2], address);
    fw_put_u16be(&out[4], count);
    put_crc(out, 6u);
    return FW_MB_RESPONSE_LENGTH;
}
