#include "pad.h"

#include "budget.h"
#include "pad_version.h"
#include "drive.h"
#include "safety.h"

/* Module resistance is known to -25 % / +35 %: unit tolerance (+-5 %) and ~0.4 %/K over
 * -40..+85 degC module temperature. Only voltage changes carry this uncertainty. */
#define R_LO_FACTOR 0.75f
#define R_HI_FACTOR 1.35f
#define TARGET_MIN_CDEGC (-2000)
#define TARGET_MAX_CDEGC 6500

static float clampf(float x, float lo, float hi) {
    return x < lo ? lo : (x > hi ? hi : x);
}

static int32_t drive_sign(const pad_channel_t *ch) {
    return ch->polarity == REGMAP_POLARITY_COLD ? -1 : 1;
}

static pad_err_t regs_read_cb(void *ctx, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out) {
    return pad_regs_read(ctx, table, addr, count, out);
}

static pad_err_t regs_write_cb(void *ctx, uint16_t addr, uint16_t count, const uint16_t *values) {
    return pad_regs_write(ctx, addr, count, values);
}

static int32_t send_cb(void *ctx, const uint8_t *adu, uint16_t len) {
    pad_t *pad = ctx;
    return pad->hal->uart_write(pad->hal->arg, adu, len);
}

static uint16_t sense_channel(pad_t *pad, uint8_t i);

static void channel_reset(pad_channel_t *ch) {
    ch->duty_permille = 0;
    ch->drive_v = 0.0f;
    ch->expected_a = 0.0f;
    ch->predicted_w = 0.0f;
    ch->alloc_mw = 0;
    ch->rw_ticks = 0;
    ch->ff_a = 0.0f;
    ctrl_pi_reset(&ch->pi);
}

pad_err_t pad_init(pad_t *pad, const pad_hal_t *hal, const pad_cfg_t *cfg) {
    if (pad == NULL || hal == NULL || cfg == NULL || hal->pwm_set == NULL || hal->load_switch_set == NULL ||
        hal->adc_read == NULL || hal->uart_read == NULL || hal->uart_write == NULL || hal->clock_ms == NULL ||
        hal->bus_clock_us == NULL || cfg->tick_ms == 0u) {
        return PAD_ERR_INVALID_ARG;
    }
    pad->hal = hal;
    pad->cfg = *cfg;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        pad_channel_t *ch = &pad->ch[i];
        ch->enable = REGMAP_HR_CH_ENABLE_DEFAULT;
        ch->mode = REGMAP_HR_CH_MODE_DEFAULT;
        ch->setpoint_cdegc = REGMAP_HR_CH_SETPOINT_C_DEFAULT;
        ch->contrast_target_ck = REGMAP_HR_CH_CONTRAST_TARGET_K_DEFAULT;
        ch->polarity = REGMAP_HR_CH_POLARITY_DEFAULT;
        ch->priority = REGMAP_HR_CH_PRIORITY_DEFAULT;
        ch->face_cdegc = PAD_TEMP_INVALID;
        ch->sink_cdegc = PAD_TEMP_INVALID;
        ch->current_ma = 0;
        ch->voltage_mv = 0;
        ch->power_mw = 0;
        ch->fan_rpm = -1;
        ch->target_cdegc = PAD_TEMP_INVALID;
        ch->faults = 0;
        ch->state = REGMAP_CHANNEL_STATE_OFF;
        ch->rw_start_cdegc = 0;
        channel_reset(ch);
    }
    pad->heartbeat = REGMAP_HR_HEARTBEAT_DEFAULT;
    pad->power_limit_mw = (uint16_t)budget_clamp_mw(REGMAP_HR_POWER_LIMIT_W_DEFAULT);
    pad->reference_cdegc = REGMAP_HR_REFERENCE_TEMP_C_DEFAULT;
    pad->watchdog_timeout_ms = REGMAP_HR_WATCHDOG_TIMEOUT_S_DEFAULT;
    pad->heartbeat_count = 0;
    pad->faults = 0;
    pad->supply_mv = 0;
    pad->total_power_mw = 0;
    pad->ticks = 0;
    pad->boot_ms = hal->clock_ms(hal->arg);
    pad->next_tick_ms = pad->boot_ms + cfg->tick_ms;
    pad->reset_reason = hal->reset_reason != NULL ? hal->reset_reason(hal->arg) : REGMAP_RESET_REASON_UNKNOWN;
    wdog_init(&pad->wdog, pad->watchdog_timeout_ms, hal->bus_clock_us(hal->arg));
    pad->mb_ops.read = regs_read_cb;
    pad->mb_ops.write = regs_write_cb;
    pad->mb_ops.send = send_cb;
    pad->ident.vendor = PAD_FW_VENDOR;
    pad->ident.product = PAD_FW_PRODUCT;
    pad->ident.revision = PAD_FW_VERSION_STRING;
    mb_server_init(&pad->mb, REGMAP_DEFAULT_UNIT_ADDRESS, cfg->baud, &pad->mb_ops, pad, &pad->ident);
    /* Safe defaults: every output off and the load switch open until a channel is enabled. */
    pad_err_t err = PAD_OK;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        if (hal->pwm_set(hal->arg, i, 0) < 0) {
            err = PAD_ERR_HAL;
        }
    }
    if (hal->load_switch_set(hal->arg, false) < 0) {
        err = PAD_ERR_HAL;
    }
    pad->load_switch_closed = false;
    /* Read the sensors once now, so the first status read is not all "invalid". */
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        (void)sense_channel(pad, i);
    }
    if (err != PAD_OK) {
        pad->faults |= PAD_FAULT_INTERNAL;
    }
    return err;
}

