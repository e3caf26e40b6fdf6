/* The QEMU mps2-an385 board port: what startup.c and qemu_port.c share. */
#ifndef PADFW_QEMU_PORT_H
#define PADFW_QEMU_PORT_H

#include <stdint.h>

/* Linker symbols (mps2_an385.ld). */
extern uint32_t _sstack, _estack, _sdata, _edata, _sidata, _sbss, _ebss, _ssim_bss, _esim_bss;

/* Written into every word of the stack at reset; the high-water mark is the lowest word that
 * no longer holds it. */
#define QEMU_STACK_PAINT 0xC0FFEE5Au

int main(void);
void qemu_irq_dispatch(void);

/* Diagnostics on UART1 (QEMU's second -serial), never on the Modbus UART. Blocking.
 * In qemu_diag.c, with qemu_panic, for every image of the port. */
void qemu_diag_puts(const char *s);
void qemu_diag_hex(const char *label, uint32_t v);

/* Report, then ask for a system reset (QEMU -no-reboot turns that into an exit). */
void qemu_panic(const char *what);

#endif
