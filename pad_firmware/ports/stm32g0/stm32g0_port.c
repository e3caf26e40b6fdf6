/* padfw-stm32g0: the pad firmware on a NUCLEO-G071RB (STM32G071RB, Cortex-M0+ at 64 MHz).
 *
 * Clocks. SysTick interrupts every 1 ms and counts clock_ms; TIM2 runs free at 1 MHz and is
 * the bus clock (bus_clock_us), 32 bits wide so it wraps as the HAL contract says.
 *
 * UART. USART1 at 19200 8N1 on an RS-485 transceiver whose DE the USART drives itself
 * (DEM). The RX interrupt takes each byte with its TIM2 arrival time into a ring; the main
 * loop hands them to the core's RTU framer, which measures t1.5 and t3.5 between arrivals.
 * The receiver timeout (RTOR = t3.5 in bit times) interrupts when the line has been silent
 * for t3.5, so the main loop wakes from WFI exactly when a frame may end instead of at the
 * next SysTick. Replies leave by DMA from a buffer of our own (uart_write copies).
 *
 * Sensing. The ADC converts all 13 inputs in a loop, 16x oversampled, into a DMA buffer;
 * adc_read picks the latest value. The INA240A1 current amplifiers sit at mid-supply with
 * zero current (they measure both directions); the zero of each is measured at boot with
 * the bridges asleep and adc_read returns the magnitude, as the HAL asks.
 *
 * Safety. The IWDG (256 ms) is fed after each control tick, so a core stuck anywhere,
 * including in the UART path, resets the board. The fault LED shows any latched fault. */
#include <stdbool.h>
#include <stddef.h>

#include "pad.h"
#include "stm32g0_board.h"
#include "stm32g0_regs.h"

#define RX_RING 64u /* power of two; > one request of 8 bytes several times over */
#define ZERO_SETTLE_MS 20u
#define ADC_MID 2048u
#define ADC_ZERO_TOLERANCE 200u

static pad_t g_pad;
static volatile uint16_t g_adc[STM32G0_ADC_INPUTS];
static uint16_t g_current_zero[PAD_CHANNELS];
static uint8_t g_tx[MB_RTU_ADU_MAX];
static uint8_t g_rx_byte[RX_RING];
static uint32_t g_rx_us[RX_RING];
static volatile uint8_t g_rx_head; /* written by the ISR */
static uint8_t g_rx_tail;          /* written by the main loop */
static volatile uint32_t g_ms;
static uint16_t g_reset_reason;

void SysTick_Handler(void);
void USART1_IRQHandler(void);

void SysTick_Handler(void) {
    g_ms++;
}

void USART1_IRQHandler(void) {
    usart_regs_t *u = USART1;
    const uint32_t isr = u->isr;
    if (isr & (USART_ISR_PE | USART_ISR_FE | USART_ISR_NE | USART_ISR_ORE)) {
        u->icr = USART_ICR_ERRORS; /* the frame's CRC will fail; the framer counts it */
    }
    if (isr & USART_ISR_RXNE) {
        const uint8_t b = (uint8_t)u->rdr;
        const uint8_t head = g_rx_head;
        if ((uint8_t)(head - g_rx_tail) < RX_RING) {
            g_rx_us[head & (RX_RING - 1u)] = TIM2->cnt;
            g_rx_byte[head & (RX_RING - 1u)] = b;
            g_rx_head = (uint8_t)(head + 1u);
        }
    }
    if (isr & USART_ISR_RTOF) {
        u->icr = USART_ICR_RTOCF; /* only a wake-up: the framer decides from the time stamps */
    }
}

/* ---- HAL ------------------------------------------------------------------------------- */
static int32_t hal_pwm_set(void *arg, uint8_t ch, int16_t duty_permille) {
    (void)arg;
    return stm32g0_pwm_write(ch, duty_permille);
}

static int32_t hal_load_switch_set(void *arg, bool closed) {
    (void)arg;
    stm32g0_bridges_enable(closed);
    return 0;
}

static int32_t hal_adc_read(void *arg, uint8_t ch, pad_adc_input_t input) {
    (void)arg;
    if (ch >= PAD_CHANNELS) {
        return PAD_ERR_INVALID_ARG;
    }
    const int32_t raw = g_adc[stm32g0_adc_slot(ch, input)];
    if (input != PAD_ADC_CURRENT) {
        return raw;
    }
    const int32_t d = raw - (int32_t)g_current_zero[ch];
    return d < 0 ? -d : d;
}

