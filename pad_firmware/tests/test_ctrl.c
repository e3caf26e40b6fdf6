/* PI step responses on the real plant model (ch0, the ArUco plate) and the controller's
 * anti-windup and slew limit in isolation. */
#include <math.h>

#include "ctrl_pi.h"
#include "host_hal.h"
#include "test_util.h"

static host_t h;

static void w(unsigned addr, unsigned value) {
    const uint16_t v = (uint16_t)value;
    CHECK(pad_regs_write(&h.pad, (uint16_t)addr, 1, &v) == PAD_OK);
}

static void step_response(float from_c, float setpoint_c, float limit_w) {
    host_init(&h, from_c, 3, -1, false);
    w(REGMAP_HR_POWER_LIMIT_W, (uint16_t)(limit_w * 1000.0f));
    w(REGMAP_HR_CH_MODE(0), REGMAP_MODE_SETPOINT);
    w(REGMAP_HR_CH_SETPOINT_C(0), (uint16_t)(int16_t)lrintf(setpoint_c * 100.0f));
    w(REGMAP_HR_CH_POLARITY(0), setpoint_c >= from_c ? REGMAP_POLARITY_HOT : REGMAP_POLARITY_COLD);
    w(REGMAP_HR_CH_ENABLE(0), 1);
    const float dir = setpoint_c >= from_c ? 1.0f : -1.0f;
    float overshoot = 0.0f;
    double t_reach = -1.0;
    for (int k = 0; k < 3000; k++) { /* 300 s */
        host_advance(&h, 0.1);
        if (k % 10 == 0) {
            w(REGMAP_HR_HEARTBEAT, 1);
        }
        const float face = h.plant.ch[0].face_c;
        const float over = dir * (face - setpoint_c);
        overshoot = over > overshoot ? over : overshoot;
        if (t_reach < 0.0 && over > -0.5f) {
            t_reach = h.plant.time_s;
        }
    }
    const float final_err = fabsf(h.plant.ch[0].face_c - setpoint_c);
    printf("step %.0f -> %.0f C at %.1f W: reach (0.5 K) %.1f s, overshoot %.2f K, final error %.3f K\n",
           (double)from_c, (double)setpoint_c, (double)limit_w, t_reach, (double)overshoot, (double)final_err);
    CHECK(t_reach > 0.0 && t_reach < 120.0);
    CHECK(overshoot < 1.0f);
    CHECK(final_err < 0.3f);
    CHECK(h.pad.ch[0].state == REGMAP_CHANNEL_STATE_HOLDING);
    CHECK(h.pad.ch[0].faults == 0u);
}

int main(void) {
    /* Anti-windup: saturated for a long time, the integrator must not run away. */
    const ctrl_pi_cfg_t cfg = {1.0f, 0.5f, -1.0f, 2.0f, 100.0f};
    ctrl_pi_t pi;
    ctrl_pi_reset(&pi);
    for (int k = 0; k < 1000; k++) {
        (void)ctrl_pi_step(&pi, &cfg, 5.0f, 0.1f);
    }
    CHECK(pi.out == 2.0f);
    CHECK(pi.integ <= 2.0f);
    /* Budget grants less: the integrator is pulled down to fit, but not below zero. */
    ctrl_pi_limit_to(&pi, &cfg, 5.0f, 0.5f);
    CHECK(pi.out == 0.5f && pi.integ == 0.0f);
    /* Error reverses: the output falls at once (falls are not slew-limited). */
    const float u = ctrl_pi_step(&pi, &cfg, -3.0f, 0.1f);
    CHECK(u == -1.0f);
    /* Slew limit on rises. */
    const ctrl_pi_cfg_t slow = {1.0f, 0.0f, 0.0f, 10.0f, 1.0f};
    ctrl_pi_reset(&pi);
    CHECK(fabsf(ctrl_pi_step(&pi, &slow, 10.0f, 0.1f) - 0.1f) < 1e-6f);
    CHECK(fabsf(ctrl_pi_step(&pi, &slow, 10.0f, 0.1f) - 0.2f) < 1e-6f);

    step_response(20.0f, 30.0f, 10.0f);
    step_response(20.0f, 40.0f, 10.0f);
    step_response(20.0f, 30.0f, 3.0f);  /* budget-limited */
    step_response(25.0f, 15.0f, 10.0f); /* cooling */
    TEST_END();
}
