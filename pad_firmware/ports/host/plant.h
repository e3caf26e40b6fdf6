/* Physical plant of the tland pad for the host port: four Peltier marker channels.
 *
 * Per channel two thermal nodes, the marker face (plate or blob face + the module's hot-side
 * ceramic) and the heat sink, joined by the module:
 *
 *   V = duty x supply (LC-filtered H-bridge; the bridge only sources current in the direction
 *       of V, it does not regenerate), I = (V - S (Tf - Ts)) / R(T)
 *   heat into the face   Qf = S I Tf + I^2 R / 2 - K (Tf - Ts)       (Tf, Ts in kelvin)
 *   heat into the sink   Qs = -S I Ts + I^2 R / 2 + K (Tf - Ts)      (Qf + Qs = V I = P)
 *   Cf dTf/dt = Qf - h A (Tf - Ta) - eps sigma A (Tf^4 - Ta^4)
 *   Cs dTs/dt = Qs - (Ts - Ta) / R_sa          (R_sa: fan-cooled, or natural when the fan fails)
 *   R(T) = R25 (1 + alpha (Tm - 25 C)), Tm the module's mean temperature
 *
 * Sensors: each NTC is a bead with a first-order lag behind the node it is glued to; the
 * divider gives ADC counts with Gaussian noise. Current and supply through their own ADC
 * channels, with noise. Fault injection (PLANT_INJECT_*, the sim_faults bits of the register
 * map) changes the physics or the sensors, never the firmware. */
#ifndef PADFW_PLANT_H
#define PADFW_PLANT_H

#include <stdbool.h>
#include <stdint.h>

#include "pad_hal.h"
#include "regmap.h"
#include "thermistor.h"

#define PLANT_CHANNELS 4u

#define PLANT_INJECT_FACE_SENSOR_OPEN PAD_SIM_FAULT_FACE_SENSOR_OPEN
#define PLANT_INJECT_FACE_SENSOR_SHORT PAD_SIM_FAULT_FACE_SENSOR_SHORT
#define PLANT_INJECT_SINK_SENSOR_OPEN PAD_SIM_FAULT_SINK_SENSOR_OPEN
#define PLANT_INJECT_SINK_SENSOR_SHORT PAD_SIM_FAULT_SINK_SENSOR_SHORT
#define PLANT_INJECT_PELTIER_OPEN PAD_SIM_FAULT_PELTIER_OPEN
#define PLANT_INJECT_DRIVER_STUCK PAD_SIM_FAULT_DRIVER_STUCK
#define PLANT_INJECT_FAN_FAILURE PAD_SIM_FAULT_FAN_FAILURE
#define PLANT_INJECT_FACE_SENSOR_DETACHED PAD_SIM_FAULT_FACE_SENSOR_DETACHED
#define PLANT_INJECT_PELTIER_REVERSED PAD_SIM_FAULT_PELTIER_REVERSED

typedef struct plant_channel_params {
    float seebeck_v_per_k;
    float r25_ohm;
    float r_tc_per_k;          /* alpha */
    float k_w_per_k;           /* module thermal conductance */
    float face_c_j_per_k;
    float face_area_m2;        /* exposed to air and sky */
    float face_emissivity;
    float h_conv_w_per_m2k;
    float sink_c_j_per_k;
    float sink_r_fan_k_per_w;
    float sink_r_natural_k_per_w;
    float ntc_tau_s;
    float fan_rpm;
} plant_channel_params_t;

typedef struct plant_channel {
    float face_c;
    float sink_c;
    float ntc_face_c;  /* bead temperatures (lag) */
    float ntc_sink_c;
    float voltage_v;
    float current_a;   /* > 0 heats the face */
    float power_w;
    int16_t duty_permille;
    uint16_t inject;   /* PLANT_INJECT_* */
    float ideal_power_w; /* >= 0: an ideal source holds this electrical power (bounds); < 0: off */
} plant_channel_t;

typedef struct plant {
    plant_channel_params_t p[PLANT_CHANNELS];
    plant_channel_t ch[PLANT_CHANNELS];
    thermistor_cfg_t ntc;
    float ambient_c;
    float background_c;
    float supply_v;
    bool load_switch_closed;
    double time_s;
    uint32_t rng;
    float ntc_noise_counts;
    float current_ma_per_count;
    float current_noise_counts;
    float supply_mv_per_count;
    bool noise;
} plant_t;

/* The tland pad at thermal equilibrium with the air at ambient_c. seed: noise generator. */
void plant_init(plant_t *pl, float ambient_c, uint32_t seed);

/* Advance the physics by dt_s (explicit Euler; stable for dt_s <= 0.05). */
void plant_step(plant_t *pl, float dt_s);

/* Actuators and sensors, as a HAL sees them. */
void plant_pwm_set(plant_t *pl, uint8_t ch, int16_t duty_permille);
int32_t plant_adc_read(plant_t *pl, uint8_t ch, pad_adc_input_t input);
int32_t plant_fan_rpm(const plant_t *pl, uint8_t ch);

/* Total true electrical power of all modules, W. */
float plant_total_power_w(const plant_t *pl);

#endif
