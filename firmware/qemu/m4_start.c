/*
 * m4_start.c - bare-metal start-up for the generated core on QEMU's mps2-an386
 * (Cortex-M4F, single-precision FPU): vector table, FPU enable, bss clear, and
 * ARM semihosting for text output and exit (QEMU: -semihosting-config enable=on).
 *
 * This is a test harness for the host, not part of the target firmware: it runs
 * lce_core_selftest() on another instruction set and compiler than the host's,
 * so that "the same bits on every platform" is checked, not assumed.
 */
#include <stdint.h>

#include "m4_start.h"

extern uint32_t m4_bss_start;
extern uint32_t m4_bss_end;
extern uint32_t m4_stack_top;

int main(void);
void m4_reset(void);
void m4_fault(void);

/* ARM semihosting: operation in r0, argument in r1, result in r0. */
static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void m4_write(const char *text)
{
    (void)semihost(0x04u, text); /* SYS_WRITE0 */
}

void m4_write_u32(uint32_t value)
{
    char buf[11];
    int i = 10;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + (int)(value % 10u));
        value /= 10u;
    } while (value != 0u && i > 0);
    m4_write(&buf[i]);
}

void m4_exit(int ok)
{
    /* SYS_EXIT: ADP_Stopped_ApplicationExit makes QEMU exit with status 0, any other reason with 1 */
    (void)semihost(0x18u, (const void *)(uintptr_t)(ok ? 0x20026u : 0x20023u));
    for (;;) {
    }
}

void m4_fault(void)
{
    m4_write("M4 FAULT\n");
    m4_exit(0);
}

void m4_reset(void)
{
    volatile uint32_t *cpacr = (volatile uint32_t *)0xE000ED88u;
    uint32_t *p;
    *cpacr |= 0xFu << 20; /* CP10 and CP11: full access to the FPU */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    for (p = &m4_bss_start; p < &m4_bss_end; ++p) {
        *p = 0u;
    }
    m4_exit(main() == 0);
}

/* initial stack pointer, reset, NMI, HardFault, MemManage, BusFault, UsageFault */
__attribute__((section(".vectors"), used)) static const uintptr_t m4_vectors[7] = {
    (uintptr_t)&m4_stack_top, (uintptr_t)m4_reset, (uintptr_t)m4_fault, (uintptr_t)m4_fault,
    (uintptr_t)m4_fault, (uintptr_t)m4_fault, (uintptr_t)m4_fault,
};
