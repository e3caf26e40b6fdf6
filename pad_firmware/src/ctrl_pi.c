#include "ctrl_pi.h"

static float clampf(float x, float lo, float hi) {
    return x < lo ? lo : (x > hi ? hi : x);
}

void ctrl_pi_reset(ctrl_pi_t *pi) {
    pi->integ = 0.0f;
    pi->out = 0.0f;
}

float ctrl_pi_step(ctrl_pi_t *pi, const ctrl_pi_cfg_t *cfg, float e, float dt_s) {
    const float p = cfg->kp * e;
    const float candidate = pi->integ + cfg->ki * e * dt_s;
    const float u_new = p + candidate;
    /* Conditional integration: integrate unless it drives the output deeper into a limit. */
    if (!((u_new > cfg->out_max && e > 0.0f) || (u_new < cfg->out_min && e < 0.0f))) {
        pi->integ = clampf(candidate, cfg->out_min, cfg->out_max);
    }
    float u = clampf(p + pi->integ, cfg->out_min, cfg->out_max);
    const float rise_max = pi->out + cfg->slew_per_s * dt_s;
    if (u > rise_max) {
        u = rise_max;
    }
    pi->out = u;
    return u;
}

void ctrl_pi_limit_to(ctrl_pi_t *pi, const ctrl_pi_cfg_t *cfg, float e, float granted) {
    if (granted < pi->out) {
        pi->out = granted;
        /* Pull the integrator down so kp*e + I fits what was granted, but never below zero
         * on that account: with a large error the P term alone explains the saturation, and
         * an integrator driven negative there would only slow the approach later. */
        const float i_max = granted - cfg->kp * e;
        if (pi->integ > i_max) {
            const float floor = pi->integ < 0.0f ? pi->integ : 0.0f;
            pi->integ = clampf(i_max > floor ? i_max : floor, cfg->out_min, cfg->out_max);
        }
    }
}
