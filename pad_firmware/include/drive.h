/* What a drive voltage will do to one module's current and power at the next tick.
 *
 * The module obeys I = (V - e) / R with e = S (T_face - T_sink) in the drive direction and an
 * R that the firmware knows only roughly (unit tolerance, ~0.4 %/K temperature coefficient).
 * Two forms:
 *
 *   from a measured point (V0, I0) of the last tick: the true line passes through it with a
 *     slope 1/R, R in [r_lo, r_hi], so for V >= V0   I(V) <= I0 + (V - V0) / r_lo
 *                                        for V <  V0   I(V) <= I0 + (V - V0) / r_hi
 *     Only the change of voltage carries the uncertainty of R.
 *   cold (no point: off, or just reversed): I(V) <= (V - e_est + e_margin) / r_lo
 *
 * P(V) <= V * max(0, I_bound(V)) is what the power budget is charged. The bridge only sources
 * current (I >= 0). */
#ifndef PADFW_DRIVE_H
#define PADFW_DRIVE_H

#include <stdbool.h>

typedef struct drive_model {
    bool from_point;
    float v0_v;
    float i0_a;
    float e_v;        /* cold form: back-EMF estimate from the thermistors */
    float e_margin_v; /* cold form: allowance for its error */
    float r_nom_ohm;
    float r_lo_ohm;
    float r_hi_ohm;
} drive_model_t;

/* Upper bound of the current at voltage v (>= 0). */
float drive_current_bound_a(const drive_model_t *m, float v);

/* Upper bound of the power at voltage v. Non-decreasing in v. */
float drive_power_bound_w(const drive_model_t *m, float v);

/* Best estimate of the current at v (nominal R). */
float drive_current_expected_a(const drive_model_t *m, float v);

/* Voltage (>= 0) expected to drive current i (nominal R). */
float drive_voltage_for_current_v(const drive_model_t *m, float i);

/* Largest v in [0, v_max] whose power bound is <= p_w (bisection, 1 mV). */
float drive_voltage_for_power_v(const drive_model_t *m, float p_w, float v_max);

#endif
