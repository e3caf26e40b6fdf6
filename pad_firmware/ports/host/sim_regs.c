/* The simulation-only register blocks (sim_regs.h). */
#include "sim_regs.h"

#include <math.h>

#define IN_SIM_END (REGMAP_IN_BLOCK_SIM_STATE_START + REGMAP_IN_BLOCK_SIM_STATE_LEN)
#define HR_SIM_END (REGMAP_HR_BLOCK_SIM_CONTROL_START + REGMAP_HR_BLOCK_SIM_CONTROL_LEN)

static uint16_t i16_word(float value, float scale) {
    float raw = value / scale;
    raw = raw > 32766.0f ? 32766.0f : (raw < -32768.0f ? -32768.0f : raw);
    return (uint16_t)((int32_t)lrintf(raw) & 0xFFFF);
}

static uint16_t u16_word(float value, float scale) {
    float raw = value / scale;
    raw = raw > 65535.0f ? 65535.0f : (raw < 0.0f ? 0.0f : raw);
    return (uint16_t)lrintf(raw);
}

static uint16_t sim_input_word(const sim_world_t *w, uint16_t addr) {
    const plant_t *pl = w->plant;
    static const sim_port_stats_t unmeasured = {0, 0, 0, 0};
    const sim_port_stats_t *st = w->stats != NULL ? w->stats : &unmeasured;
    if (addr >= REGMAP_IN_BLOCK_SIM_STATE_CH_BASE) {
        const uint16_t rel = (uint16_t)(addr - REGMAP_IN_BLOCK_SIM_STATE_CH_BASE);
        const uint8_t i = (uint8_t)(rel / REGMAP_IN_BLOCK_SIM_STATE_CH_STRIDE);
        if (i >= PLANT_CHANNELS) {
            return 0;
        }
        const plant_channel_t *c = &pl->ch[i];
        switch (rel % REGMAP_IN_BLOCK_SIM_STATE_CH_STRIDE) {
        case REGMAP_IN_CH_SIM_TRUE_FACE_TEMP_C_OFF: return i16_word(c->face_c, 0.01f);
        case REGMAP_IN_CH_SIM_TRUE_SINK_TEMP_C_OFF: return i16_word(c->sink_c, 0.01f);
        case REGMAP_IN_CH_SIM_TRUE_CURRENT_A_OFF: return i16_word(c->current_a, 0.001f);
        case REGMAP_IN_CH_SIM_TRUE_POWER_W_OFF: return u16_word(c->power_w, 0.001f);
        default: return 0;
        }
    }
    const uint32_t ms = (uint32_t)(uint64_t)(pl->time_s * 1000.0);
    switch (addr) {
    case REGMAP_IN_SIM_TIME_S: return (uint16_t)(ms >> 16);
    case REGMAP_IN_SIM_TIME_S + 1u: return (uint16_t)(ms & 0xFFFFu);
    case REGMAP_IN_SIM_TRUE_AMBIENT_C: return i16_word(pl->ambient_c, 0.01f);
    case REGMAP_IN_SIM_TRUE_BACKGROUND_C: return i16_word(pl->background_c, 0.01f);
    case REGMAP_IN_SIM_TIME_SCALE_ACTIVE: return u16_word((float)*w->time_scale, 0.1f);
    case REGMAP_IN_SIM_STACK_SIZE_B: return st->stack_size_b;
    case REGMAP_IN_SIM_STACK_PEAK_B: return st->stack_peak_b;
    case REGMAP_IN_SIM_TICK_NS: return (uint16_t)(st->tick_ns >> 16);
    case REGMAP_IN_SIM_TICK_NS + 1u: return (uint16_t)(st->tick_ns & 0xFFFFu);
    case REGMAP_IN_SIM_TICK_MAX_NS: return (uint16_t)(st->tick_max_ns >> 16);
    case REGMAP_IN_SIM_TICK_MAX_NS + 1u: return (uint16_t)(st->tick_max_ns & 0xFFFFu);
    default: return 0;
    }
}

static uint16_t sim_holding_word(const sim_world_t *w, uint16_t addr) {
    const plant_t *pl = w->plant;
    if (addr >= REGMAP_HR_BLOCK_SIM_CONTROL_CH_BASE) {
        const uint16_t rel = (uint16_t)(addr - REGMAP_HR_BLOCK_SIM_CONTROL_CH_BASE);
        const uint8_t i = (uint8_t)(rel / REGMAP_HR_BLOCK_SIM_CONTROL_CH_STRIDE);
        if (i < PLANT_CHANNELS && rel % REGMAP_HR_BLOCK_SIM_CONTROL_CH_STRIDE == REGMAP_HR_CH_SIM_INJECT_OFF) {
            return pl->ch[i].inject;
        }
        return 0;
    }
    switch (addr) {
    case REGMAP_HR_SIM_TIME_SCALE: return u16_word((float)*w->time_scale, 0.1f);
    case REGMAP_HR_SIM_AMBIENT_C: return i16_word(pl->ambient_c, 0.01f);
    case REGMAP_HR_SIM_BACKGROUND_C: return i16_word(pl->background_c, 0.01f);
    case REGMAP_HR_SIM_SUPPLY_V: return u16_word(pl->supply_v, 0.001f);
    default: return 0;
    }
}