uint16_t pad_channel_faults(const pad_t *pad, uint8_t ch) {
    return (uint16_t)(pad->ch[ch].faults | pad->faults);
}

uint16_t pad_faults_all(const pad_t *pad) {
    uint16_t f = pad->faults;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        f |= pad->ch[i].faults;
    }
    return f;
}

static bool any_stuck(const pad_t *pad) {
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        if (pad->ch[i].faults & PAD_FAULT_DRIVER_STUCK) {
            return true;
        }
    }
    return false;
}

static void output_set(pad_t *pad, uint8_t i, int16_t duty) {
    pad->ch[i].duty_permille = duty;
    if (pad->hal->pwm_set(pad->hal->arg, i, duty) < 0) {
        pad->faults |= PAD_FAULT_INTERNAL;
    }
}

void pad_faults_clear(pad_t *pad, uint16_t mask) {
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        if (mask & (1u << i)) {
            pad->ch[i].faults = 0;
            pad->ch[i].rw_ticks = 0;
        }
    }
    if (mask & 0x8000u) {
        pad->faults = 0;
        wdog_clear(&pad->wdog, pad->hal->bus_clock_us(pad->hal->arg));
    }
}

/* Read one channel's sensors; returns sensor fault bits. Updates the measured power. */
static uint16_t sense_channel(pad_t *pad, uint8_t i) {
    const pad_hal_t *h = pad->hal;
    const pad_channel_cfg_t *cc = &pad->cfg.ch[i];
    pad_channel_t *ch = &pad->ch[i];
    uint16_t f = 0;
    const pad_adc_input_t inputs[2] = {PAD_ADC_FACE, PAD_ADC_SINK};
    int16_t *temps[2] = {&ch->face_cdegc, &ch->sink_cdegc};
    const thermistor_cfg_t *ntcs[2] = {&cc->face_ntc, &cc->sink_ntc};
    for (int k = 0; k < 2; k++) {
        const int32_t counts = h->adc_read(h->arg, i, inputs[k]);
        int16_t t = PAD_TEMP_INVALID;
        if (counts < 0 || counts > 0xFFFF) {
            pad->faults |= PAD_FAULT_INTERNAL;
        } else {
            const pad_err_t err = thermistor_adc_to_cdegc(ntcs[k], (uint16_t)counts, &t);
            if (err == PAD_ERR_SENSOR_OPEN) {
                f |= PAD_FAULT_THERMISTOR_OPEN;
                t = PAD_TEMP_INVALID;
            } else if (err == PAD_ERR_SENSOR_SHORT) {
                f |= PAD_FAULT_THERMISTOR_SHORT;
                t = PAD_TEMP_INVALID;
            } else if (err != PAD_OK) {
                pad->faults |= PAD_FAULT_INTERNAL;
                t = PAD_TEMP_INVALID;
            }
        }
        *temps[k] = t;
    }
    const int32_t ic = h->adc_read(h->arg, i, PAD_ADC_CURRENT);
    if (ic < 0) {
        pad->faults |= PAD_FAULT_INTERNAL;
        ch->current_ma = 0;
    } else {
        const float ma = (float)ic * cc->current_ma_per_count;
        ch->current_ma = (uint16_t)clampf(ma + 0.5f, 0.0f, 65535.0f);
    }
    ch->fan_rpm = h->fan_read_rpm != NULL ? h->fan_read_rpm(h->arg, i) : -1;
    /* The duty of the last tick, on the supply measured now. */
    const float v_mv = (float)ch->duty_permille * (float)pad->supply_mv / 1000.0f;
    ch->voltage_mv = (int16_t)clampf(v_mv, -32000.0f, 32000.0f);
    const float p_mw = (v_mv < 0.0f ? -v_mv : v_mv) * (float)ch->current_ma / 1000.0f;
    ch->power_mw = (uint16_t)clampf(p_mw + 0.5f, 0.0f, 65535.0f);
    return f;
}

