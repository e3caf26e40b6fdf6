/* Vector table, reset and fault handlers of the QEMU mps2-an385 port (ARMv6-M code).
 *
 * Reset_Handler copies .data from its load image, zeroes .bss and the plant's .sim_bss, paints
 * the stack for the high-water mark, turns on unaligned-access trapping (CCR.UNALIGN_TRP: on an
 * ARMv7-M core unaligned LDR/STR would otherwise just work, while a Cortex-M0+ faults on them)
 * and calls main(). Every fault ends in HardFault_Handler, which reports the stacked frame on
 * the diagnostics UART and resets. */
#include <stdint.h>

#include "mps2.h"
#include "qemu_port.h"

void Reset_Handler(void);
void HardFault_Handler(void);
void hardfault_report(const uint32_t *frame, uint32_t exc_return);
static void default_handler(void);

#define N_EXTERNAL_IRQS 32

typedef void (*vector_t)(void);

__attribute__((section(".isr_vector"), used)) static const vector_t g_vectors[16 + N_EXTERNAL_IRQS] = {
    [0] = (vector_t)(uintptr_t)&_estack,
    [1] = Reset_Handler,
    [2] = default_handler,   /* NMI */
    [3] = HardFault_Handler,
    [4] = HardFault_Handler, /* MemManage (ARMv7-M only; ARMv6-M escalates everything to HardFault) */
    [5] = HardFault_Handler, /* BusFault */
    [6] = HardFault_Handler, /* UsageFault: where an unaligned access lands when enabled */
    [11] = default_handler,  /* SVCall */
    [14] = default_handler,  /* PendSV */
    [15] = default_handler,  /* SysTick */
#define IRQ4 qemu_irq_dispatch, qemu_irq_dispatch, qemu_irq_dispatch, qemu_irq_dispatch
    [16] = IRQ4, IRQ4, IRQ4, IRQ4, IRQ4, IRQ4, IRQ4, IRQ4, /* 32 lines: the dispatcher asks the devices */
};

static void default_handler(void) {
    qemu_panic("unexpected exception");
}

void Reset_Handler(void) {
    const uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *p = &_sbss; p < &_ebss;) {
        *p++ = 0;
    }
    for (uint32_t *p = &_ssim_bss; p < &_esim_bss;) {
        *p++ = 0;
    }
    uint32_t sp;
    __asm volatile("mov %0, sp" : "=r"(sp));
    for (uint32_t *p = &_sstack; (uintptr_t)p < sp - 16u;) {
        *p++ = QEMU_STACK_PAINT;
    }
    SCB_CCR |= SCB_CCR_UNALIGN_TRP;
    (void)main();
    qemu_panic("main returned");
}

/* Which stack the faulting code used is in EXC_RETURN bit 2; hand its frame to C. */
__attribute__((naked)) void HardFault_Handler(void) {
    __asm volatile(
        "movs r0, #4\n"
        "mov r1, lr\n"
        "tst r0, r1\n"
        "bne 1f\n"
        "mrs r0, msp\n"
        "b 2f\n"
        "1: mrs r0, psp\n"
        "2: ldr r2, =hardfault_report\n"
        "bx r2\n");
}

/* frame: r0 r1 r2 r3 r12 lr pc xpsr, as the core stacked them. */
void hardfault_report(const uint32_t *frame, uint32_t exc_return) {
    qemu_diag_puts("padfw-qemu: HARD FAULT");
    qemu_diag_hex(" pc", frame[6]);
    qemu_diag_hex(" lr", frame[5]);
    qemu_diag_hex(" xpsr", frame[7]);
    qemu_diag_hex(" exc_return", exc_return);
    qemu_diag_hex(" cfsr", SCB_CFSR); /* UFSR bit 24 (16 + 8): UNALIGNED */
    qemu_diag_hex(" hfsr", SCB_HFSR);
    qemu_diag_hex(" bfar", SCB_BFAR);
    qemu_diag_puts("\n");
    qemu_panic("hard fault");
}
