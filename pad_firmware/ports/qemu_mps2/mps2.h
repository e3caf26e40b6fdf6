/* The few registers of QEMU's mps2-an385 machine the port touches.
 *
 * CMSDK APB UART and timer: ARM Cortex-M System Design Kit Technical Reference Manual
 * (DDI 0479), sections 4.3 (timer) and 4.5 (UART); QEMU models them in hw/char/cmsdk-apb-uart.c
 * and hw/timer/cmsdk-apb-timer.c (a UART with BAUDDIV < 16 neither sends nor receives). Both are
 * clocked from the 25 MHz SYSCLK of the AN385 image. System control block: ARMv6-M / ARMv7-M
 * Architecture Reference Manuals, B3.2 (CCR, AIRCR, CFSR, HFSR). */
#ifndef PADFW_QEMU_MPS2_H
#define PADFW_QEMU_MPS2_H

#include <stdint.h>

#define MPS2_SYSCLK_HZ 25000000u

typedef struct cmsdk_uart {
    volatile uint32_t data;
    volatile uint32_t state;     /* bit 0 TX full, bit 1 RX full, bits 2/3 TX/RX overrun */
    volatile uint32_t ctrl;      /* bit 0 TX en, 1 RX en, 2 TX int en, 3 RX int en */
    volatile uint32_t intstatus; /* write 1 to clear (INTCLEAR) */
    volatile uint32_t bauddiv;
} cmsdk_uart_t;

#define CMSDK_UART_STATE_TXFULL (1u << 0)
#define CMSDK_UART_STATE_RXFULL (1u << 1)
#define CMSDK_UART_CTRL_TXEN (1u << 0)
#define CMSDK_UART_CTRL_RXEN (1u << 1)
#define CMSDK_UART_CTRL_RXIE (1u << 3)
#define CMSDK_UART_INT_RX (1u << 1)

typedef struct cmsdk_timer {
    volatile uint32_t ctrl;      /* bit 0 enable, bit 3 interrupt enable */
    volatile uint32_t value;     /* counts down at SYSCLK, reloads from RELOAD after 0 */
    volatile uint32_t reload;
    volatile uint32_t intstatus; /* write 1 to clear */
} cmsdk_timer_t;

#define CMSDK_TIMER_CTRL_EN (1u << 0)
#define CMSDK_TIMER_CTRL_IE (1u << 3)

#define MPS2_TIMER0 ((cmsdk_timer_t *)0x40000000u)
#define MPS2_TIMER1 ((cmsdk_timer_t *)0x40001000u)
#define MPS2_UART0 ((cmsdk_uart_t *)0x40004000u) /* Modbus RTU: QEMU's first -serial */
#define MPS2_UART1 ((cmsdk_uart_t *)0x40005000u) /* diagnostics: QEMU's second -serial */

/* External interrupt lines of the AN385 image as QEMU wires them (hw/arm/mps2.c). */
#define MPS2_IRQ_UART0_RX 0u
#define MPS2_IRQ_TIMER0 8u

#define SCB_VTOR (*(volatile uint32_t *)0xE000ED08u)
#define SCB_AIRCR (*(volatile uint32_t *)0xE000ED0Cu)
#define SCB_CCR (*(volatile uint32_t *)0xE000ED14u)
#define SCB_CFSR (*(volatile uint32_t *)0xE000ED28u) /* ARMv7-M only: QEMU's M3 has it */
#define SCB_HFSR (*(volatile uint32_t *)0xE000ED2Cu)
#define SCB_BFAR (*(volatile uint32_t *)0xE000ED38u)
#define NVIC_ISER0 (*(volatile uint32_t *)0xE000E100u)

#define SCB_CCR_UNALIGN_TRP (1u << 3)
#define SCB_AIRCR_SYSRESETREQ (0x05FA0000u | (1u << 2))

#endif
