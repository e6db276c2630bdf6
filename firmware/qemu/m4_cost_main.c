/*
 * m4_cost_main.c - how many instructions the emulated Cortex-M4F executes for one
 * lce_core_step, on each vector of the self-test it is built with.
 *
 * The step's cost is meant to be fixed: straight-line code, no loops on data,
 * every select between values already computed. This measures it on a real
 * compiler and instruction set instead of assuming it. QEMU runs with
 * -icount shift=10: virtual time advances by 1024 ns per guest instruction, so
 * SysTick (counting down on the board's processor clock) moves by the same
 * number of ticks for every instruction. Three calibration blocks of 100, 5100
 * and 10100 nops give the ticks per instruction, show that the count is linear,
 * and give what the reads themselves add; the host divides
 * (lce_ctrl/firmware/m4_cost.py).
 *
 * Output, one line each (semihosting):
 *
 *   LCE_COST_CAL nop100=T1 nop5100=T2 nop10100=T3
 *   LCE_COST v=V ticks=T
 *   LCE_COST_END vectors=N
 *
 * It includes the self-test's source for its vector tables (static there).
 */
#include <stdint.h>

#include "lce_core_selftest.c"
#include "m4_start.h"

#define M4_SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define M4_SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define M4_SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define M4_SYST_MASK 0x00FFFFFFu
/* enable, no interrupt, processor clock */
#define M4_SYST_RUN 5u

/* SysTick ticks across N nops, read in the same asm block so that nothing else
 * lies between the two reads (the compiler schedules around a C volatile read).
 * The register's address is built in the block (movw / movt: 0xE000E018, SYST_CVR)
 * because a literal pool would lie out of a load's reach behind 10,000 nops. */
#define M4_TEXT_(x) #x
#define M4_TEXT(x) M4_TEXT_(x)
#define M4_NOP_TICKS(name, N)                                                       \
    static __attribute__((noinline)) uint32_t name(void)                           \
    {                                                                               \
        uint32_t m4_a_, m4_b_, m4_p_;                                               \
        __asm__ volatile("movw %2, #0xE018\n\tmovt %2, #0xE000\n\t"                \
                         "ldr %0, [%2]\n\t.rept " M4_TEXT(N) "\n\tnop\n\t.endr\n\t" \
                         "ldr %1, [%2]"                                             \
                         : "=&r"(m4_a_), "=&r"(m4_b_), "=&r"(m4_p_)                 \
                         :                                                          \
                         : "memory");                                               \
        return m4_elapsed(m4_a_, m4_b_);                                            \
    }

static uint32_t m4_elapsed(uint32_t start, uint32_t end)
{
    return (start - end) & M4_SYST_MASK; /* SysTick counts down, 24 bits */
}

M4_NOP_TICKS(m4_nop_ticks_100, 100)
M4_NOP_TICKS(m4_nop_ticks_5100, 5100)
M4_NOP_TICKS(m4_nop_ticks_10100, 10100)

static void m4_report(const char *name, uint32_t value)
{
    m4_write(name);
    m4_write_u32(value);
}

int main(void)
{
    uint32_t a, b, t100, t5100, t10100;
    uint16_t v, i;
    M4_SYST_RVR = M4_SYST_MASK;
    M4_SYST_CVR = 0u;
    M4_SYST_CSR = M4_SYST_RUN;

    t100 = m4_nop_ticks_100();
    t5100 = m4_nop_ticks_5100();
    t10100 = m4_nop_ticks_10100();
    m4_report("LCE_COST_CAL nop100=", t100);
    m4_report(" nop5100=", t5100);
    m4_report(" nop10100=", t10100);
    m4_write("\n");

    for (v = 0u; v < (uint16_t)LCE_CORE_SELFTEST_N_VECTORS; ++v) {
        for (i = 0u; i < (uint16_t)LCE_CORE_N_INPUTS; ++i) {
            lce_selftest_u[i] = lce_selftest_float(lce_selftest_in[v][i]);
        }
        for (i = 0u; i < (uint16_t)LCE_CORE_N_STATE; ++i) {
            lce_selftest_x[i] = lce_selftest_float(lce_selftest_state[v][i]);
        }
        a = M4_SYST_CVR;
        lce_core_step(lce_selftest_u, lce_selftest_x, lce_selftest_y, lce_selftest_xn);
        b = M4_SYST_CVR;
        m4_report("LCE_COST v=", (uint32_t)v);
        m4_report(" ticks=", m4_elapsed(a, b));
        m4_write("\n");
    }
    m4_report("LCE_COST_END vectors=", (uint32_t)LCE_CORE_SELFTEST_N_VECTORS);
    m4_write("\n");
    return 0;
}
