/* NTC 10k B3950 on a 10k divider, 12-bit: golden table from the beta equation in double
 * precision (python: r = 10e3 c / (4095 - c); 1 / (1/298.15 + ln(r/10e3)/3950) - 273.15). */
#include <stdlib.h>

#include "test_util.h"
#include "thermistor.h"

static const struct {
    uint16_t counts;
    int16_t cdegc;
} GOLDEN[] = {
    {60, 16380},  {200, 11112}, {500, 7716},   {1000, 5280},  {1500, 3787},  {2048, 2499},
    {2500, 1522}, {3000, 392},  {3500, -1017}, {3800, -2322}, {4000, -4064}, {4040, -4802},
};

int main(void) {
    const thermistor_cfg_t cfg = THERMISTOR_CFG_10K_B3950;
    for (size_t i = 0; i < sizeof GOLDEN / sizeof GOLDEN[0]; i++) {
        int16_t t = 0;
        CHECK(thermistor_adc_to_cdegc(&cfg, GOLDEN[i].counts, &t) == PAD_OK);
        CHECK_MSG(abs(t - GOLDEN[i].cdegc) <= 2, "counts %u: got %d, want %d", GOLDEN[i].counts, t, GOLDEN[i].cdegc);
    }
    /* Monotonic: more counts (more resistance) is colder. */
    int16_t prev = 32767;
    for (uint16_t c = 41; c < 4050; c++) {
        int16_t t = 0;
        CHECK(thermistor_adc_to_cdegc(&cfg, c, &t) == PAD_OK);
        CHECK(t <= prev);
        prev = t;
    }
    int16_t t = 1234;
    CHECK(thermistor_adc_to_cdegc(&cfg, 4095, &t) == PAD_ERR_SENSOR_OPEN);
    CHECK(thermistor_adc_to_cdegc(&cfg, 4050, &t) == PAD_ERR_SENSOR_OPEN);
    CHECK(thermistor_adc_to_cdegc(&cfg, 0, &t) == PAD_ERR_SENSOR_SHORT);
    CHECK(thermistor_adc_to_cdegc(&cfg, 40, &t) == PAD_ERR_SENSOR_SHORT);
    CHECK(t == 1234); /* untouched on error */
    CHECK(thermistor_adc_to_cdegc(NULL, 2000, &t) == PAD_ERR_INVALID_ARG);
    /* Round trip through the simulator's inverse. */
    for (int c = -30; c <= 90; c += 10) {
        const float counts = thermistor_degc_to_adc(&cfg, (float)c);
        CHECK(thermistor_adc_to_cdegc(&cfg, (uint16_t)(counts + 0.5f), &t) == PAD_OK);
        CHECK_MSG(abs(t - c * 100) <= 15, "%d degC -> %d", c, t);
    }
    TEST_END();
}
