/* padfw-bench: the firmware on the plant model in lockstep (simulated bus clock), measuring
 *   1. cold start: 20 C ambient, all four markers to +10 K contrast (hot), time until every
 *      true face is within 0.25 K of its target, overshoot after; against a physical bound;
 *   2. the power cap over >= 1 simulated hour of random commands;
 *   3. fault reaction per injected fault, in control ticks.
 * Prints one JSON object on stdout. `padfw-bench [--hours H] [--seed S]`.
 *
 * The bound. Same plant, ideal sensing, and an ideal source per channel holding a constant
 * electrical power P_i from t = 0, sum P_i = 10.0 W (the cap). t_i(P) = time for face i to
 * reach its threshold; the bound is the smallest T with sum_i P_i(T) <= 10 W, where P_i(T) is
 * the least constant power that gets channel i there by T (two nested bisections): every
 * marker finishes together at T. Face heating is concave in electrical power (Qh ~ S Th
 * sqrt(P/R) + P/2 at small dT), so spreading power evenly over time is what a fixed energy
 * budget does best; a controller that must also stop without overshoot can only be slower. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host_hal.h"

#define TICK_S 0.1
#define CONTRAST_K 10.0f
#define BAND_K 0.25f

static host_t g_host;

static void write_reg(host_t *h, uint16_t addr, uint16_t value) {
    const pad_err_t err = pad_regs_write(&h->pad, addr, 1, &value);
    if (err != PAD_OK) {
        fprintf(stderr, "padfw-bench: write %04x=%u failed: %s\n", addr, value, pad_strerror(err));
        exit(1);
    }
}

static void enable_all_hot(host_t *h, float reference_c) {
    write_reg(h, REGMAP_HR_REFERENCE_TEMP_C, (uint16_t)(int16_t)lrintf(reference_c * 100.0f));
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        write_reg(h, (uint16_t)REGMAP_HR_CH_MODE(i), REGMAP_MODE_CONTRAST);
        write_reg(h, (uint16_t)REGMAP_HR_CH_CONTRAST_TARGET_K(i), (uint16_t)lrintf(CONTRAST_K * 100.0f));
        write_reg(h, (uint16_t)REGMAP_HR_CH_POLARITY(i), REGMAP_POLARITY_HOT);
        write_reg(h, (uint16_t)REGMAP_HR_CH_ENABLE(i), 1);
    }
}

/* Advance one control period, with a heartbeat every second of (simulated) bus time. */
static void run_tick(host_t *h, bool heartbeat) {
    host_advance(h, TICK_S);
    if (heartbeat && h->pad.ticks % 10u == 0u) {
        write_reg(h, REGMAP_HR_HEARTBEAT, (uint16_t)h->pad.ticks);
    }
}

/* ---- 1. cold start --------------------------------------------------------------------- */
static double time_to_threshold(uint8_t ch, float p_w, double t_max_s, float threshold_c) {
    static plant_t pl;
    plant_init(&pl, 20.0f, 1);
    pl.noise = false;
    pl.ch[ch].ideal_power_w = p_w;
    while (pl.time_s < t_max_s) {
        plant_step(&pl, 0.02f);
        if (pl.ch[ch].face_c >= threshold_c) {
            return pl.time_s;
        }
    }
    return INFINITY;
}

static float least_power_for(uint8_t ch, double t_s, float threshold_c) {
    float lo = 0.0f, hi = 10.0f;
    if (!isfinite(time_to_threshold(ch, hi, t_s, threshold_c))) {
        return INFINITY;
    }
    for (int k = 0; k < 22; k++) {
        const float mid = 0.5f * (lo + hi);
        if (isfinite(time_to_threshold(ch, mid, t_s, threshold_c))) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    return hi;
}

static double cold_start_bound_s(float threshold_c, float *split_w) {
    double lo = 1.0, hi = 600.0;
    for (int k = 0; k < 24; k++) {
        const double mid = 0.5 * (lo + hi);
        float sum = 0.0f;
        for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
            sum += least_power_for(i, mid, threshold_c);
        }
        if (sum <= 10.0f) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        split_w[i] = least_power_for(i, hi, threshold_c);
    }
    return hi;
}

