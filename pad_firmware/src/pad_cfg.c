#include "pad.h"

/* Module parameters from datasheet maximum ratings (Th = 25 degC) through the standard
 * relations (S. Lineykin, S. Ben-Yaakov, "Modeling and analysis of thermoelectric modules",
 * IEEE Trans. Industry Applications 43(2), 2007; the same as most vendors' application notes):
 *     S = Vmax / Th,   R = (Th - dTmax) Vmax / (Th Imax),   K = (Th - dTmax) Vmax Imax / (2 Th dTmax)
 *
 * ch0, ArUco plate: 40 x 40 mm, 127 couples, class of the TEC1-12706 (Vmax 14.4 V, Imax 6.4 A,
 *      dTmax 66 K)  ->  S = 0.0483 V/K, R = 1.75 Ohm, K = 0.54 W/K.
 * ch1..3, blobs:  20 x 20 mm, 71 couples (Vmax 8.6 V, Imax 2.2 A, dTmax 66 K)
 *                 ->  S = 0.0288 V/K, R = 3.04 Ohm, K = 0.11 W/K.
 * The plant model in ports/host/plant.c uses the same modules (and gives each unit its own
 * tolerance), so the firmware's numbers are what a datasheet would tell it.
 *
 * Sensing: 10k B3950 NTCs on 10k dividers, 12-bit ADC; current shunt 20 mOhm x gain 20 on a
 * 3.3 V 12-bit ADC = 2.01 mA/count; supply divider 1:6 = 4.83 mV/count. */
void pad_cfg_default(pad_cfg_t *cfg) {
    static const thermistor_cfg_t ntc = THERMISTOR_CFG_10K_B3950;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        pad_channel_cfg_t *c = &cfg->ch[i];
        const bool plate = i == 0u;
        c->face_ntc = ntc;
        c->sink_ntc = ntc;
        c->r_ohm = plate ? 1.75f : 3.04f;
        c->seebeck_v_per_k = plate ? 0.0483f : 0.0288f;
        c->current_ma_per_count = 3300.0f / 4095.0f / (0.020f * 20.0f);
        c->module_k_w_per_k = plate ? 0.544f : 0.112f;
        /* (h_conv 5 + h_rad 5.7 W/m^2 K) x exposed area 0.0108 / 0.0019 m^2 */
        c->face_loss_w_per_k = plate ? 0.116f : 0.020f;
        c->p_max_w = plate ? 10.0f : 5.0f;
        /* Current ceilings stay well below Imax (6.4 A / 2.2 A): efficiency falls off
         * beyond ~Imax/2 and the 10 W cap is reached first anyway. */
        c->pi.kp = plate ? 1.2f : 0.6f;
        c->pi.ki = plate ? 0.03f : 0.02f;
        c->pi.out_min = plate ? -1.0f : -0.4f; /* below the feedforward */
        c->pi.out_max = plate ? 3.0f : 1.3f;
        c->pi.slew_per_s = plate ? 3.0f : 1.5f;
        c->overcurrent_a = plate ? 4.0f : 1.9f;
        c->face_max_cdegc = 7000;
        c->sink_max_cdegc = 7000;
        c->fan_min_rpm = 1000;
        c->runaway_min_power_w = plate ? 1.0f : 0.25f;
    }
    cfg->baud = 115200;
    cfg->tick_ms = 100;
    cfg->supply_mv_per_count = 3300.0f * 6.0f / 4095.0f;
    cfg->supply_min_mv = 10000;
    cfg->supply_max_mv = 14500;
    cfg->budget_margin = 0.03f;
    /* 4 channels x ~1.5 counts x 2 mA x up to 6 V of measurement noise, with room to spare. */
    cfg->budget_margin_min_mw = 60;
    cfg->runaway_window_ticks = 300;
    cfg->runaway_min_progress_cdegk = 100;
    cfg->runaway_wrong_way_cdegk = 200;
    cfg->holding_band_cdegk = 50;
}
