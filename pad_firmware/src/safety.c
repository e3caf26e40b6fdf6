#include "safety.h"

#define PELTIER_OPEN_MIN_EXPECTED_A 0.15f
#define PELTIER_OPEN_FRACTION 0.3f
#define STUCK_FACTOR 1.5f
#define STUCK_OFFSET_A 0.3f
#define RUNAWAY_TRACKING_CDEGK 100

static uint16_t runaway_check(const pad_cfg_t *cfg, const pad_channel_cfg_t *cc, pad_channel_t *ch) {
    const bool enabled = ch->enable != 0u && ch->target_cdegc != PAD_TEMP_INVALID;
    const int32_t sign = ch->polarity == REGMAP_POLARITY_COLD ? -1 : 1;
    const bool sensed = ch->face_cdegc != PAD_TEMP_INVALID;
    const int32_t err = sensed ? sign * ((int32_t)ch->target_cdegc - ch->face_cdegc) : 0;
    const float power_w = (float)ch->power_mw * 0.001f;
    if (!enabled || !sensed || err <= RUNAWAY_TRACKING_CDEGK || power_w < cc->runaway_min_power_w) {
        ch->rw_ticks = 0;
        return 0;
    }
    if (ch->rw_ticks == 0u) {
        ch->rw_start_cdegc = ch->face_cdegc;
    }
    ch->rw_ticks++;
    const int32_t progress = sign * ((int32_t)ch->face_cdegc - ch->rw_start_cdegc);
    if (progress <= -(int32_t)cfg->runaway_wrong_way_cdegk) {
        return PAD_FAULT_THERMAL_RUNAWAY;
    }
    if (ch->rw_ticks >= cfg->runaway_window_ticks) {
        ch->rw_ticks = 0;
        if (progress < cfg->runaway_min_progress_cdegk) {
            return PAD_FAULT_THERMAL_RUNAWAY;
        }
    }
    return 0;
}

uint16_t safety_check_channel(const pad_cfg_t *cfg, uint8_t ch_index, pad_channel_t *ch,
                              uint16_t sensor_faults) {
    const pad_channel_cfg_t *cc = &cfg->ch[ch_index];
    uint16_t f = sensor_faults;
    if (ch->face_cdegc != PAD_TEMP_INVALID && ch->face_cdegc > cc->face_max_cdegc) {
        f |= PAD_FAULT_FACE_OVERTEMP;
    }
    if (ch->sink_cdegc != PAD_TEMP_INVALID && ch->sink_cdegc > cc->sink_max_cdegc) {
        f |= PAD_FAULT_SINK_OVERTEMP;
    }
    const float i_a = (float)ch->current_ma * 0.001f;
    if (i_a > cc->overcurrent_a) {
        f |= PAD_FAULT_OVERCURRENT;
    }
    if (ch->expected_a >= PELTIER_OPEN_MIN_EXPECTED_A && i_a < PELTIER_OPEN_FRACTION * ch->expected_a) {
        f |= PAD_FAULT_PELTIER_OPEN;
    }
    if (i_a > STUCK_FACTOR * ch->expected_a + STUCK_OFFSET_A) {
        f |= PAD_FAULT_DRIVER_STUCK;
    }
    if (cc->fan_min_rpm > 0u && ch->enable != 0u && ch->fan_rpm >= 0 && ch->fan_rpm < (int32_t)cc->fan_min_rpm) {
        f |= PAD_FAULT_FAN_FAULT;
    }
    f |= runaway_check(cfg, cc, ch);
    return f;
}