pad_err_t sim_regs_read(const sim_world_t *w, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out) {
    const uint32_t end = (uint32_t)addr + count;
    if (table == MB_TABLE_INPUT && addr >= REGMAP_IN_BLOCK_SIM_STATE_START && end <= IN_SIM_END) {
        for (uint16_t k = 0; k < count; k++) {
            out[k] = sim_input_word(w, (uint16_t)(addr + k));
        }
        return PAD_OK;
    }
    if (table == MB_TABLE_HOLDING && addr >= REGMAP_HR_BLOCK_SIM_CONTROL_START && end <= HR_SIM_END) {
        for (uint16_t k = 0; k < count; k++) {
            out[k] = sim_holding_word(w, (uint16_t)(addr + k));
        }
        return PAD_OK;
    }
    return PAD_ERR_MB_ILLEGAL_ADDRESS;
}

static pad_err_t sim_check(uint16_t addr, uint16_t v) {
    if (addr >= REGMAP_HR_BLOCK_SIM_CONTROL_CH_BASE) {
        const uint16_t rel = (uint16_t)(addr - REGMAP_HR_BLOCK_SIM_CONTROL_CH_BASE);
        if (rel / REGMAP_HR_BLOCK_SIM_CONTROL_CH_STRIDE >= PLANT_CHANNELS ||
            rel % REGMAP_HR_BLOCK_SIM_CONTROL_CH_STRIDE != REGMAP_HR_CH_SIM_INJECT_OFF) {
            return PAD_ERR_MB_ILLEGAL_ADDRESS;
        }
        return v <= REGMAP_HR_CH_SIM_INJECT_RAW_MAX ? PAD_OK : PAD_ERR_MB_ILLEGAL_VALUE;
    }
    const int32_t sv = (int16_t)v;
    switch (addr) {
    case REGMAP_HR_SIM_TIME_SCALE:
        return v >= REGMAP_HR_SIM_TIME_SCALE_RAW_MIN && v <= REGMAP_HR_SIM_TIME_SCALE_RAW_MAX ? PAD_OK
                                                                                             : PAD_ERR_MB_ILLEGAL_VALUE;
    case REGMAP_HR_SIM_AMBIENT_C:
        return sv >= REGMAP_HR_SIM_AMBIENT_C_RAW_MIN && sv <= REGMAP_HR_SIM_AMBIENT_C_RAW_MAX ? PAD_OK
                                                                                            : PAD_ERR_MB_ILLEGAL_VALUE;
    case REGMAP_HR_SIM_BACKGROUND_C:
        return sv >= REGMAP_HR_SIM_BACKGROUND_C_RAW_MIN && sv <= REGMAP_HR_SIM_BACKGROUND_C_RAW_MAX
                   ? PAD_OK
                   : PAD_ERR_MB_ILLEGAL_VALUE;
    case REGMAP_HR_SIM_SUPPLY_V:
        return v <= REGMAP_HR_SIM_SUPPLY_V_RAW_MAX ? PAD_OK : PAD_ERR_MB_ILLEGAL_VALUE;
    default: return PAD_ERR_MB_ILLEGAL_ADDRESS;
    }
}

pad_err_t sim_regs_write(const sim_world_t *w, uint16_t addr, uint16_t count, const uint16_t *values) {
    if (addr < REGMAP_HR_BLOCK_SIM_CONTROL_START || (uint32_t)addr + count > HR_SIM_END) {
        return PAD_ERR_MB_ILLEGAL_ADDRESS;
    }
    const pad_err_t err = pad_regs_check_all(addr, count, values, sim_check);
    if (err != PAD_OK) {
        return err;
    }
    plant_t *pl = w->plant;
    for (uint16_t k = 0; k < count; k++) {
        const uint16_t a = (uint16_t)(addr + k);
        const uint16_t v = values[k];
        if (a >= REGMAP_HR_BLOCK_SIM_CONTROL_CH_BASE) {
            const uint8_t i = (uint8_t)((a - REGMAP_HR_BLOCK_SIM_CONTROL_CH_BASE) / REGMAP_HR_BLOCK_SIM_CONTROL_CH_STRIDE);
            pl->ch[i].inject = v;
            continue;
        }
        switch (a) {
        case REGMAP_HR_SIM_TIME_SCALE: *w->time_scale = (double)v * 0.1; break;
        case REGMAP_HR_SIM_AMBIENT_C: pl->ambient_c = (float)(int16_t)v * 0.01f; break;
        case REGMAP_HR_SIM_BACKGROUND_C: pl->background_c = (float)(int16_t)v * 0.01f; break;
        case REGMAP_HR_SIM_SUPPLY_V: pl->supply_v = (float)v * 0.001f; break;
        default: break;
        }
    }
    return PAD_OK;
}
