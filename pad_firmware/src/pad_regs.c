/* The register map (regmap.h, generated from protocol/registers.toml) on top of pad_t. */
#include "pad.h"

#include "pad_version.h"

#define IN_STATUS_END (REGMAP_IN_BLOCK_STATUS_START + REGMAP_IN_BLOCK_STATUS_LEN)
#define IN_INFO_END (REGMAP_IN_BLOCK_INFO_START + REGMAP_IN_BLOCK_INFO_LEN)
#define HR_CONFIG_END (REGMAP_HR_BLOCK_CONFIG_START + REGMAP_HR_BLOCK_CONFIG_LEN)
#define CLEAR_GLOBAL_BIT 0x8000u
#define CLEAR_VALID_MASK (CLEAR_GLOBAL_BIT | ((1u << PAD_CHANNELS) - 1u))

static bool in_range(uint32_t addr, uint32_t count, uint32_t start, uint32_t end) {
    return addr >= start && addr + count <= end;
}

static uint16_t u16_of(int32_t v) {
    return (uint16_t)(v & 0xFFFF);
}

static uint16_t status_word(const pad_t *pad, uint16_t addr) {
    if (addr >= REGMAP_IN_BLOCK_STATUS_CH_BASE) {
        const uint16_t rel = (uint16_t)(addr - REGMAP_IN_BLOCK_STATUS_CH_BASE);
        const uint8_t i = (uint8_t)(rel / REGMAP_IN_BLOCK_STATUS_CH_STRIDE);
        if (i >= PAD_CHANNELS) {
            return 0;
        }
        const pad_channel_t *ch = &pad->ch[i];
        switch (rel % REGMAP_IN_BLOCK_STATUS_CH_STRIDE) {
        case REGMAP_IN_CH_FACE_TEMP_C_OFF: return u16_of(ch->face_cdegc);
        case REGMAP_IN_CH_SINK_TEMP_C_OFF: return u16_of(ch->sink_cdegc);
        case REGMAP_IN_CH_TARGET_TEMP_C_OFF: return u16_of(ch->target_cdegc);
        case REGMAP_IN_CH_CONTRAST_K_OFF:
            return ch->face_cdegc == PAD_TEMP_INVALID
                       ? (uint16_t)REGMAP_IN_CH_CONTRAST_K_INVALID
                       : u16_of((int32_t)ch->face_cdegc - pad->reference_cdegc);
        case REGMAP_IN_CH_DUTY_PERMILLE_OFF: return u16_of(ch->duty_permille);
        case REGMAP_IN_CH_CURRENT_A_OFF: return ch->current_ma;
        case REGMAP_IN_CH_VOLTAGE_V_OFF: return u16_of(ch->voltage_mv);
        case REGMAP_IN_CH_POWER_W_OFF: return ch->power_mw;
        case REGMAP_IN_CH_POWER_ALLOC_W_OFF: return ch->alloc_mw;
        case REGMAP_IN_CH_FAULTS_OFF: return pad_channel_faults(pad, i);
        case REGMAP_IN_CH_STATE_OFF: return ch->state;
        default: return 0;
        }
    }
    const uint32_t uptime_s = (pad->hal->clock_ms(pad->hal->arg) - pad->boot_ms) / 1000u;
    const uint32_t now_us = pad->hal->bus_clock_us(pad->hal->arg);
    switch (addr) {
    case REGMAP_IN_FW_STATE: {
        const uint16_t all = pad_faults_all(pad);
        bool any = false;
        for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
            any = any || pad->ch[i].enable != 0u;
        }
        if (pad->faults != 0u || (all & PAD_FAULT_DRIVER_STUCK)) {
            return REGMAP_FW_STATE_FAULT;
        }
        return any ? REGMAP_FW_STATE_ACTIVE : REGMAP_FW_STATE_IDLE;
    }
    case REGMAP_IN_FAULTS: return pad_faults_all(pad);
    case REGMAP_IN_TOTAL_POWER_W: return pad->total_power_mw;
    case REGMAP_IN_POWER_LIMIT_ACTIVE_W: return pad->power_limit_mw;
    case REGMAP_IN_SUPPLY_V: return pad->supply_mv;
    case REGMAP_IN_UPTIME_S: return (uint16_t)(uptime_s >> 16);
    case REGMAP_IN_UPTIME_S + 1u: return (uint16_t)(uptime_s & 0xFFFFu);
    case REGMAP_IN_CONTROL_TICKS: return (uint16_t)(pad->ticks >> 16);
    case REGMAP_IN_CONTROL_TICKS + 1u: return (uint16_t)(pad->ticks & 0xFFFFu);
    case REGMAP_IN_WATCHDOG_LEFT_S: return (uint16_t)wdog_left_ms(&pad->wdog, now_us);
    case REGMAP_IN_HEARTBEAT_COUNT: return pad->heartbeat_count;
    default: return 0;
    }
}