static int16_t channel_target_cdegc(const pad_t *pad, const pad_channel_t *ch) {
    int32_t t = ch->mode == REGMAP_MODE_SETPOINT
                    ? ch->setpoint_cdegc
                    : (int32_t)pad->reference_cdegc + drive_sign(ch) * (int32_t)ch->contrast_target_ck;
    if (t < TARGET_MIN_CDEGC) {
        t = TARGET_MIN_CDEGC;
    } else if (t > TARGET_MAX_CDEGC) {
        t = TARGET_MAX_CDEGC;
    }
    return (int16_t)t;
}

/* Back-EMF in the drive direction from the two thermistors (V). */
static float channel_emf_v(const pad_channel_cfg_t *cc, const pad_channel_t *ch) {
    const float dt_k = ((float)ch->face_cdegc - (float)ch->sink_cdegc) * 0.01f;
    return (float)drive_sign(ch) * cc->seebeck_v_per_k * dt_k;
}

/* Current whose Peltier heat at the face balances what the face loses at its target: the
 * module's leak back to the sink and the face's loss to the air (reference as air proxy).
 * Joule heating is left to the PI (it helps a hot face, hurts a cold one). */
static float channel_feedforward_a(const pad_t *pad, const pad_channel_cfg_t *cc, const pad_channel_t *ch) {
    const float s = (float)drive_sign(ch);
    const float target_c = (float)ch->target_cdegc * 0.01f;
    const float q_w = s * cc->module_k_w_per_k * (target_c - (float)ch->sink_cdegc * 0.01f) +
                      s * cc->face_loss_w_per_k * (target_c - (float)pad->reference_cdegc * 0.01f);
    const float i_a = q_w / (cc->seebeck_v_per_k * (target_c + 273.15f));
    return clampf(i_a, 0.0f, cc->pi.out_max);
}

/* What the next voltage will do, from the point measured this tick when the bridge already
 * drives this way, else from the thermistors (drive.h). */
static void channel_model(const pad_t *pad, const pad_channel_cfg_t *cc, const pad_channel_t *ch,
                          drive_model_t *m) {
    m->r_nom_ohm = cc->r_ohm;
    m->r_lo_ohm = cc->r_ohm * R_LO_FACTOR;
    m->r_hi_ohm = cc->r_ohm * R_HI_FACTOR;
    const int16_t d = ch->duty_permille;
    m->from_point = d != 0 && ((d > 0) == (drive_sign(ch) > 0));
    m->v0_v = (float)(d < 0 ? -d : d) * (float)pad->supply_mv * 1e-6f;
    m->i0_a = (float)ch->current_ma * 0.001f;
    m->e_v = channel_emf_v(cc, ch);
    m->e_margin_v = 0.1f + 0.2f * (m->e_v < 0.0f ? -m->e_v : m->e_v);
}

/* Apply voltage v (drive direction) to channel i: duty, expected current, power bound. */
static void channel_drive(pad_t *pad, uint8_t i, const drive_model_t *m, float v) {
    pad_channel_t *ch = &pad->ch[i];
    const float supply_v = (float)pad->supply_mv * 0.001f;
    float duty = supply_v > 0.0f ? v / supply_v * 1000.0f : 0.0f;
    if (duty > 1000.0f) {
        duty = 1000.0f;
    }
    const int16_t duty_pm = (int16_t)duty; /* truncation: never more than planned */
    v = (float)duty_pm * supply_v * 0.001f;
    ch->drive_v = v;
    ch->expected_a = drive_current_expected_a(m, v);
    ch->predicted_w = drive_power_bound_w(m, v);
    output_set(pad, i, (int16_t)(drive_sign(ch) * duty_pm));
}

