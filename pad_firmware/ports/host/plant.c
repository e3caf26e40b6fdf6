#include "plant.h"

#include <math.h>

#define KELVIN_0C 273.15f
#define SIGMA_W_PER_M2K4 5.670374e-8f

/* Channel parameters. Modules: see src/pad_cfg.c for the datasheet derivation; here each unit
 * also gets a tolerance (R and S within +-5 %, typical of module datasheets) so the firmware's
 * nominal values are not exactly the plant's.
 *
 * ch0, ArUco plate: 100 x 100 x 2 mm aluminium 6061 (2.70 g/cm^3, 896 J/kg K: 48.4 J/K) plus
 *   the module's hot-side alumina plate (40 x 40 x 0.8 mm, 3.9 g/cm^3, 880 J/kg K: 4.4 J/K)
 *   = 53 J/K. The plate spreads the 40 x 40 mm module over the 10 cm marker. Top and edges
 *   exposed (0.0108 m^2), black coating eps = 0.95, natural convection h = 5 W/m^2 K (horizontal
 *   plate, small dT). Sink: 60 x 60 x 25 mm finned aluminium with a 40 mm fan, ~70 g = 65 J/K,
 *   1.2 K/W with the fan, 4.5 K/W without.
 * ch1..3, blobs: 40 x 40 x 2 mm aluminium face (7.7 J/K) + 20 x 20 mm ceramic (1.1 J/K) =
 *   8.8 J/K, 0.0019 m^2 exposed. Sink 30 x 30 x 15 mm with a 25 mm fan, ~20 g = 18 J/K,
 *   4.0 K/W with the fan, 12 K/W without.
 * Bi2Te3 resistivity rises ~0.4 %/K around room temperature (alpha). */
static const float R_TOL[PLANT_CHANNELS] = {1.04f, 0.96f, 1.02f, 0.97f};
static const float S_TOL[PLANT_CHANNELS] = {0.98f, 1.03f, 1.00f, 0.97f};

static float gauss(plant_t *pl) {
    /* Sum of four uniforms: mean 0, variance 1 after scaling; cheap and deterministic. */
    float s = 0.0f;
    for (int i = 0; i < 4; i++) {
        uint32_t x = pl->rng;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        pl->rng = x;
        s += (float)(x >> 8) / 16777216.0f;
    }
    return (s - 2.0f) * 1.7320508f;
}

void plant_init(plant_t *pl, float ambient_c, uint32_t seed) {
    for (uint8_t i = 0; i < PLANT_CHANNELS; i++) {
        plant_channel_params_t *p = &pl->p[i];
        const bool plate = i == 0u;
        p->seebeck_v_per_k = (plate ? 0.0483f : 0.0288f) * S_TOL[i];
        p->r25_ohm = (plate ? 1.75f : 3.04f) * R_TOL[i];
        p->r_tc_per_k = 0.004f;
        p->k_w_per_k = plate ? 0.544f : 0.112f;
        p->face_c_j_per_k = plate ? 53.0f : 8.8f;
        p->face_area_m2 = plate ? 0.0108f : 0.0019f;
        p->face_emissivity = 0.95f;
        p->h_conv_w_per_m2k = 5.0f;
        p->sink_c_j_per_k = plate ? 65.0f : 18.0f;
        p->sink_r_fan_k_per_w = plate ? 1.2f : 4.0f;
        p->sink_r_natural_k_per_w = plate ? 4.5f : 12.0f;
        p->ntc_tau_s = 1.5f;
        p->fan_rpm = plate ? 6000.0f : 9000.0f;
        plant_channel_t *c = &pl->ch[i];
        c->face_c = ambient_c;
        c->sink_c = ambient_c;
        c->ntc_face_c = ambient_c;
        c->ntc_sink_c = ambient_c;
        c->voltage_v = 0.0f;
        c->current_a = 0.0f;
        c->power_w = 0.0f;
        c->duty_permille = 0;
        c->inject = 0;
        c->ideal_power_w = -1.0f;
    }
    const thermistor_cfg_t ntc = THERMISTOR_CFG_10K_B3950;
    pl->ntc = ntc;
    pl->ambient_c = ambient_c;
    pl->background_c = ambient_c;
    pl->supply_v = 12.0f;
    pl->load_switch_closed = false;
    pl->time_s = 0.0;
    pl->rng = seed != 0u ? seed : 0x9E3779B9u;
    pl->ntc_noise_counts = 1.0f;
    pl->current_ma_per_count = 3300.0f / 4095.0f / (0.020f * 20.0f);
    pl->current_noise_counts = 1.5f;
    pl->supply_mv_per_count = 3300.0f * 6.0f / 4095.0f;
    pl->noise = true;
}

void plant_pwm_set(plant_t *pl, uint8_t ch, int16_t duty_permille) {
    if (ch < PLANT_CHANNELS) {
        pl->ch[ch].duty_permille = duty_permille;
    }
}