static void bench_cold_start(void) {
    host_t *h = &g_host;
    host_init(h, 20.0f, 7, -1, false);
    enable_all_hot(h, 20.0f);
    const float target_c = 20.0f + CONTRAST_K;
    double t_reach[PAD_CHANNELS] = {-1, -1, -1, -1};
    double t_all = -1.0;
    float overshoot_k = 0.0f;
    float max_w = 0.0f;
    float energy_j = 0.0f;
    while (h->plant.time_s < 600.0) {
        run_tick(h, true);
        bool all = true;
        for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
            const float face = h->plant.ch[i].face_c;
            if (t_reach[i] < 0.0 && face >= target_c - BAND_K) {
                t_reach[i] = h->plant.time_s;
            }
            all = all && t_reach[i] >= 0.0;
            if (face - target_c > overshoot_k) {
                overshoot_k = face - target_c;
            }
        }
        if (t_all < 0.0 && all) {
            t_all = h->plant.time_s;
        }
        const float w = plant_total_power_w(&h->plant);
        max_w = w > max_w ? w : max_w;
        if (t_all < 0.0) {
            energy_j += w * (float)TICK_S;
        }
    }
    float split[PAD_CHANNELS];
    const double bound = cold_start_bound_s(target_c - BAND_K, split);
    float hold_w = 0.0f;
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        hold_w += h->plant.ch[i].power_w;
    }
    printf("\"cold_start\": {\"ambient_c\": 20.0, \"contrast_k\": %.1f, \"band_k\": %.2f, \"time_s\": %.1f, "
           "\"bound_s\": %.1f, \"ratio\": %.3f, \"overshoot_k\": %.3f, \"per_channel_s\": [%.1f, %.1f, %.1f, %.1f], "
           "\"bound_split_w\": [%.2f, %.2f, %.2f, %.2f], \"max_power_w\": %.3f, \"energy_j\": %.0f, "
           "\"holding_power_w\": %.3f}",
           (double)CONTRAST_K, (double)BAND_K, t_all, bound, t_all / bound, (double)overshoot_k, t_reach[0],
           t_reach[1], t_reach[2], t_reach[3], (double)split[0], (double)split[1], (double)split[2],
           (double)split[3], (double)max_w, (double)energy_j, (double)hold_w);
}

/* ---- 2. power cap under random commands ----------------------------------------------- */
static uint32_t g_rng = 12345;
static uint32_t rnd(void) {
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return g_rng;
}
static int32_t rnd_range(int32_t lo, int32_t hi) {
    return lo + (int32_t)(rnd() % (uint32_t)(hi - lo + 1));
}

static void random_command(host_t *h) {
    const uint8_t i = (uint8_t)rnd_range(0, PAD_CHANNELS - 1);
    switch (rnd_range(0, 9)) {
    case 0: write_reg(h, (uint16_t)REGMAP_HR_CH_ENABLE(i), (uint16_t)rnd_range(0, 1)); break;
    case 1: write_reg(h, (uint16_t)REGMAP_HR_CH_MODE(i), (uint16_t)rnd_range(0, 1)); break;
    case 2: write_reg(h, (uint16_t)REGMAP_HR_CH_SETPOINT_C(i), (uint16_t)(int16_t)rnd_range(-2000, 6500)); break;
    case 3: write_reg(h, (uint16_t)REGMAP_HR_CH_CONTRAST_TARGET_K(i), (uint16_t)rnd_range(0, 3000)); break;
    case 4: write_reg(h, (uint16_t)REGMAP_HR_CH_POLARITY(i), (uint16_t)rnd_range(0, 1)); break;
    case 5: write_reg(h, (uint16_t)REGMAP_HR_CH_PRIORITY(i), (uint16_t)rnd_range(0, 1000)); break;
    case 6: write_reg(h, REGMAP_HR_POWER_LIMIT_W, (uint16_t)rnd_range(0, 65535)); break;
    case 7: write_reg(h, REGMAP_HR_REFERENCE_TEMP_C, (uint16_t)(int16_t)rnd_range(-2000, 4500)); break;
    case 8: h->plant.ambient_c = (float)rnd_range(-20, 45); break;
    default: write_reg(h, REGMAP_HR_CLEAR_FAULTS, 0xFFFF); break;
    }
}

