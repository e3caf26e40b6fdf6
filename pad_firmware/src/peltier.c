#include "peltier.h"

#include <math.h>

float peltier_power_w(float i_a, float e_v, float r_ohm) {
    if (i_a <= 0.0f) {
        return 0.0f;
    }
    const float v = e_v + i_a * r_ohm;
    return v > 0.0f ? v * i_a : 0.0f;
}

float peltier_current_for_power_a(float p_w, float e_v, float r_ohm) {
    if (p_w <= 0.0f || r_ohm <= 0.0f) {
        return 0.0f;
    }
    /* i = (-e + sqrt(e^2 + 4 R p)) / (2R), written to stay accurate when e^2 >> 4Rp. */
    const float disc = sqrtf(e_v * e_v + 4.0f * r_ohm * p_w);
    return e_v >= 0.0f ? 2.0f * p_w / (e_v + disc) : (disc - e_v) / (2.0f * r_ohm);
}

float peltier_voltage_for_current_v(float i_a, float e_v, float r_ohm) {
    if (i_a <= 0.0f) {
        return 0.0f;
    }
    const float v = e_v + i_a * r_ohm;
    return v > 0.0f ? v : 0.0f;
}
