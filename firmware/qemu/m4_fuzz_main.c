/*
 * m4_fuzz_main.c - the parser fuzz (firmware/host/fw_fuzz.c) on the emulated Cortex-M4F:
 *
 *   LCE_FUZZ c0 c1 ... c12     (the counters of fw_fuzz_run, in its order)
 *
 * The streams come from the seed alone, so the counters must be the host's.
 * M4_FUZZ_STREAMS and M4_FUZZ_SEED are given on the command line.
 * Exit status 0 when the fuzz found no violation, 1 otherwise.
 */
#include <stdint.h>

#include "fw_host.h"
#include "m4_start.h"

#ifndef M4_FUZZ_STREAMS
#define M4_FUZZ_STREAMS 1000uL
#endif
#ifndef M4_FUZZ_SEED
#define M4_FUZZ_SEED 1uL
#endif

int main(void)
{
    static uint32_t counts[13];
    uint32_t bad = fw_fuzz_run((uint32_t)(M4_FUZZ_SEED), (uint32_t)(M4_FUZZ_STREAMS), counts);
    uint16_t k;
    m4_write("LCE_FUZZ");
    for (k = 0u; k < 13u; ++k) {
        m4_write(" ");
        m4_write_u32(counts[k]);
    }
    m4_write("\n");
    return (bad == 0uL) ? 0 : 1;
}