static uint16_t info_word(const pad_t *pad, uint16_t addr) {
    switch (addr) {
    case REGMAP_IN_FW_VERSION_MAJOR: return PAD_FW_VERSION_MAJOR;
    case REGMAP_IN_FW_VERSION_MINOR: return PAD_FW_VERSION_MINOR;
    case REGMAP_IN_FW_VERSION_PATCH: return PAD_FW_VERSION_PATCH;
    case REGMAP_IN_REGMAP_VERSION: return REGMAP_VERSION;
    case REGMAP_IN_CHANNEL_COUNT: return PAD_CHANNELS;
    case REGMAP_IN_RESET_REASON: return pad->reset_reason;
    case REGMAP_IN_UNIT_ADDRESS_ACTIVE: return pad->mb.unit;
    case REGMAP_IN_HAS_SIM_BLOCKS: return pad->hal->ext_read != NULL ? 1u : 0u;
    case REGMAP_IN_BUS_FRAMES_OK: return pad->mb.cnt.frames_ok;
    case REGMAP_IN_BUS_CRC_ERRORS: return pad->mb.rtu.cnt.crc_errors;
    case REGMAP_IN_BUS_GARBAGE: return pad->mb.rtu.cnt.garbage;
    case REGMAP_IN_BUS_EXCEPTIONS: return pad->mb.cnt.exceptions;
    case REGMAP_IN_BUS_BROADCASTS: return pad->mb.cnt.broadcasts;
    case REGMAP_IN_BUS_OTHER_UNIT: return pad->mb.cnt.other_unit;
    default: return 0;
    }
}

static uint16_t holding_word(const pad_t *pad, uint16_t addr) {
    if (addr >= REGMAP_HR_BLOCK_CONFIG_CH_BASE) {
        const uint16_t rel = (uint16_t)(addr - REGMAP_HR_BLOCK_CONFIG_CH_BASE);
        const uint8_t i = (uint8_t)(rel / REGMAP_HR_BLOCK_CONFIG_CH_STRIDE);
        if (i >= PAD_CHANNELS) {
            return 0;
        }
        const pad_channel_t *ch = &pad->ch[i];
        switch (rel % REGMAP_HR_BLOCK_CONFIG_CH_STRIDE) {
        case REGMAP_HR_CH_ENABLE_OFF: return ch->enable;
        case REGMAP_HR_CH_MODE_OFF: return ch->mode;
        case REGMAP_HR_CH_SETPOINT_C_OFF: return u16_of(ch->setpoint_cdegc);
        case REGMAP_HR_CH_CONTRAST_TARGET_K_OFF: return u16_of(ch->contrast_target_ck);
        case REGMAP_HR_CH_POLARITY_OFF: return ch->polarity;
        case REGMAP_HR_CH_PRIORITY_OFF: return ch->priority;
        default: return 0;
        }
    }
    switch (addr) {
    case REGMAP_HR_HEARTBEAT: return pad->heartbeat;
    case REGMAP_HR_POWER_LIMIT_W: return pad->power_limit_mw;
    case REGMAP_HR_REFERENCE_TEMP_C: return u16_of(pad->reference_cdegc);
    case REGMAP_HR_WATCHDOG_TIMEOUT_S: return pad->watchdog_timeout_ms;
    case REGMAP_HR_CLEAR_FAULTS: return 0;
    case REGMAP_HR_UNIT_ADDRESS: return pad->mb.next_unit;
    default: return 0;
    }
}

pad_err_t pad_regs_read(pad_t *pad, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out) {
    if (table == MB_TABLE_INPUT && in_range(addr, count, REGMAP_IN_BLOCK_STATUS_START, IN_STATUS_END)) {
        for (uint16_t k = 0; k < count; k++) {
            out[k] = status_word(pad, (uint16_t)(addr + k));
        }
        return PAD_OK;
    }
    if (table == MB_TABLE_INPUT && in_range(addr, count, REGMAP_IN_BLOCK_INFO_START, IN_INFO_END)) {
        for (uint16_t k = 0; k < count; k++) {
            out[k] = info_word(pad, (uint16_t)(addr + k));
        }
        return PAD_OK;
    }
    if (table == MB_TABLE_HOLDING && in_range(addr, count, REGMAP_HR_BLOCK_CONFIG_START, HR_CONFIG_END)) {
        for (uint16_t k = 0; k < count; k++) {
            out[k] = holding_word(pad, (uint16_t)(addr + k));
        }
        return PAD_OK;
    }
    if (pad->hal->ext_read != NULL) {
        return pad->hal->ext_read(pad->hal->arg, table, addr, count, out);
    }
    return PAD_ERR_MB_ILLEGAL_ADDRESS;
}