static void electrical(const plant_t *pl, uint8_t i, plant_channel_t *c) {
    const plant_channel_params_t *p = &pl->p[i];
    if (c->ideal_power_w >= 0.0f) {
        /* P = I^2 R + S I dT, solved for I >= 0 (heating direction). */
        const float tm = 0.5f * (c->face_c + c->sink_c);
        const float r = p->r25_ohm * (1.0f + p->r_tc_per_k * (tm - 25.0f));
        const float e = p->seebeck_v_per_k * (c->face_c - c->sink_c);
        const float i_a = (-e + sqrtf(e * e + 4.0f * r * c->ideal_power_w)) / (2.0f * r);
        c->current_a = i_a;
        c->voltage_v = e + i_a * r;
        c->power_w = c->voltage_v * i_a;
        return;
    }
    float v = 0.0f;
    if (pl->load_switch_closed) {
        v = (c->inject & PLANT_INJECT_DRIVER_STUCK) ? pl->supply_v
                                                    : (float)c->duty_permille * 0.001f * pl->supply_v;
        if (c->inject & PLANT_INJECT_PELTIER_REVERSED) {
            v = -v;
        }
    }
    float i_a = 0.0f;
    if (v != 0.0f && !(c->inject & PLANT_INJECT_PELTIER_OPEN)) {
        const float tm = 0.5f * (c->face_c + c->sink_c);
        const float r = p->r25_ohm * (1.0f + p->r_tc_per_k * (tm - 25.0f));
        i_a = (v - p->seebeck_v_per_k * (c->face_c - c->sink_c)) / r;
        if ((i_a > 0.0f) != (v > 0.0f)) {
            i_a = 0.0f; /* the bridge does not sink current */
        }
    }
    c->voltage_v = v;
    c->current_a = i_a;
    c->power_w = v * i_a;
}

void plant_step(plant_t *pl, float dt_s) {
    const float ta_k = pl->ambient_c + KELVIN_0C;
    for (uint8_t i = 0; i < PLANT_CHANNELS; i++) {
        const plant_channel_params_t *p = &pl->p[i];
        plant_channel_t *c = &pl->ch[i];
        electrical(pl, i, c);
        const float tf_k = c->face_c + KELVIN_0C;
        const float ts_k = c->sink_c + KELVIN_0C;
        const float tm = 0.5f * (c->face_c + c->sink_c);
        const float r = p->r25_ohm * (1.0f + p->r_tc_per_k * (tm - 25.0f));
        const float s = p->seebeck_v_per_k;
        const float i_a = c->current_a;
        const float cond_w = p->k_w_per_k * (c->face_c - c->sink_c);
        const float q_face = s * i_a * tf_k + 0.5f * i_a * i_a * r - cond_w;
        const float q_sink = -s * i_a * ts_k + 0.5f * i_a * i_a * r + cond_w;
        const float conv_w = p->h_conv_w_per_m2k * p->face_area_m2 * (c->face_c - pl->ambient_c);
        const float rad_w = p->face_emissivity * SIGMA_W_PER_M2K4 * p->face_area_m2 *
                            (tf_k * tf_k * tf_k * tf_k - ta_k * ta_k * ta_k * ta_k);
        const float r_sa = (c->inject & PLANT_INJECT_FAN_FAILURE) ? p->sink_r_natural_k_per_w
                                                                  : p->sink_r_fan_k_per_w;
        const float sink_loss_w = (c->sink_c - pl->ambient_c) / r_sa;
        c->face_c += dt_s * (q_face - conv_w - rad_w) / p->face_c_j_per_k;
        c->sink_c += dt_s * (q_sink - sink_loss_w) / p->sink_c_j_per_k;
        const float a = dt_s / (p->ntc_tau_s + dt_s);
        const float face_seen = (c->inject & PLANT_INJECT_FACE_SENSOR_DETACHED) ? pl->ambient_c : c->face_c;
        c->ntc_face_c += a * (face_seen - c->ntc_face_c);
        c->ntc_sink_c += a * (c->sink_c - c->ntc_sink_c);
    }
    pl->time_s += (double)dt_s;
}

static int32_t adc_clamp(float counts) {
    if (counts < 0.0f) {
        return 0;
    }
    if (counts > 4095.0f) {
        return 4095;
    }
    return (int32_t)lrintf(counts);
}

int32_t plant_adc_read(plant_t *pl, uint8_t ch, pad_adc_input_t input) {
    const float n = pl->noise ? gauss(pl) : 0.0f;
    if (input == PAD_ADC_SUPPLY) {
        return adc_clamp(pl->supply_v * 1000.0f / pl->supply_mv_per_count + n);
    }
    if (ch >= PLANT_CHANNELS) {
        return -1;
    }
    const plant_channel_t *c = &pl->ch[ch];
    switch (input) {
    case PAD_ADC_FACE:
        if (c->inject & PLANT_INJECT_FACE_SENSOR_OPEN) {
            return 4095;
        }
        if (c->inject & PLANT_INJECT_FACE_SENSOR_SHORT) {
            return adc_clamp(2.0f + n);
        }
        return adc_clamp(thermistor_degc_to_adc(&pl->ntc, c->ntc_face_c) + pl->ntc_noise_counts * n);
    case PAD_ADC_SINK:
        if (c->inject & PLANT_INJECT_SINK_SENSOR_OPEN) {
            return 4095;
        }
        if (c->inject & PLANT_INJECT_SINK_SENSOR_SHORT) {
            return adc_clamp(2.0f + n);
        }
        return adc_clamp(thermistor_degc_to_adc(&pl->ntc, c->ntc_sink_c) + pl->ntc_noise_counts * n);
    case PAD_ADC_CURRENT: {
        const float ma = fabsf(c->current_a) * 1000.0f;
        return adc_clamp(ma / pl->current_ma_per_count + pl->current_noise_counts * n);
    }
    case PAD_ADC_SUPPLY: break;
    }
    return -1;
}

int32_t plant_fan_rpm(const plant_t *pl, uint8_t ch) {
    if (ch >= PLANT_CHANNELS) {
        return -1;
    }
    return (pl->ch[ch].inject & PLANT_INJECT_FAN_FAILURE) ? 0 : (int32_t)pl->p[ch].fan_rpm;
}

float plant_total_power_w(const plant_t *pl) {
    float w = 0.0f;
    for (uint8_t i = 0; i < PLANT_CHANNELS; i++) {
        w += pl->ch[i].power_w;
    }
    return w;
}
