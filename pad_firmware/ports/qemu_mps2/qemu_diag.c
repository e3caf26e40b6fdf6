/* Diagnostics on UART1 and the panic that ends in a reset: what startup.c's fault handlers need,
 * shared by every image of the port (padfw-qemu.elf and the fault tests, unaligned_probe.c).
 * The image's main() sets UART1 up (BAUDDIV, TXEN) before anything is printed. */
#include "mps2.h"
#include "qemu_port.h"

static void diag_putc(uint8_t c) {
    while (MPS2_UART1->state & CMSDK_UART_STATE_TXFULL) {
    }
    MPS2_UART1->data = c;
}

void qemu_diag_puts(const char *s) {
    while (*s != '\0') {
        diag_putc((uint8_t)*s++);
    }
}

void qemu_diag_hex(const char *label, uint32_t v) {
    char buf[12] = {'=', '0', 'x'};
    for (int i = 0; i < 8; i++) {
        buf[3 + i] = "0123456789abcdef"[(v >> (28 - 4 * i)) & 0xFu];
    }
    buf[11] = '\0';
    qemu_diag_puts(label);
    qemu_diag_puts(buf);
}

void qemu_panic(const char *what) {
    qemu_diag_puts("padfw-qemu: ");
    qemu_diag_puts(what);
    qemu_diag_puts(", resetting\n");
    SCB_AIRCR = SCB_AIRCR_SYSRESETREQ;
    for (;;) {
    }
}
