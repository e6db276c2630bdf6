/* m4_qemu.ld - memory map of QEMU's mps2-an386 (Cortex-M4F): code in SSRAM1 at 0,
 * data, bss and stack in SSRAM2 at 0x20000000.  QEMU loads every segment at its
 * own address, so data needs no copy at start-up. */
ENTRY(m4_reset)
MEMORY
{
    CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    DATA (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
SECTIONS
{
    .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) } > CODE
    .data : { *(.data*) } > DATA
    .bss (NOLOAD) : { m4_bss_start = .; *(.bss*) *(COMMON) m4_bss_end = .; } > DATA
    m4_stack_top = ORIGIN(DATA) + LENGTH(DATA);
}