static void bench_cap(double hours) {
    host_t *h = &g_host;
    host_init(h, 20.0f, 99, -1, false);
    enable_all_hot(h, 20.0f);
    const uint64_t ticks = (uint64_t)(hours * 3600.0 / TICK_S);
    uint32_t max_mw = 0, violations = 0, limited_ticks = 0;
    float max_true_over_limit_w = -1e9f, max_true_w = 0.0f;
    uint32_t commands = 0;
    uint32_t next_cmd = 1;
    for (uint64_t k = 0; k < ticks; k++) {
        if (k == next_cmd) {
            const int burst = rnd_range(1, 4);
            for (int b = 0; b < burst; b++) {
                random_command(h);
                commands++;
            }
            next_cmd = (uint32_t)k + (uint32_t)rnd_range(5, 300);
        }
        const uint16_t limit_before = h->pad.power_limit_mw;
        run_tick(h, true);
        const uint16_t limit = h->pad.power_limit_mw < limit_before ? h->pad.power_limit_mw : limit_before;
        if (h->pad.total_power_mw > limit) {
            violations++;
            if (getenv("PADFW_BENCH_DEBUG") != NULL) {
                fprintf(stderr, "tick %llu: measured %u > limit %u (before %u)", (unsigned long long)k,
                        h->pad.total_power_mw, limit, limit_before);
                for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
                    fprintf(stderr, " | ch%u P=%u alloc=%u d=%d pol=%u", i, h->pad.ch[i].power_mw, h->pad.ch[i].alloc_mw,
                            h->pad.ch[i].duty_permille, h->pad.ch[i].polarity);
                }
                fprintf(stderr, "\n");
            }
        }
        if (h->pad.total_power_mw + 500u > limit) {
            limited_ticks++;
        }
        max_mw = h->pad.total_power_mw > max_mw ? h->pad.total_power_mw : max_mw;
        const float tw = plant_total_power_w(&h->plant);
        max_true_w = tw > max_true_w ? tw : max_true_w;
        const float over = tw - (float)limit * 0.001f;
        max_true_over_limit_w = over > max_true_over_limit_w ? over : max_true_over_limit_w;
    }
    printf("\"cap\": {\"sim_hours\": %.2f, \"ticks\": %llu, \"commands\": %u, \"max_measured_total_w\": %.3f, "
           "\"max_true_total_w\": %.3f, \"violations\": %u, \"max_true_minus_limit_w\": %.3f, "
           "\"ticks_near_limit\": %u}",
           hours, (unsigned long long)ticks, commands, (double)max_mw * 0.001, (double)max_true_w, violations,
           (double)max_true_over_limit_w, limited_ticks);
}

/* ---- 3. fault reaction ---------------------------------------------------------------- */
typedef struct fault_case {
    const char *name;
    uint16_t inject;   /* sim fault bits, 0 for the non-injection cases */
    uint16_t expect;   /* PAD_FAULT_* bit that must latch */
    int kind;          /* 0 inject, 1 stop heartbeats, 2 supply drop */
} fault_case_t;

