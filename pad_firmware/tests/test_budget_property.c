/* Property test of the power cap: random setpoints, modes, polarities, limits, priorities,
 * reference and ambient temperatures for several simulated hours on the plant model. At every
 * control tick the firmware's measured total electrical power must not exceed the limit in
 * force, and the plant's true power must stay under it too. Plus the allocator alone on
 * random demands: sum <= limit, no channel above its demand, weights respected. */
#include <stdlib.h>

#include "budget.h"
#include "host_hal.h"
#include "test_util.h"

static uint32_t rng = 2463534242u;
static uint32_t rnd(void) {
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return rng;
}
static int32_t rr(int32_t lo, int32_t hi) {
    return lo + (int32_t)(rnd() % (uint32_t)(hi - lo + 1));
}

static void allocator_properties(void) {
    for (int trial = 0; trial < 200000; trial++) {
        uint32_t demand[4], alloc[4];
        uint16_t weight[4];
        for (int i = 0; i < 4; i++) {
            demand[i] = (uint32_t)rr(0, 12000);
            weight[i] = (uint16_t)(rr(0, 3) == 0 ? 0 : rr(1, 1000));
        }
        const uint32_t limit = (uint32_t)rr(0, 10000);
        const uint32_t total = budget_allocate_mw(demand, weight, 4, limit, alloc);
        uint32_t sum = 0, dsum = 0;
        for (int i = 0; i < 4; i++) {
            CHECK(alloc[i] <= demand[i]);
            sum += alloc[i];
            dsum += demand[i];
        }
        CHECK(sum == total && sum <= limit);
        /* Work-conserving: if demand exceeds the limit, (nearly) all of it is handed out. */
        if (dsum >= limit) {
            CHECK(limit - sum <= 8u);
        } else {
            CHECK(sum == dsum);
        }
        /* Two weighted, unsatisfied channels get shares in their weight ratio (+-1 mW). */
        for (int a = 0; a < 4; a++) {
            for (int b = 0; b < 4; b++) {
                if (a != b && weight[a] && weight[b] && alloc[a] < demand[a] && alloc[b] < demand[b]) {
                    const int64_t lhs = (int64_t)alloc[a] * weight[b];
                    const int64_t rhs = (int64_t)alloc[b] * weight[a];
                    CHECK(llabs(lhs - rhs) <= (int64_t)weight[a] + weight[b]);
                }
            }
        }
    }
    CHECK(budget_clamp_mw(50000) == 10000u && budget_clamp_mw(3000) == 3000u);
}

static host_t h;

static void w(unsigned addr, unsigned value) {
    const uint16_t v = (uint16_t)value;
    CHECK(pad_regs_write(&h.pad, (uint16_t)addr, 1, &v) == PAD_OK);
}

static void cap_holds_under_random_commands(uint32_t seed, double hours) {
    host_init(&h, (float)rr(-15, 40), seed, -1, false);
    for (uint8_t i = 0; i < 4; i++) {
        w(REGMAP_HR_CH_ENABLE(i), 1);
    }
    const uint32_t ticks = (uint32_t)(hours * 36000.0);
    uint32_t next = 0, over = 0, near = 0;
    uint16_t max_mw = 0;
    float max_true_excess_w = -100.0f;
    for (uint32_t k = 0; k < ticks; k++) {
        if (k == next) {
            for (int n = rr(1, 5); n > 0; n--) {
                const uint8_t i = (uint8_t)rr(0, 3);
                switch (rr(0, 9)) {
                case 0: w(REGMAP_HR_CH_ENABLE(i), (uint16_t)rr(0, 1)); break;
                case 1: w(REGMAP_HR_CH_MODE(i), (uint16_t)rr(0, 1)); break;
                case 2: w(REGMAP_HR_CH_SETPOINT_C(i), (uint16_t)(int16_t)rr(-2000, 6500)); break;
                case 3: w(REGMAP_HR_CH_CONTRAST_TARGET_K(i), (uint16_t)rr(0, 3000)); break;
                case 4: w(REGMAP_HR_CH_POLARITY(i), (uint16_t)rr(0, 1)); break;
                case 5: w(REGMAP_HR_CH_PRIORITY(i), (uint16_t)rr(0, 1000)); break;
                case 6: w(REGMAP_HR_POWER_LIMIT_W, (uint16_t)(rr(0, 2) == 0 ? rr(0, 600) : rr(0, 65535))); break; /* small limits: noise vs margin */
                case 7: w(REGMAP_HR_REFERENCE_TEMP_C, (uint16_t)(int16_t)rr(-2000, 4500)); break;
                case 8: h.plant.ambient_c = (float)rr(-20, 45); break;
                default: w(REGMAP_HR_CLEAR_FAULTS, 0xFFFF); break;
                }
            }
            next = k + (uint32_t)rr(1, 400);
        }
        const uint16_t limit_before = h.pad.power_limit_mw;
        host_advance(&h, 0.1);
        if (k % 10u == 0u) {
            w(REGMAP_HR_HEARTBEAT, (uint16_t)k);
        }
        const uint16_t limit = h.pad.power_limit_mw < limit_before ? h.pad.power_limit_mw : limit_before;
        CHECK(h.pad.power_limit_mw <= 10000u);
        if (h.pad.total_power_mw > limit) {
            over++;
            if (over < 5u) {
                fprintf(stderr, "tick %u: measured %u mW > limit %u mW\n", k, h.pad.total_power_mw, limit);
            }
        }
        near += h.pad.total_power_mw + 300u > limit && limit > 0u;
        max_mw = h.pad.total_power_mw > max_mw ? h.pad.total_power_mw : max_mw;
        const float excess = plant_total_power_w(&h.plant) - (float)limit * 0.001f;
        max_true_excess_w = excess > max_true_excess_w ? excess : max_true_excess_w;
    }
    printf("seed %u: %.1f h, max measured %u mW, %u ticks within 0.3 W of the limit, max true excess %.3f W\n", seed,
           hours, max_mw, near, (double)max_true_excess_w);
    CHECK(over == 0u);
    CHECK(max_mw <= 10000u);
    CHECK(max_true_excess_w <= 0.0f);
    CHECK(near > 100u); /* the test must actually push against the cap */
}

int main(void) {
    allocator_properties();
    cap_holds_under_random_commands(1, 2.0);
    cap_holds_under_random_commands(2, 1.0);
    cap_holds_under_random_commands(3, 1.0);
    cap_holds_under_random_commands(4, 1.0);
    TEST_END();
}