uint32_t pad_budget_mw(const pad_t *pad) {
    const float limit = (float)pad->power_limit_mw;
    float margin = limit * pad->cfg.budget_margin;
    if (margin < (float)pad->cfg.budget_margin_min_mw) {
        margin = (float)pad->cfg.budget_margin_min_mw;
    }
    return limit > margin ? (uint32_t)(limit - margin) : 0u;
}

void pad_power_limit_set_mw(pad_t *pad, uint32_t limit_mw) {
    const uint16_t old = pad->power_limit_mw;
    pad->power_limit_mw = (uint16_t)budget_clamp_mw(limit_mw);
    if (pad->power_limit_mw >= old) {
        return;
    }
    /* Scaling a module's voltage by f <= 1 scales its power by at most f (P = V (V - e) / R,
     * same plant state), so scaling every duty by limit / max(measured, predicted) keeps the
     * very next measurement under the new limit. */
    float predicted_w = 0.0f;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        predicted_w += pad->ch[i].predicted_w;
    }
    const float measured_w = (float)pad->total_power_mw * 0.001f;
    const float worst_w = predicted_w > measured_w ? predicted_w : measured_w;
    const float limit_w = (float)pad_budget_mw(pad) * 0.001f;
    if (worst_w <= limit_w) {
        return;
    }
    const float f = limit_w / worst_w;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        pad_channel_t *ch = &pad->ch[i];
        if (ch->duty_permille != 0) {
            const int16_t d = (int16_t)((float)ch->duty_permille * f);
            ch->drive_v *= f;
            ch->expected_a *= f;
            ch->predicted_w *= f;
            ch->pi.out *= f;
            if (ch->pi.integ > ch->pi.out) {
                ch->pi.integ = ch->pi.out;
            }
            output_set(pad, i, d);
        }
    }
}

