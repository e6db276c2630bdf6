/*
 * m4_selftest_main.c - lce_core_selftest() on the emulated Cortex-M4F, one line out:
 *
 *   LCE_SELFTEST vectors=N failed=F worst_ulp=U worst_vector=V worst_word=W
 *
 * and QEMU's exit status 0 when no vector failed, 1 otherwise.
 *
 * M4_FPSCR_SET (optional, a number): FPSCR bits ORed in before the self-test, to
 * show that it catches a target that rounds otherwise (RMode, bits 23:22) or
 * flushes subnormals (FZ, bit 24), as the C28x FPU does.
 */
#include <stdint.h>

#include "lce_core_selftest.h"
#include "m4_start.h"

int main(void)
{
    lce_core_selftest_result r;
#ifdef M4_FPSCR_SET
    uint32_t fpscr;
    __asm__ volatile("vmrs %0, fpscr" : "=r"(fpscr));
    fpscr |= (uint32_t)(M4_FPSCR_SET);
    __asm__ volatile("vmsr fpscr, %0" : : "r"(fpscr) : "memory");
#endif
    lce_core_selftest(&r);
    m4_write("LCE_SELFTEST vectors=");
    m4_write_u32(r.vectors);
    m4_write(" failed=");
    m4_write_u32(r.failed);
    m4_write(" worst_ulp=");
    m4_write_u32(r.worst_ulp);
    m4_write(" worst_vector=");
    m4_write_u32(r.worst_vector);
    m4_write(" worst_word=");
    m4_write_u32(r.worst_word);
    m4_write("\n");
    return (r.failed == 0u) ? 0 : 1;
}
