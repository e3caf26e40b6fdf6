/* The hardware, as the core sees it: one struct of function pointers plus an opaque argument.
 *
 * A port (ports/host/, a future MCU board) fills this struct; the core never includes a
 * platform header. Every function gets `arg` as its first parameter. Contracts:
 *
 *   pwm_set          set channel ch (0..3) to duty_permille in [-1000, 1000]; > 0 drives current
 *                    that heats the marker face, < 0 cools it, 0 turns the half-bridges off.
 *                    The bridge output is LC-filtered: module voltage = duty x supply.
 *                    Returns 0, or a negative pad_err_t.
 *   load_switch_set  open (false) or close (true) the main load switch feeding all H-bridges.
 *                    Opening it is the last line of defence (a stuck bridge). Returns 0 / < 0.
 *   adc_read         raw counts of one converter input: PAD_ADC_FACE / PAD_ADC_SINK (thermistor
 *                    dividers), PAD_ADC_CURRENT (module current magnitude, shunt amplifier) of
 *                    channel ch, or PAD_ADC_SUPPLY (ch ignored). Returns 0..full scale, or a
 *                    negative pad_err_t.
 *   fan_read_rpm     heat-sink fan tachometer of channel ch, rpm; < 0 on error. May be NULL (no
 *                    fan monitoring).
 *   uart_read        copy up to len received bytes into buf without blocking. Returns the count
 *                    (0: nothing pending) or a negative pad_err_t. A short read is normal.
 *   uart_write       queue len bytes for transmission. Returns len, or anything else on error
 *                    (the reply is then lost; the master times out and retries).
 *   clock_ms         firmware time in milliseconds, monotonic, wrapping at 2^32. Drives the
 *                    control tick and uptime. (padfw-sim: simulated time.)
 *   bus_clock_us     bus time in microseconds, monotonic, wrapping. Drives RTU frame timing and
 *                    the heartbeat watchdog, both of which face a real-time master.
 *                    (On an MCU the same timer as clock_ms; on padfw-sim real time.)
 *   reset_reason     cause of the last reset (REGMAP_RESET_REASON_*).
 *   ext_read/write   optional (NULL): registers outside the core's map, e.g. padfw-sim's
 *                    simulation blocks. Same contract as mb_regs_ops_t: PAD_ERR_MB_ILLEGAL_ADDRESS
 *                    for addresses they do not own, all-or-nothing writes.
 */
#ifndef PADFW_PAD_HAL_H
#define PADFW_PAD_HAL_H

#include <stdbool.h>
#include <stdint.h>

#include "mb_server.h"
#include "pad_err.h"

typedef enum pad_adc_input {
    PAD_ADC_FACE = 0,
    PAD_ADC_SINK = 1,
    PAD_ADC_CURRENT = 2,
    PAD_ADC_SUPPLY = 3,
} pad_adc_input_t;

typedef struct pad_hal {
    int32_t (*pwm_set)(void *arg, uint8_t ch, int16_t duty_permille);
    int32_t (*load_switch_set)(void *arg, bool closed);
    int32_t (*adc_read)(void *arg, uint8_t ch, pad_adc_input_t input);
    int32_t (*fan_read_rpm)(void *arg, uint8_t ch);
    int32_t (*uart_read)(void *arg, uint8_t *buf, uint16_t len);
    int32_t (*uart_write)(void *arg, const uint8_t *buf, uint16_t len);
    uint32_t (*clock_ms)(void *arg);
    uint32_t (*bus_clock_us)(void *arg);
    uint16_t (*reset_reason)(void *arg);
    pad_err_t (*ext_read)(void *arg, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out);
    pad_err_t (*ext_write)(void *arg, uint16_t addr, uint16_t count, const uint16_t *values);
    void *arg;
} pad_hal_t;

#endif