static const fault_case_t CASES[] = {
    {"face_sensor_open", PAD_SIM_FAULT_FACE_SENSOR_OPEN, PAD_FAULT_THERMISTOR_OPEN, 0},
    {"face_sensor_short", PAD_SIM_FAULT_FACE_SENSOR_SHORT, PAD_FAULT_THERMISTOR_SHORT, 0},
    {"sink_sensor_open", PAD_SIM_FAULT_SINK_SENSOR_OPEN, PAD_FAULT_THERMISTOR_OPEN, 0},
    {"sink_sensor_short", PAD_SIM_FAULT_SINK_SENSOR_SHORT, PAD_FAULT_THERMISTOR_SHORT, 0},
    {"peltier_open", PAD_SIM_FAULT_PELTIER_OPEN, PAD_FAULT_PELTIER_OPEN, 0},
    {"driver_stuck", PAD_SIM_FAULT_DRIVER_STUCK, PAD_FAULT_DRIVER_STUCK, 0},
    {"fan_failure", PAD_SIM_FAULT_FAN_FAILURE, PAD_FAULT_FAN_FAULT, 0},
    {"face_sensor_detached", PAD_SIM_FAULT_FACE_SENSOR_DETACHED, PAD_FAULT_THERMAL_RUNAWAY, 0},
    {"peltier_reversed", PAD_SIM_FAULT_PELTIER_REVERSED, PAD_FAULT_THERMAL_RUNAWAY, 0},
    {"heartbeat_lost", 0, PAD_FAULT_WATCHDOG, 1},
    {"supply_undervoltage", 0, PAD_FAULT_SUPPLY_UNDERVOLTAGE, 2},
};

static void bench_faults(void) {
    printf("\"faults\": [");
    const size_t n = sizeof CASES / sizeof CASES[0];
    for (size_t c = 0; c < n; c++) {
        const fault_case_t *fc = &CASES[c];
        host_t *h = &g_host;
        host_init(h, 20.0f, (uint32_t)(11 + c), -1, false);
        enable_all_hot(h, 20.0f);
        /* Warm up; inject at a cold start for the runaway cases (high drive), else holding. */
        const double warm_s = fc->expect == PAD_FAULT_THERMAL_RUNAWAY ? 2.0 : 120.0;
        while (h->plant.time_s < warm_s) {
            run_tick(h, true);
        }
        const uint8_t ch = 0;
        const uint32_t t0 = h->pad.ticks;
        bool heartbeat = true;
        if (fc->kind == 0) {
            h->plant.ch[ch].inject = fc->inject;
        } else if (fc->kind == 1) {
            heartbeat = false;
        } else {
            h->plant.supply_v = 9.0f;
        }
        uint32_t base = t0;
        if (fc->kind == 1) {
            /* The watchdog cannot react before its timeout: count from the expiry. */
            base = t0 + h->pad.watchdog_timeout_ms / 100u;
        }
        long reaction = -1;
        for (int k = 0; k < 3000 && reaction < 0; k++) {
            run_tick(h, heartbeat);
            const bool bit = (pad_channel_faults(&h->pad, ch) & fc->expect) != 0u;
            bool off = true;
            for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
                /* The plant's current follows the bridge at once; a stuck bridge only stops
                 * when the load switch opens. */
                const bool stuck = (h->plant.ch[i].inject & PLANT_INJECT_DRIVER_STUCK) != 0u;
                const bool this_off = h->plant.ch[i].duty_permille == 0 && (!stuck || !h->plant.load_switch_closed);
                if (i == ch || fc->kind != 0 || fc->inject == PAD_SIM_FAULT_DRIVER_STUCK) {
                    off = off && this_off;
                }
            }
            if (bit && off) {
                reaction = (long)h->pad.ticks - (long)base;
            }
        }
        printf("%s{\"fault\": \"%s\", \"channel\": %d, \"bit\": %u, \"reaction_ticks\": %ld}", c ? ", " : "",
               fc->name, fc->kind == 0 ? ch : -1, (unsigned)fc->expect, reaction);
    }
    printf("]");
}

int main(int argc, char **argv) {
    double hours = 1.0;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (strcmp(argv[i], "--hours") == 0) {
            hours = strtod(argv[i + 1], NULL);
        } else if (strcmp(argv[i], "--seed") == 0) {
            g_rng = (uint32_t)strtoul(argv[i + 1], NULL, 10) | 1u;
        }
    }
    printf("{\"tick_ms\": 100, ");
    bench_cold_start();
    printf(", ");
    bench_cap(hours);
    printf(", ");
    bench_faults();
    printf("}\n");
    return 0;
}
