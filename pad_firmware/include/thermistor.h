/* NTC thermistor on a ratiometric divider, beta model.
 *
 *   Vref --[ series_ohm ]--+--[ NTC ]-- GND        counts = full_scale * R_ntc / (R_ntc + R_series)
 *                          +--> ADC
 *   R_ntc(T) = r25_ohm * exp(beta_k * (1/T - 1/298.15 K))
 *
 * Open circuit drives the ADC to full scale, a short to zero: readings beyond the thresholds
 * are reported as PAD_ERR_SENSOR_OPEN / PAD_ERR_SENSOR_SHORT instead of a temperature. */
#ifndef PADFW_THERMISTOR_H
#define PADFW_THERMISTOR_H

#include <stdint.h>

#include "pad_err.h"

typedef struct thermistor_cfg {
    float r25_ohm;           /* resistance at 25 degC, e.g. 10000 */
    float beta_k;            /* beta (25/85), e.g. 3950 */
    float series_ohm;        /* divider resistor to Vref, e.g. 10000 */
    uint16_t full_scale;     /* ADC counts at Vref, e.g. 4095 */
    uint16_t open_counts;    /* counts >= this: open circuit (e.g. 4050: R > 900 kOhm, < -50 degC) */
    uint16_t short_counts;   /* counts <= this: short circuit (e.g. 40: R < 99 Ohm, > 200 degC) */
} thermistor_cfg_t;

/* 10k B3950 NTC with a 10k divider on a 12-bit ADC. */
#define THERMISTOR_CFG_10K_B3950 {10000.0f, 3950.0f, 10000.0f, 4095u, 4050u, 40u}

/* ADC counts -> temperature in 0.01 degC. Returns PAD_OK, PAD_ERR_SENSOR_OPEN,
 * PAD_ERR_SENSOR_SHORT (out untouched) or PAD_ERR_INVALID_ARG. */
pad_err_t thermistor_adc_to_cdegc(const thermistor_cfg_t *cfg, uint16_t counts, int16_t *out_cdegc);

/* Inverse, for simulation and tests: temperature in degC -> ideal (noise-free) counts. */
float thermistor_degc_to_adc(const thermistor_cfg_t *cfg, float temp_c);

#endif
