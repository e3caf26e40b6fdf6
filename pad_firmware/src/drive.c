#include "drive.h"

float drive_current_bound_a(const drive_model_t *m, float v) {
    if (v <= 0.0f) {
        return 0.0f;
    }
    float i;
    if (m->from_point) {
        i = m->i0_a + (v - m->v0_v) / (v >= m->v0_v ? m->r_lo_ohm : m->r_hi_ohm);
    } else {
        i = (v - m->e_v + m->e_margin_v) / m->r_lo_ohm;
    }
    return i > 0.0f ? i : 0.0f;
}

float drive_power_bound_w(const drive_model_t *m, float v) {
    return v > 0.0f ? v * drive_current_bound_a(m, v) : 0.0f;
}

float drive_current_expected_a(const drive_model_t *m, float v) {
    if (v <= 0.0f) {
        return 0.0f;
    }
    const float i = m->from_point ? m->i0_a + (v - m->v0_v) / m->r_nom_ohm : (v - m->e_v) / m->r_nom_ohm;
    return i > 0.0f ? i : 0.0f;
}

float drive_voltage_for_current_v(const drive_model_t *m, float i) {
    if (i <= 0.0f) {
        return 0.0f;
    }
    const float v = m->from_point ? m->v0_v + (i - m->i0_a) * m->r_nom_ohm : m->e_v + i * m->r_nom_ohm;
    return v > 0.0f ? v : 0.0f;
}

float drive_voltage_for_power_v(const drive_model_t *m, float p_w, float v_max) {
    if (v_max <= 0.0f || p_w <= 0.0f) {
        return 0.0f;
    }
    if (drive_power_bound_w(m, v_max) <= p_w) {
        return v_max;
    }
    float lo = 0.0f, hi = v_max;
    while (hi - lo > 0.001f) {
        const float mid = 0.5f * (lo + hi);
        if (drive_power_bound_w(m, mid) <= p_w) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}
