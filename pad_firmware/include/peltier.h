/* Electrical model of one Peltier module behind a filtered H-bridge, as the firmware sees it.
 *
 *   |V| = |I| * R + e,    e = s * S * (T_face - T_sink)   (back-EMF in the drive direction s)
 *   P   = |V| * |I| = (e + i R) i
 *
 * The bridge only sources current in the drive direction (no regeneration), so i >= 0.
 * Used to predict the power of a planned drive current before applying it (the budget works
 * in watts, the controller in amperes). */
#ifndef PADFW_PELTIER_H
#define PADFW_PELTIER_H

/* Power (W) of drive current i_a >= 0 against back-EMF e_v through resistance r_ohm. */
float peltier_power_w(float i_a, float e_v, float r_ohm);

/* Largest current (A) whose power is <= p_w: the root of R i^2 + e i - p = 0. */
float peltier_current_for_power_a(float p_w, float e_v, float r_ohm);

/* Bridge voltage (V, >= 0) that drives i_a: e + i R, never negative. */
float peltier_voltage_for_current_v(float i_a, float e_v, float r_ohm);

#endif
