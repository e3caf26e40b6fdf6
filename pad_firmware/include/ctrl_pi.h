/* PI controller with anti-windup and an output slew limit.
 *
 *   u = kp * e + I,   I += ki * e * dt   (only while that does not push u further into a limit)
 *
 * The output is then limited to [out_min, out_max] and its rise to slew_per_s (falls are never
 * slew-limited: less drive is always safe). When something downstream grants less than u
 * (the power budget), ctrl_pi_limit_to() clamps the integrator so that kp*e + I does not exceed
 * what was granted (back-calculation), though not below zero on that account: when the P term
 * alone saturates, a negative integrator would only slow the approach. */
#ifndef PADFW_CTRL_PI_H
#define PADFW_CTRL_PI_H

typedef struct ctrl_pi_cfg {
    float kp;         /* output units per unit of error */
    float ki;         /* output units per (unit of error * s) */
    float out_min;
    float out_max;
    float slew_per_s; /* max rise of the output per second */
} ctrl_pi_cfg_t;

typedef struct ctrl_pi {
    float integ;
    float out; /* last output */
} ctrl_pi_t;

void ctrl_pi_reset(ctrl_pi_t *pi);

/* One step: error e (setpoint - measurement, in the drive direction), dt_s > 0. Returns u. */
float ctrl_pi_step(ctrl_pi_t *pi, const ctrl_pi_cfg_t *cfg, float e, float dt_s);

/* Downstream granted only `granted` (<= the last output): clamp the integrator to it. */
void ctrl_pi_limit_to(ctrl_pi_t *pi, const ctrl_pi_cfg_t *cfg, float e, float granted);

#endif
