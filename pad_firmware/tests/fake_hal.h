/* A scriptable HAL for unit tests and the fuzzer: fixed ADC counts per input, recorded
 * outputs, a captured UART transmit buffer, clocks set by the test. Header-only. */
#ifndef PADFW_TEST_FAKE_HAL_H
#define PADFW_TEST_FAKE_HAL_H

#include <string.h>

#include "crc16.h"
#include "pad.h"

typedef struct fake_hal {
    int32_t adc[PAD_CHANNELS][3];
    int32_t supply_counts;
    int32_t fan_rpm[PAD_CHANNELS];
    int16_t duty[PAD_CHANNELS];
    bool load_switch;
    uint32_t now_ms;
    uint32_t now_us;
    uint8_t tx[1024];
    size_t tx_len;
    int32_t fail_pwm; /* 1: pwm_set fails */
    uint32_t replies;
    bool bad_reply;   /* a write that is not one well-formed ADU (length, CRC) */
} fake_hal_t;

static int32_t fake_pwm_set(void *arg, uint8_t ch, int16_t duty) {
    fake_hal_t *f = arg;
    if (f->fail_pwm) {
        return PAD_ERR_HAL;
    }
    f->duty[ch] = duty;
    return 0;
}
static int32_t fake_load_switch_set(void *arg, bool closed) {
    ((fake_hal_t *)arg)->load_switch = closed;
    return 0;
}
static int32_t fake_adc_read(void *arg, uint8_t ch, pad_adc_input_t input) {
    fake_hal_t *f = arg;
    if (input == PAD_ADC_SUPPLY) {
        return f->supply_counts;
    }
    return f->adc[ch][input];
}
static int32_t fake_fan_read_rpm(void *arg, uint8_t ch) {
    return ((fake_hal_t *)arg)->fan_rpm[ch];
}
static int32_t fake_uart_read(void *arg, uint8_t *buf, uint16_t len) {
    (void)arg;
    (void)buf;
    (void)len;
    return 0;
}
static int32_t fake_uart_write(void *arg, const uint8_t *buf, uint16_t len) {
    fake_hal_t *f = arg;
    f->replies++;
    if (len < 5u || len > 256u) {
        f->bad_reply = true;
    } else {
        const uint16_t crc = crc16_modbus(buf, len - 2u);
        if (buf[len - 2u] != (uint8_t)(crc & 0xFFu) || buf[len - 1u] != (uint8_t)(crc >> 8)) {
            f->bad_reply = true;
        }
    }
    if (f->tx_len + len <= sizeof f->tx) {
        memcpy(f->tx + f->tx_len, buf, len);
        f->tx_len += len;
    }
    return len;
}
static uint32_t fake_clock_ms(void *arg) {
    return ((fake_hal_t *)arg)->now_ms;
}
static uint32_t fake_bus_clock_us(void *arg) {
    return ((fake_hal_t *)arg)->now_us;
}

/* 25 degC on every NTC (2048 counts), no current, 12.0 V supply, fans spinning. */
static void fake_hal_init(fake_hal_t *f, pad_hal_t *hal) {
    memset(f, 0, sizeof *f);
    for (int i = 0; i < (int)PAD_CHANNELS; i++) {
        f->adc[i][PAD_ADC_FACE] = 2048;
        f->adc[i][PAD_ADC_SINK] = 2048;
        f->adc[i][PAD_ADC_CURRENT] = 0;
        f->fan_rpm[i] = 5000;
    }
    f->supply_counts = 2482; /* x 4.835 mV = 12.0 V */
    memset(hal, 0, sizeof *hal);
    hal->pwm_set = fake_pwm_set;
    hal->load_switch_set = fake_load_switch_set;
    hal->adc_read = fake_adc_read;
    hal->fan_read_rpm = fake_fan_read_rpm;
    hal->uart_read = fake_uart_read;
    hal->uart_write = fake_uart_write;
    hal->clock_ms = fake_clock_ms;
    hal->bus_clock_us = fake_bus_clock_us;
    hal->arg = f;
}

#endif