static bool raw_ok_i16(uint16_t raw, int32_t lo, int32_t hi) {
    const int32_t v = (int16_t)raw;
    return v >= lo && v <= hi;
}

static bool raw_ok_u16(uint16_t raw, uint32_t lo, uint32_t hi) {
    return raw >= lo && raw <= hi;
}

/* Check one word: PAD_OK, 02 (not writable) or 03 (out of range). */
static pad_err_t holding_check(uint16_t addr, uint16_t v) {
    if (addr >= REGMAP_HR_BLOCK_CONFIG_CH_BASE) {
        const uint16_t rel = (uint16_t)(addr - REGMAP_HR_BLOCK_CONFIG_CH_BASE);
        if (rel / REGMAP_HR_BLOCK_CONFIG_CH_STRIDE >= PAD_CHANNELS) {
            return PAD_ERR_MB_ILLEGAL_ADDRESS;
        }
        bool ok;
        switch (rel % REGMAP_HR_BLOCK_CONFIG_CH_STRIDE) {
        case REGMAP_HR_CH_ENABLE_OFF: ok = raw_ok_u16(v, REGMAP_HR_CH_ENABLE_RAW_MIN, REGMAP_HR_CH_ENABLE_RAW_MAX); break;
        case REGMAP_HR_CH_MODE_OFF: ok = raw_ok_u16(v, REGMAP_HR_CH_MODE_RAW_MIN, REGMAP_HR_CH_MODE_RAW_MAX); break;
        case REGMAP_HR_CH_SETPOINT_C_OFF:
            ok = raw_ok_i16(v, REGMAP_HR_CH_SETPOINT_C_RAW_MIN, REGMAP_HR_CH_SETPOINT_C_RAW_MAX);
            break;
        case REGMAP_HR_CH_CONTRAST_TARGET_K_OFF:
            ok = raw_ok_i16(v, REGMAP_HR_CH_CONTRAST_TARGET_K_RAW_MIN, REGMAP_HR_CH_CONTRAST_TARGET_K_RAW_MAX);
            break;
        case REGMAP_HR_CH_POLARITY_OFF:
            ok = raw_ok_u16(v, REGMAP_HR_CH_POLARITY_RAW_MIN, REGMAP_HR_CH_POLARITY_RAW_MAX);
            break;
        case REGMAP_HR_CH_PRIORITY_OFF:
            ok = raw_ok_u16(v, REGMAP_HR_CH_PRIORITY_RAW_MIN, REGMAP_HR_CH_PRIORITY_RAW_MAX);
            break;
        default: return PAD_ERR_MB_ILLEGAL_ADDRESS;
        }
        return ok ? PAD_OK : PAD_ERR_MB_ILLEGAL_VALUE;
    }
    bool ok;
    switch (addr) {
    case REGMAP_HR_HEARTBEAT: ok = true; break;
    case REGMAP_HR_POWER_LIMIT_W:
        ok = raw_ok_u16(v, REGMAP_HR_POWER_LIMIT_W_RAW_MIN, REGMAP_HR_POWER_LIMIT_W_RAW_MAX);
        break;
    case REGMAP_HR_REFERENCE_TEMP_C:
        ok = raw_ok_i16(v, REGMAP_HR_REFERENCE_TEMP_C_RAW_MIN, REGMAP_HR_REFERENCE_TEMP_C_RAW_MAX);
        break;
    case REGMAP_HR_WATCHDOG_TIMEOUT_S:
        ok = raw_ok_u16(v, REGMAP_HR_WATCHDOG_TIMEOUT_S_RAW_MIN, REGMAP_HR_WATCHDOG_TIMEOUT_S_RAW_MAX);
        break;
    case REGMAP_HR_CLEAR_FAULTS: ok = (v & ~CLEAR_VALID_MASK) == 0u || v == 0xFFFFu; break;
    case REGMAP_HR_UNIT_ADDRESS:
        ok = raw_ok_u16(v, REGMAP_HR_UNIT_ADDRESS_RAW_MIN, REGMAP_HR_UNIT_ADDRESS_RAW_MAX);
        break;
    default: return PAD_ERR_MB_ILLEGAL_ADDRESS;
    }
    return ok ? PAD_OK : PAD_ERR_MB_ILLEGAL_VALUE;
}

