/*
 * main_f28335.c - the controller's start-up on the TMS320F28335 (an example to adapt: the
 * board's own clocks, watchdog and pins come first).  Built with C2000Ware's device support
 * (DSP2833x_SysCtrl.c, DSP2833x_PieCtrl.c, DSP2833x_PieVect.c, DSP2833x_ECan.c,
 * DSP2833x_Sci.c, DSP2833x_DefaultIsr.c, DSP2833x_CodeStartBranch.asm, ...); README.md.
 */
#include "DSP28x_Project.h"
#include "fw_app.h"
#include "fw_port_f28335.h"
#include "lce_core_selftest.h"

/* what start-up found, for the debugger's watch window */
volatile lce_core_selftest_result fw_start_selftest;
volatile uint16_t fw_start_config_problems;

int main(void)
{
    fw_config_t cfg;
    lce_core_selftest_result r;
    InitSysCtrl();      /* PLL to 150 MHz, watchdog, peripheral clocks */
#if defined(__TMS320C28XX_FPU32__)
    /* round to nearest: the FPU rounds toward zero after reset, and the host's bits (and the
     * self-test's vectors) are those of round-to-nearest (firmware/README.md) */
    __asm(" SETFLG RNDF32=1");
#endif
    DINT;
    InitPieCtrl();
    IER = 0x0000u;
    IFR = 0x0000u;
    InitPieVectTable();
    /* the generated core must give the host's bits on this part before it drives anything */
    lce_core_selftest(&r);
    fw_start_selftest = r;
    fw_app_default_config(&cfg);
    fw_start_config_problems = fw_app_init(&cfg);
    if (r.failed != 0u || fw_start_config_problems != FW_CFG_OK) {
        for (;;) {
        }   /* stop here: no command is sent (fw_start_* say why) */
    }
    fw_port_init();
    EINT;
    ERTM;
    for (;;) {
    }   /* everything runs in the interrupts (fw_port_f28335.h) */
}