static int32_t hal_uart_read(void *arg, uint8_t *buf, uint16_t len) {
    (void)arg;
    (void)buf;
    (void)len;
    return 0; /* bytes reach the framer with their arrival times (bus_service) */
}

static int32_t hal_uart_write(void *arg, const uint8_t *buf, uint16_t len) {
    (void)arg;
    if (len > sizeof g_tx || stm32g0_usart_busy()) {
        return PAD_ERR_HAL;
    }
    for (uint16_t i = 0; i < len; i++) {
        g_tx[i] = buf[i];
    }
    return stm32g0_usart_send(g_tx, len);
}

static uint32_t hal_clock_ms(void *arg) {
    (void)arg;
    return g_ms;
}

static uint32_t hal_bus_clock_us(void *arg) {
    (void)arg;
    return TIM2->cnt;
}

static uint16_t hal_reset_reason(void *arg) {
    (void)arg;
    return g_reset_reason;
}

static const pad_hal_t g_hal = {
    hal_pwm_set,  hal_load_switch_set, hal_adc_read,     NULL, hal_uart_read, hal_uart_write,
    hal_clock_ms, hal_bus_clock_us,    hal_reset_reason, NULL, NULL,          NULL,
};

/* ---- main loop ------------------------------------------------------------------------- */
static void bus_service(void) {
    while (g_rx_tail != g_rx_head) {
        const uint8_t i = g_rx_tail & (RX_RING - 1u);
        mb_server_rx(&g_pad.mb, &g_rx_byte[i], 1u, g_rx_us[i]);
        g_rx_tail = (uint8_t)(g_rx_tail + 1u);
    }
    mb_server_poll(&g_pad.mb, TIM2->cnt);
}

/* With the bridges asleep no current flows: what the amplifiers read now is their zero. */
static void current_zero_measure(void) {
    const uint32_t t0 = g_ms;
    while (g_ms - t0 < ZERO_SETTLE_MS) {
        __asm volatile("wfi");
    }
    for (uint8_t ch = 0; ch < PAD_CHANNELS; ch++) {
        const uint16_t z = g_adc[stm32g0_adc_slot(ch, PAD_ADC_CURRENT)];
        const bool plausible = z > ADC_MID - ADC_ZERO_TOLERANCE && z < ADC_MID + ADC_ZERO_TOLERANCE;
        g_current_zero[ch] = plausible ? z : (uint16_t)ADC_MID;
    }
}

static void halt(void) {
    stm32g0_bridges_enable(false);
    stm32g0_led_set(true);
    for (;;) {
        __asm volatile("wfi"); /* the IWDG, if running, resets us */
    }
}

int main(void) {
    g_reset_reason = stm32g0_reset_reason();
    if (stm32g0_clock_init() != PAD_OK) {
        halt();
    }
    stm32g0_gpio_init();
    stm32g0_systick_init();
    stm32g0_bus_timer_init();
    stm32g0_pwm_init();
    if (stm32g0_adc_init(g_adc) != PAD_OK) {
        halt();
    }
    current_zero_measure();

    pad_cfg_t cfg;
    pad_cfg_default(&cfg);
    cfg.baud = STM32G0_BAUD; /* the framer's t1.5 / t3.5 follow the line rate */
    if (pad_init(&g_pad, &g_hal, &cfg) != PAD_OK) {
        halt();
    }
    stm32g0_usart_init(STM32G0_BAUD);
    if (stm32g0_iwdg_init(STM32G0_IWDG_TIMEOUT_MS) != PAD_OK) {
        halt();
    }

    for (;;) {
        bus_service();
        const uint32_t ticks = g_pad.ticks;
        pad_poll_control(&g_pad);
        if (g_pad.ticks != ticks) {
            stm32g0_iwdg_feed();
            stm32g0_led_set(pad_faults_all(&g_pad) != 0u);
        }
        if (g_rx_tail == g_rx_head) {
            __asm volatile("wfi"); /* SysTick, a received byte or the receiver timeout */
        }
    }
}