static void holding_apply(pad_t *pad, uint16_t addr, uint16_t v) {
    const uint32_t now_us = pad->hal->bus_clock_us(pad->hal->arg);
    if (addr >= REGMAP_HR_BLOCK_CONFIG_CH_BASE) {
        const uint16_t rel = (uint16_t)(addr - REGMAP_HR_BLOCK_CONFIG_CH_BASE);
        const uint8_t i = (uint8_t)(rel / REGMAP_HR_BLOCK_CONFIG_CH_STRIDE);
        pad_channel_t *ch = &pad->ch[i];
        switch (rel % REGMAP_HR_BLOCK_CONFIG_CH_STRIDE) {
        case REGMAP_HR_CH_ENABLE_OFF:
            ch->enable = v;
            if (v == 0u && ch->duty_permille != 0) {
                /* Off means off now, not at the next tick. */
                ch->duty_permille = 0;
                ch->predicted_w = 0.0f;
                ch->expected_a = 0.0f;
                if (pad->hal->pwm_set(pad->hal->arg, i, 0) < 0) {
                    pad->faults |= PAD_FAULT_INTERNAL;
                }
            }
            break;
        case REGMAP_HR_CH_MODE_OFF: ch->mode = v; break;
        case REGMAP_HR_CH_SETPOINT_C_OFF: ch->setpoint_cdegc = (int16_t)v; break;
        case REGMAP_HR_CH_CONTRAST_TARGET_K_OFF: ch->contrast_target_ck = (int16_t)v; break;
        case REGMAP_HR_CH_POLARITY_OFF:
            if (ch->polarity != v) {
                /* Reversing the bridge with the integrator of the other direction is wrong;
                 * start the channel from zero drive. */
                ch->polarity = v;
                ctrl_pi_reset(&ch->pi);
                ch->rw_ticks = 0;
            }
            break;
        case REGMAP_HR_CH_PRIORITY_OFF: ch->priority = v; break;
        default: break;
        }
        return;
    }
    switch (addr) {
    case REGMAP_HR_HEARTBEAT:
        pad->heartbeat = v;
        pad->heartbeat_count++;
        wdog_feed(&pad->wdog, now_us);
        break;
    case REGMAP_HR_POWER_LIMIT_W: pad_power_limit_set_mw(pad, v); break;
    case REGMAP_HR_REFERENCE_TEMP_C: pad->reference_cdegc = (int16_t)v; break;
    case REGMAP_HR_WATCHDOG_TIMEOUT_S:
        pad->watchdog_timeout_ms = v;
        pad->wdog.timeout_ms = v;
        break;
    case REGMAP_HR_CLEAR_FAULTS: pad_faults_clear(pad, v); break;
    case REGMAP_HR_UNIT_ADDRESS: (void)mb_server_set_unit(&pad->mb, (uint8_t)v); break;
    default: break;
    }
}

pad_err_t pad_regs_check_all(uint16_t addr, uint16_t count, const uint16_t *values,
                             pad_err_t (*check)(uint16_t addr, uint16_t value)) {
    pad_err_t worst = PAD_OK;
    for (uint16_t k = 0; k < count; k++) {
        const pad_err_t err = check((uint16_t)(addr + k), values[k]);
        if (err == PAD_ERR_MB_ILLEGAL_ADDRESS) {
            return err;
        }
        if (err != PAD_OK) {
            worst = err;
        }
    }
    return worst;
}

pad_err_t pad_regs_write(pad_t *pad, uint16_t addr, uint16_t count, const uint16_t *values) {
    if (!in_range(addr, count, REGMAP_HR_BLOCK_CONFIG_START, HR_CONFIG_END)) {
        if (pad->hal->ext_write != NULL) {
            return pad->hal->ext_write(pad->hal->arg, addr, count, values);
        }
        return PAD_ERR_MB_ILLEGAL_ADDRESS;
    }
    /* All or nothing: every word is checked before any is applied. 02 wins over 03. */
    const pad_err_t err = pad_regs_check_all(addr, count, values, holding_check);
    if (err != PAD_OK) {
        return err;
    }
    for (uint16_t k = 0; k < count; k++) {
        holding_apply(pad, (uint16_t)(addr + k), values[k]);
    }
    return PAD_OK;
}
