/* padfw-qemu-unaligned.elf: proves that this port traps a misaligned access as a Cortex-M0+
 * does (tests/pad_firmware/test_qemu_alignment.py). Same startup.c and linker script as
 * padfw-qemu.elf, so CCR.UNALIGN_TRP is set by the same Reset_Handler; main() does one 32-bit
 * load from an odd RAM address. The expected end is startup.c's HARD FAULT report on UART1
 * (CFSR bit 24, UNALIGNED; pc inside main) and a reset, which QEMU's -no-reboot turns into an
 * exit. "NO FAULT" on UART1 means the load went through. */
#include <stdint.h>

#include "mps2.h"
#include "qemu_port.h"

#define BAUD 115200u

static uint32_t g_words[2] = {0x33221100u, 0x77665544u};
/* volatile, so the compiler cannot see the address is odd and split the load into bytes */
static volatile uintptr_t g_odd_addr;

/* No interrupt is enabled here; the vector table still names the dispatcher. */
void qemu_irq_dispatch(void) {
    qemu_panic("unexpected interrupt");
}

int main(void) {
    MPS2_UART1->bauddiv = MPS2_SYSCLK_HZ / BAUD;
    MPS2_UART1->ctrl = CMSDK_UART_CTRL_TXEN;
    qemu_diag_puts("padfw-qemu-unaligned: loading a word from an odd address\n");
    g_odd_addr = (uintptr_t)&g_words[0] + 1u;
    const uint32_t v = *(const volatile uint32_t *)g_odd_addr; /* faults here */
    qemu_diag_hex("NO FAULT: loaded", v);
    qemu_diag_puts("\n");
    return 0;
}
