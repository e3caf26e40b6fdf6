/* Vector table and reset handler of the STM32G071 port (RM0444 vector table: 16 system
 * exceptions and 32 interrupt lines; USART1 is line 27). Reset_Handler copies .data, zeroes
 * .bss and calls main(); any unexpected exception stops the bridges and waits for the IWDG. */
#include <stdint.h>

extern uint32_t _estack, _sdata, _edata, _sidata, _sbss, _ebss;

int main(void);
void Reset_Handler(void);
void SysTick_Handler(void);
void USART1_IRQHandler(void);
static void default_handler(void);

#define N_EXTERNAL_IRQS 32
#define IRQ_USART1 27

typedef void (*vector_t)(void);

__attribute__((section(".isr_vector"), used)) static const vector_t g_vectors[16 + N_EXTERNAL_IRQS] = {
    [0] = (vector_t)(uintptr_t)&_estack,
    [1] = Reset_Handler,
    [2] = default_handler, /* NMI */
    [3] = default_handler, /* HardFault: everything on ARMv6-M, including unaligned access */
    [11] = default_handler, /* SVCall */
    [14] = default_handler, /* PendSV */
    [15] = SysTick_Handler,
    [16 + IRQ_USART1] = USART1_IRQHandler,
};

/* Bridges asleep and the load switch open (PC6, PC8 low through GPIOC_BSRR), fault LED on
 * (PA5), then wait for the watchdog. Register addresses as in stm32g0_regs.h. */
static void default_handler(void) {
    *(volatile uint32_t *)0x50000818u = (1u << (6 + 16)) | (1u << (8 + 16));
    *(volatile uint32_t *)0x50000018u = 1u << 5;
    for (;;) {
    }
}

void Reset_Handler(void) {
    const uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *p = &_sbss; p < &_ebss;) {
        *p++ = 0;
    }
    (void)main();
    default_handler();
}
