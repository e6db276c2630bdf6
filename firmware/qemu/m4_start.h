/* m4_start.h - what the QEMU Cortex-M4F harness gives its test programs (m4_start.c). */
#ifndef M4_START_H
#define M4_START_H

#include <stdint.h>

void m4_write(const char *text);
void m4_write_u32(uint32_t value);
void m4_exit(int ok);

#endif /* M4_START_H */
