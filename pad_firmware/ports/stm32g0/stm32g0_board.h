/* The STM32G071 board port (NUCLEO-G071RB + four DRV8874 H-bridges): clocks, pins and the
 * peripheral set-up, as functions a host test can run against a fake register file
 * (stm32g0_regs.h, STM32G0_FAKE_REGS). Wiring and parts: pad_firmware/README.md.
 *
 * Pin map (alternate functions from the STM32G071 datasheet DS12232, "Alternate functions"):
 *   TIM1_CH1..CH4  PA8 PA9 PA10 PA11 (AF2)  -> DRV8874 EN/IN1 of channel 0..3 (PWM)
 *   direction      PC0 PC1 PC2 PC3          -> DRV8874 PH/IN2 of channel 0..3
 *   bridge sleep   PC6                      -> nSLEEP of all four DRV8874 (high: awake)
 *   load switch    PC8                      -> gate driver of the 12 V load switch (high: closed)
 *   USART1         PB6 TX, PB7 RX (AF0), PA12 DE (AF1) -> RS-485 transceiver DI, RO, DE + /RE
 *   fault LED      PA5 (the Nucleo's LD4)
 *   ADC            face NTC IN0 PA0, IN1 PA1, IN4 PA4, IN6 PA6
 *                  sink NTC IN7 PA7, IN8 PB0, IN9 PB1, IN10 PB2
 *                  current  IN11 PB10, IN15 PB11, IN16 PB12, IN17 PC4 (INA240A1 outputs)
 *                  supply   IN18 PC5 (12 V through 50k/10k)
 */
#ifndef PADFW_STM32G0_BOARD_H
#define PADFW_STM32G0_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "pad_err.h"
#include "pad_hal.h"

#define STM32G0_SYSCLK_HZ 64000000u /* HSI16 / M 1 x N 8 / R 2; AHB and APB undivided */
#define STM32G0_PLL_N 8u
#define STM32G0_PLL_R 2u
#define STM32G0_FLASH_WS 2u         /* 48 < HCLK <= 64 MHz in voltage range 1 */

/* PWM: 25 kHz (inaudible, inside the DRV8874's PWM range, small LC filter), edge aligned,
 * 2560 steps. The DRV8874 inserts its own dead time between its high- and low-side FETs, so
 * TIM1 adds none (BDTR.DTG = 0); a discrete half-bridge would need it on CHxN instead. */
#define STM32G0_PWM_HZ 25000u
#define STM32G0_PWM_STEPS (STM32G0_SYSCLK_HZ / STM32G0_PWM_HZ)
#define STM32G0_PWM_DEAD_TIME_NS 0u

/* Modbus RTU on RS-485, 8N1: what the pad service speaks (pad_service/modbus.py); the Modbus
 * serial line spec would ask for 8E1 or 8N2. The service's baud is pad.toml's
 * firmware.baudrate, which must say 19200 for this board. */
#define STM32G0_BAUD 19200u
#define STM32G0_DE_ASSERT_US 10u   /* DE before the start bit: >> the transceiver's enable time */
#define STM32G0_DE_DEASSERT_US 10u /* DE held after the stop bit */

/* Hardware watchdog: fed after every control tick (100 ms); 2.5 missed ticks reset. */
#define STM32G0_IWDG_TIMEOUT_MS 256u

/* ADC: every input converted in a loop into a DMA buffer, 16x oversampled to 12 bits. */
#define STM32G0_ADC_INPUTS 13u

pad_err_t stm32g0_clock_init(void);
void stm32g0_gpio_init(void);
void stm32g0_systick_init(void);    /* 1 ms interrupt: clock_ms */
void stm32g0_bus_timer_init(void);  /* TIM2 32-bit at 1 MHz, free running: bus_clock_us */

void stm32g0_pwm_init(void);
/* duty_permille in [-1000, 1000]: |duty| on EN, the sign on PH. Returns 0 or PAD_ERR_INVALID_ARG. */
int32_t stm32g0_pwm_write(uint8_t ch, int16_t duty_permille);
void stm32g0_bridges_enable(bool on); /* nSLEEP and the load switch */

/* buf: STM32G0_ADC_INPUTS words the DMA keeps current. */
pad_err_t stm32g0_adc_init(volatile uint16_t *buf);
/* ADC channel of one input, and its index in the DMA buffer (conversion order). */
uint8_t stm32g0_adc_channel(uint8_t ch, pad_adc_input_t input);
uint8_t stm32g0_adc_slot(uint8_t ch, pad_adc_input_t input);

/* USART1 8N1 at baud with RS-485 DE and the receiver timeout at t3.5; RX interrupt. */
void stm32g0_usart_init(uint32_t baud);
uint32_t stm32g0_usart_rto_bits(uint32_t baud);
uint32_t stm32g0_usart_de_samples(uint32_t us, uint32_t baud);
/* Send len bytes from buf by DMA; buf must stay untouched until stm32g0_usart_busy() is false.
 * Returns len, or PAD_ERR_HAL while the previous transfer runs. */
int32_t stm32g0_usart_send(const uint8_t *buf, uint16_t len);
bool stm32g0_usart_busy(void);

/* Start the IWDG with the shortest prescaler that reaches timeout_ms. */
pad_err_t stm32g0_iwdg_init(uint32_t timeout_ms);
void stm32g0_iwdg_feed(void);
uint32_t stm32g0_iwdg_period_us(uint32_t pr, uint32_t rlr);

void stm32g0_led_set(bool on);
/* REGMAP_RESET_REASON_* from RCC_CSR; clears the flags. */
uint16_t stm32g0_reset_reason(void);

#endif
