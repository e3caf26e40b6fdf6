#include "thermistor.h"

#include <math.h>
#include <stddef.h>

#define KELVIN_0C 273.15f
#define T25_K 298.15f

pad_err_t thermistor_adc_to_cdegc(const thermistor_cfg_t *cfg, uint16_t counts, int16_t *out_cdegc) {
    if (cfg == NULL || out_cdegc == NULL || cfg->full_scale == 0u) {
        return PAD_ERR_INVALID_ARG;
    }
    if (counts >= cfg->open_counts || counts >= cfg->full_scale) {
        return PAD_ERR_SENSOR_OPEN;
    }
    if (counts <= cfg->short_counts) {
        return PAD_ERR_SENSOR_SHORT;
    }
    const float c = (float)counts;
    const float r_ohm = cfg->series_ohm * c / ((float)cfg->full_scale - c);
    const float inv_t = 1.0f / T25_K + logf(r_ohm / cfg->r25_ohm) / cfg->beta_k;
    float cdegc = (1.0f / inv_t - KELVIN_0C) * 100.0f;
    /* The thresholds keep this inside i16 for sane configs; clamp anyway. */
    if (cdegc > 32000.0f) {
        cdegc = 32000.0f;
    } else if (cdegc < -32000.0f) {
        cdegc = -32000.0f;
    }
    *out_cdegc = (int16_t)lrintf(cdegc);
    return PAD_OK;
}

float thermistor_degc_to_adc(const thermistor_cfg_t *cfg, float temp_c) {
    const float t_k = temp_c + KELVIN_0C;
    const float r_ohm = cfg->r25_ohm * expf(cfg->beta_k * (1.0f / t_k - 1.0f / T25_K));
    return (float)cfg->full_scale * r_ohm / (r_ohm + cfg->series_ohm);
}
