#include "host_hal.h"

#include <errno.h>
#include <time.h>
#include <unistd.h>

static uint64_t mono_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

static int32_t hal_pwm_set(void *arg, uint8_t ch, int16_t duty_permille) {
    host_t *h = arg;
    if (h->hal_fail_ch >= 0 && ch == (uint8_t)h->hal_fail_ch) {
        return PAD_ERR_HAL;
    }
    plant_pwm_set(&h->plant, ch, duty_permille);
    return 0;
}

static int32_t hal_load_switch_set(void *arg, bool closed) {
    host_t *h = arg;
    h->plant.load_switch_closed = closed;
    return 0;
}

static int32_t hal_adc_read(void *arg, uint8_t ch, pad_adc_input_t input) {
    host_t *h = arg;
    return plant_adc_read(&h->plant, ch, input);
}

static int32_t hal_fan_read_rpm(void *arg, uint8_t ch) {
    host_t *h = arg;
    return plant_fan_rpm(&h->plant, ch);
}

static int32_t hal_uart_read(void *arg, uint8_t *buf, uint16_t len) {
    host_t *h = arg;
    if (h->uart_fd < 0) {
        return 0;
    }
    const ssize_t n = read(h->uart_fd, buf, len);
    if (n < 0) {
        return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR || errno == EIO) ? 0 : PAD_ERR_HAL;
    }
    h->rx_since_tx += (uint32_t)n;
    return (int32_t)n;
}

static int32_t hal_uart_write(void *arg, const uint8_t *buf, uint16_t len) {
    host_t *h = arg;
    if (h->uart_fd < 0) {
        return len;
    }
    if (h->emulate_line && h->baud > 0u) {
        /* A pty moves bytes instantly; a UART needs 10 bit times per byte (8N1) for the
         * request we just took in and for this reply. */
        const uint64_t ns = (uint64_t)(h->rx_since_tx + len) * 10ull * 1000000000ull / h->baud;
        struct timespec ts = {(time_t)(ns / 1000000000ull), (long)(ns % 1000000000ull)};
        while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
        }
    }
    h->rx_since_tx = 0;
    size_t done = 0;
    int spins = 0;
    while (done < len && spins < 1000) {
        const ssize_t n = write(h->uart_fd, buf + done, len - done);
        if (n > 0) {
            done += (size_t)n;
        } else if (n < 0 && errno != EAGAIN && errno != EINTR) {
            return PAD_ERR_HAL;
        } else {
            spins++;
            struct timespec ts = {0, 100000};
            nanosleep(&ts, NULL);
        }
    }
    return (int32_t)done;
}

static uint32_t hal_clock_ms(void *arg) {
    host_t *h = arg;
    return (uint32_t)(uint64_t)(h->plant.time_s * 1000.0 + 0.5);
}

static uint32_t hal_bus_clock_us(void *arg) {
    host_t *h = arg;
    if (h->realtime_bus) {
        return (uint32_t)((mono_ns() - h->bus_t0_ns) / 1000ull);
    }
    return (uint32_t)(uint64_t)(h->plant.time_s * 1e6 + 0.5);
}

static uint16_t hal_reset_reason(void *arg) {
    (void)arg;
    return REGMAP_RESET_REASON_POWER_ON;
}

static pad_err_t hal_ext_read(void *arg, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out) {
    const host_t *h = arg;
    return sim_regs_read(&h->world, table, addr, count, out);
}

static pad_err_t hal_ext_write(void *arg, uint16_t addr, uint16_t count, const uint16_t *values) {
    const host_t *h = arg;
    return sim_regs_write(&h->world, addr, count, values);
}

pad_err_t host_init(host_t *h, float ambient_c, uint32_t seed, int uart_fd, bool realtime_bus) {
    plant_init(&h->plant, ambient_c, seed);
    h->uart_fd = uart_fd;
    h->realtime_bus = realtime_bus;
    h->time_scale = 1.0;
    h->baud = 115200;
    h->emulate_line = false;
    h->rx_since_tx = 0;
    h->bus_t0_ns = mono_ns();
    h->hal_fail_ch = -1;
    h->hal.pwm_set = hal_pwm_set;
    h->hal.load_switch_set = hal_load_switch_set;
    h->hal.adc_read = hal_adc_read;
    h->hal.fan_read_rpm = hal_fan_read_rpm;
    h->hal.uart_read = hal_uart_read;
    h->hal.uart_write = hal_uart_write;
    h->hal.clock_ms = hal_clock_ms;
    h->hal.bus_clock_us = hal_bus_clock_us;
    h->hal.reset_reason = hal_reset_reason;
    h->world.plant = &h->plant;
    h->world.time_scale = &h->time_scale;
    h->world.stats = NULL;
    h->hal.ext_read = hal_ext_read;
    h->hal.ext_write = hal_ext_write;
    h->hal.arg = h;
    pad_cfg_t cfg;
    pad_cfg_default(&cfg);
    return pad_init(&h->pad, &h->hal, &cfg);
}

void host_advance(host_t *h, double dt_s) {
    const double end = h->plant.time_s + dt_s;
    while (h->plant.time_s + HOST_PLANT_STEP_S * 0.5 < end) {
        plant_step(&h->plant, (float)HOST_PLANT_STEP_S);
        pad_poll_control(&h->pad);
    }
}