void pad_tick(pad_t *pad) {
    const pad_hal_t *h = pad->hal;
    const pad_cfg_t *cfg = &pad->cfg;
    const float dt_s = (float)cfg->tick_ms * 0.001f;
    const uint32_t now_us = h->bus_clock_us(h->arg);
    pad->ticks++;

    /* 1-2. sense and protect: global */
    bool any_enabled = false;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        any_enabled = any_enabled || pad->ch[i].enable != 0u;
    }
    wdog_arm(&pad->wdog, any_enabled, now_us);
    if (wdog_check(&pad->wdog, now_us)) {
        pad->faults |= PAD_FAULT_WATCHDOG;
    }
    const int32_t sc = h->adc_read(h->arg, 0, PAD_ADC_SUPPLY);
    if (sc < 0) {
        pad->faults |= PAD_FAULT_INTERNAL;
    } else {
        pad->supply_mv = (uint16_t)clampf((float)sc * cfg->supply_mv_per_count + 0.5f, 0.0f, 65535.0f);
        if (pad->supply_mv < cfg->supply_min_mv) {
            pad->faults |= PAD_FAULT_SUPPLY_UNDERVOLTAGE;
        } else if (pad->supply_mv > cfg->supply_max_mv) {
            pad->faults |= PAD_FAULT_SUPPLY_OVERVOLTAGE;
        }
    }

    /* 1-2. sense and protect: channels */
    uint32_t total_mw = 0;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        pad_channel_t *ch = &pad->ch[i];
        const uint16_t sensor_faults = sense_channel(pad, i);
        total_mw += ch->power_mw;
        ch->faults |= safety_check_channel(cfg, i, ch, sensor_faults);
    }
    pad->total_power_mw = (uint16_t)(total_mw > 65535u ? 65535u : total_mw);
    const bool stuck = any_stuck(pad);
    const bool all_off = pad->faults != 0u || stuck;

    /* 3. control: demands in watts */
    uint32_t demand_mw[PAD_CHANNELS];
    uint16_t weight[PAD_CHANNELS];
    float err_k[PAD_CHANNELS];
    float v_cmd[PAD_CHANNELS];
    drive_model_t model[PAD_CHANNELS];
    bool driving[PAD_CHANNELS];
    const float supply_v = (float)pad->supply_mv * 0.001f;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        const pad_channel_cfg_t *cc = &cfg->ch[i];
        pad_channel_t *ch = &pad->ch[i];
        demand_mw[i] = 0;
        weight[i] = ch->priority;
        driving[i] = ch->enable != 0u && ch->faults == 0u && !all_off;
        ch->target_cdegc = ch->enable != 0u ? channel_target_cdegc(pad, ch) : PAD_TEMP_INVALID;
        if (!driving[i]) {
            channel_reset(ch);
            err_k[i] = 0.0f;
            v_cmd[i] = 0.0f;
            continue;
        }
        err_k[i] = (float)drive_sign(ch) * ((float)ch->target_cdegc - (float)ch->face_cdegc) * 0.01f;
        channel_model(pad, cc, ch, &model[i]);
        ch->ff_a = channel_feedforward_a(pad, cc, ch);
        float i_dem = ch->ff_a + ctrl_pi_step(&ch->pi, &cc->pi, err_k[i], dt_s);
        if (i_dem > cc->pi.out_max) {
            i_dem = cc->pi.out_max;
        }
        v_cmd[i] = drive_voltage_for_current_v(&model[i], i_dem);
        if (v_cmd[i] > supply_v) {
            v_cmd[i] = supply_v;
        }
        v_cmd[i] = drive_voltage_for_power_v(&model[i], cc->p_max_w, v_cmd[i]);
        demand_mw[i] = (uint32_t)(drive_power_bound_w(&model[i], v_cmd[i]) * 1000.0f + 0.999f);
    }

    /* 4. share the limit */
    uint32_t alloc_mw[PAD_CHANNELS];
    const uint32_t limit_mw = pad_budget_mw(pad);
    (void)budget_allocate_mw(demand_mw, weight, PAD_CHANNELS, limit_mw, alloc_mw);

    /* 5. actuate */
    bool any_driving = false;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        const pad_channel_cfg_t *cc = &cfg->ch[i];
        pad_channel_t *ch = &pad->ch[i];
        if (!driving[i]) {
            output_set(pad, i, 0);
            ch->state = ch->enable == 0u ? REGMAP_CHANNEL_STATE_OFF : REGMAP_CHANNEL_STATE_FAULT;
            continue;
        }
        any_driving = true;
        ch->alloc_mw = (uint16_t)alloc_mw[i];
        const float v = drive_voltage_for_power_v(&model[i], (float)alloc_mw[i] * 0.001f, v_cmd[i]);
        if (v < v_cmd[i]) {
            ctrl_pi_limit_to(&ch->pi, &cc->pi, err_k[i], drive_current_expected_a(&model[i], v) - ch->ff_a);
        }
        channel_drive(pad, i, &model[i], v);
        const float band_k = (float)cfg->holding_band_cdegk * 0.01f;
        ch->state = (err_k[i] < band_k && err_k[i] > -band_k) ? REGMAP_CHANNEL_STATE_HOLDING
                                                              : REGMAP_CHANNEL_STATE_TRACKING;
    }
    const bool close = any_driving && !stuck;
    if (close != pad->load_switch_closed) {
        if (h->load_switch_set(h->arg, close) < 0) {
            pad->faults |= PAD_FAULT_INTERNAL;
        }
        pad->load_switch_closed = close;
    }
}

void pad_poll_bus(pad_t *pad) {
    const pad_hal_t *h = pad->hal;
    uint8_t buf[64];
    for (int rounds = 0; rounds < 8; rounds++) {
        const int32_t n = h->uart_read(h->arg, buf, (uint16_t)sizeof buf);
        if (n <= 0) {
            break;
        }
        mb_server_rx(&pad->mb, buf, (size_t)n, h->bus_clock_us(h->arg));
    }
    mb_server_poll(&pad->mb, h->bus_clock_us(h->arg));
}

void pad_poll(pad_t *pad) {
    pad_poll_bus(pad);
    pad_poll_control(pad);
}

void pad_poll_control(pad_t *pad) {
    const uint32_t now_ms = pad->hal->clock_ms(pad->hal->arg);
    if ((int32_t)(now_ms - pad->next_tick_ms) >= 0) {
        pad_tick(pad);
        pad->next_tick_ms += pad->cfg.tick_ms;
        /* Far behind (a stalled port): skip ahead instead of bursting ticks. */
        if ((int32_t)(now_ms - pad->next_tick_ms) > (int32_t)(10u * pad->cfg.tick_ms)) {
            pad->next_tick_ms = now_ms + pad->cfg.tick_ms;
        }
    }
}
