/*
 * fw_bytes.h - octet streams, byte order and float bit patterns (SPEC 5).
 *
 * A "byte" is one octet held in a uint16_t, always masked with 0xFF: the code
 * never uses 8-bit integer types, char arrays or sizeof to walk a buffer, so it is
 * the same on a CHAR_BIT = 8 host and on the C28x (CHAR_BIT = 16).  Multi-byte
 * values are assembled with explicit shifts on uint32_t (cast before shifting
 * by 16 or 24: int is 16 bits on the C28x).
 *
 * float <-> uint32_t: through a union (fw_bytes.c).  C99 (6.5.2.3, TC3
 * footnote 82) reinterprets the bytes of the member last stored; float and
 * uint32_t ("unsigned long") are both 32 bits on the C28x (FPU32, COFF and
 * EABI), on Cortex-M and on the host, and IEEE-754 binary32 everywhere.
 * No memcpy of floats into byte buffers anywhere.
 */
#ifndef FW_BYTES_H
#define FW_BYTES_H

#include <stdint.h>

#define FW_OCTET(x) ((uint16_t)((x) & 0xFFu))

uint16_t fw_get_u16le(const uint16_t *b);
uint32_t fw_get_u32le(const uint16_t *b);
uint16_t fw_get_u16be(const uint16_t *b);
uint32_t fw_get_u32be(const uint16_t *b);
void fw_put_u16le(uint16_t *b, uint16_t v);
void fw_put_u32le(uint16_t *b, uint32_t v);
void fw_put_u16be(uint16_t *b, uint16_t v);
void fw_put_u32be(uint16_t *b, uint32_t v);

/* two's complement reinterpretation without implementation-defined casts */
int32_t fw_s32_from_u32(uint32_t u);
int16_t fw_s16_from_u16(uint16_t u);
uint32_t fw_u32_from_s32(int32_t s);
uint16_t fw_u16_from_s16(int16_t s);

float fw_f32_from_bits(uint32_t u);
uint32_t fw_f32_bits(float f);
/* 1 if the binary32 pattern is finite (exponent not all ones) */
uint16_t fw_f32_bits_finite(uint32_t u);

/* CRC updates, one octet at a time (bitwise: no 256-entry table in flash) */
uint16_t fw_crc16_modbus_update(uint16_t crc, uint16_t octet);
uint16_t fw_crc16_ccitt_update(uint16_t crc, uint16_t octet);
uint16_t fw_crc16_modbus(const uint16_t *b, uint16_t n);
uint16_t fw_crc16_ccitt_false(const uint16_t *b, uint16_t n);

#ifdef FW_HOST_COUNTERS
/* host builds only (-DFW_HOST_COUNTERS): CRC-16/CCITT octet updates so far (the work bound tests) */
extern uint32_t fw_crc_ccitt_updates;
#endif

#endif /* FW_BYTES_H */
