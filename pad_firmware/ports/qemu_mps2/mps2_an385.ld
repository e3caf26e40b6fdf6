/* QEMU mps2-an385 (Cortex-M3 FPGA image; we run ARMv6-M code on it), memory map from QEMU's
 * `info mtree`: SSRAM1 at 0x00000000 (4 MiB, the "flash": code, vectors, .data's load image),
 * SSRAM2/3 at 0x20000000, PSRAM at 0x21000000.
 *
 * The firmware gets 4 KiB of RAM, as on a small Cortex-M0+: the stack at the bottom of it (an
 * overflow runs off the start of the region instead of into .bss; the canary at _sstack shows
 * it), then .data and .bss. The stack is whatever the 4 KiB leave. The plant model and the boot
 * arguments live in SIMRAM, outside the budget: they stand for the physical world. */
MEMORY
{
  FLASH  (rx)  : ORIGIN = 0x00000000, LENGTH = 256K
  RAM    (rwx) : ORIGIN = 0x20000000, LENGTH = 4K
  SIMRAM (rwx) : ORIGIN = 0x21000000, LENGTH = 64K
}

ENTRY(Reset_Handler)

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : {
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  .stack (NOLOAD) : {
    _sstack = .;
    . = . + ((LENGTH(RAM) - SIZEOF(.data) - SIZEOF(.bss)) & ~7);
    _estack = .;
  } > RAM
  .data : {
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > RAM AT > FLASH
  _sidata = LOADADDR(.data);
  .bss (NOLOAD) : {
    _sbss = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > RAM

  /* Boot arguments written by QEMU's generic loader before reset; never zeroed. */
  .sim_args (NOLOAD) : { KEEP(*(.sim_args)) } > SIMRAM
  .sim_bss (NOLOAD) : {
    . = ALIGN(8);
    _ssim_bss = .;
    *(.sim_bss .sim_bss.*)
    . = ALIGN(4);
    _esim_bss = .;
  } > SIMRAM

  ASSERT(_ebss <= ORIGIN(RAM) + LENGTH(RAM), "firmware RAM exceeds 4 KiB")
  ASSERT(_estack - _sstack >= 1024, "less than 1 KiB left for the stack")
  ASSERT(ADDR(.sim_args) == 0x21000000, "sim/padfw.py writes the boot arguments at 0x21000000")
}
