/* Cross-build stub: links the core with a do-nothing HAL so arm-none-eabi-size reports the
 * flash and RAM a board port would carry (core, libgcc soft-float, libm). Not a board port. */
#include "pad.h"

static int32_t stub_pwm(void *arg, uint8_t ch, int16_t duty) {
    (void)arg; (void)ch; (void)duty;
    return 0;
}
static int32_t stub_switch(void *arg, bool closed) {
    (void)arg; (void)closed;
    return 0;
}
static int32_t stub_adc(void *arg, uint8_t ch, pad_adc_input_t input) {
    (void)arg; (void)ch;
    return input == PAD_ADC_SUPPLY ? 2482 : 2048;
}
static int32_t stub_read(void *arg, uint8_t *buf, uint16_t len) {
    (void)arg; (void)buf; (void)len;
    return 0;
}
static int32_t stub_write(void *arg, const uint8_t *buf, uint16_t len) {
    (void)arg; (void)buf;
    return len;
}
static volatile uint32_t g_ticks;
static uint32_t stub_ms(void *arg) {
    (void)arg;
    return g_ticks;
}
static uint32_t stub_us(void *arg) {
    (void)arg;
    return g_ticks * 1000u;
}

static const pad_hal_t g_hal = {stub_pwm, stub_switch, stub_adc, NULL, stub_read, stub_write,
                                stub_ms, stub_us, NULL, NULL, NULL, NULL};
static pad_t g_pad;

int main(void) {
    pad_cfg_t cfg;
    pad_cfg_default(&cfg);
    if (pad_init(&g_pad, &g_hal, &cfg) != PAD_OK) {
        return 1;
    }
    for (;;) {
        pad_poll(&g_pad);
        g_ticks++;
    }
}
