/*
 * fw_modbus.h - RS485 joint commands: Modbus RTU function 0x10 (docs/protocols.md 2).
 *
 * Request: slave, 0x10, start 0x0000 (BE), count W = 2 + 4n (BE), byte count 2W,
 * registers SEQ, NJ, then per joint THETA_D[i], DTHETA_D[i] as float32 ABCD
 * (the big-endian bytes of the bit pattern), CRC-16/MODBUS low byte first.
 */
#ifndef FW_MODBUS_H
#define FW_MODBUS_H

#include <stdint.h>

#define FW_MB_FUNC_WRITE_MULTIPLE 0x10u
#define FW_MB_EXCEPTION_BIT 0x80u
#define FW_MB_DEFAULT_SLAVE 1u
#define FW_MB_MAX_SLAVE 247u        /* unicast addresses are 1..247 (Modbus over serial line, 2.2) */
#define FW_MB_MAX_READ_REGISTERS 123u  /* a response of at most 123 registers fits 256 octets */
#define FW_MB_MAX_JOINTS 8u
#define FW_MB_REQUEST_OVERHEAD 9u
#define FW_MB_MAX_FRAME (FW_MB_REQUEST_OVERHEAD + 2u * (2u + 4u * FW_MB_MAX_JOINTS))  /* 77 */
#define FW_MB_RESPONSE_LENGTH 8u

/* decode results (the Python exception classes) */
#define FW_MB_OK 0u
#define FW_MB_LENGTH_ERROR 1u
#define FW_MB_CRC_ERROR 2u
#define FW_MB_FIELD_ERROR 3u
#define FW_MB_EXCEPTION 4u  /* a valid 0x90 exception response */

typedef struct {
    uint16_t slave;
    uint16_t seq;
    uint16_t n_joints;
    float theta_d[FW_MB_MAX_JOINTS];
    float theta_dot_d[FW_MB_MAX_JOINTS];
} fw_mb_command_t;

/* Encode one command into out[] (FW_MB_MAX_FRAME octets); the frame length, or 0 if
 * n is outside 1..8, slave > 247 or a value is not finite (nothing written then). */
uint16_t fw_mb_encode_command(const float *theta_d, const float *theta_dot_d, uint16_t n, uint16_t seq,
                              uint16_t slave, uint16_t *out);
/* Full validation in the order of decode_command(); FW_MB_OK fills cmd. */
uint16_t fw_mb_decode_command(const uint16_t *frame, uint16_t len, fw_mb_command_t *cmd);
/* The slave's answer: FW_MB_OK (address/count echoed) or FW_MB_EXCEPTION (code set). */
uint16_t fw_mb_decode_response(const uint16_t *frame, uint16_t len, uint16_t *slave, uint16_t *address,
                               uint16_t *count, uint16_t *exception_code);
uint16_t fw_mb_encode_response(uint16_t address, uint16_t count, uint16_t slave, uint16_t *out);

#endif /* FW_MODBUS_H */
