/* Every fault path: the bit latches, the output is zero within two control ticks, the fault
 * stays latched after its cause goes away, clearing works, and a persisting cause re-latches. */
#include <math.h>

#include "fake_hal.h"
#include "host_hal.h"
#include "test_util.h"

static host_t h;

static void w(unsigned addr, unsigned value) {
    const uint16_t v = (uint16_t)value;
    CHECK(pad_regs_write(&h.pad, (uint16_t)addr, 1, &v) == PAD_OK);
}

static void ticks(int n, bool heartbeat) {
    for (int k = 0; k < n; k++) {
        host_advance(&h, 0.1);
        if (heartbeat && h.pad.ticks % 10u == 0u) {
            w(REGMAP_HR_HEARTBEAT, 1);
        }
    }
}

/* Four channels holding +10 K after 60 s. */
static void start(uint32_t seed) {
    host_init(&h, 20.0f, seed, -1, false);
    for (uint8_t i = 0; i < 4; i++) {
        w(REGMAP_HR_CH_ENABLE(i), 1);
    }
    ticks(600, true);
    for (uint8_t i = 0; i < 4; i++) {
        CHECK(h.pad.ch[i].faults == 0u && h.pad.ch[i].duty_permille != 0);
    }
}

static bool channel_off(uint8_t ch) {
    return h.pad.ch[ch].duty_permille == 0 && h.plant.ch[ch].duty_permille == 0;
}

static void injected(const char *name, uint16_t inject, uint16_t bit, int max_ticks) {
    start(5);
    const uint8_t ch = 2;
    h.plant.ch[ch].inject = inject;
    int t = 0;
    while (t < max_ticks && !((pad_channel_faults(&h.pad, ch) & bit) && channel_off(ch))) {
        ticks(1, true);
        t++;
    }
    CHECK_MSG(t < max_ticks, "%s: bit %#x not latched with output off within %d ticks", name, bit, max_ticks);
    CHECK(h.pad.ch[ch].state == REGMAP_CHANNEL_STATE_FAULT);
    /* Other channels keep running (channel faults are local; a stuck driver is not). */
    if (bit != PAD_FAULT_DRIVER_STUCK) {
        CHECK(h.pad.ch[0].duty_permille != 0 && h.pad.ch[0].faults == 0u);
    } else {
        CHECK(!h.plant.load_switch_closed);
    }
    /* Latched: repairing the hardware does not clear it. */
    h.plant.ch[ch].inject = 0;
    ticks(5, true);
    CHECK(pad_channel_faults(&h.pad, ch) & bit);
    /* Clearing another channel does nothing; clearing this one resumes it. */
    w(REGMAP_HR_CLEAR_FAULTS, 1u << ((ch + 1u) % 4u));
    CHECK(pad_channel_faults(&h.pad, ch) & bit);
    w(REGMAP_HR_CLEAR_FAULTS, 1u << ch);
    ticks(5, true);
    CHECK_MSG(h.pad.ch[ch].faults == 0u && h.pad.ch[ch].duty_permille != 0, "%s: channel did not resume", name);
    printf("%-22s latched in %d tick(s)\n", name, t);
}

static void persisting_fault_relatches(void) {
    start(6);
    h.plant.ch[1].inject = PLANT_INJECT_SINK_SENSOR_OPEN;
    ticks(2, true);
    CHECK(h.pad.ch[1].faults & PAD_FAULT_THERMISTOR_OPEN);
    w(REGMAP_HR_CLEAR_FAULTS, 0xFFFF);
    CHECK(h.pad.ch[1].faults == 0u);
    ticks(1, true);
    CHECK((h.pad.ch[1].faults & PAD_FAULT_THERMISTOR_OPEN) && channel_off(1));
}

static void overtemp(void) {
    start(7);
    h.plant.ch[0].face_c = 75.0f;
    h.plant.ch[0].ntc_face_c = 75.0f;
    ticks(1, true);
    CHECK((h.pad.ch[0].faults & PAD_FAULT_FACE_OVERTEMP) && channel_off(0));
    h.plant.ch[3].sink_c = 72.0f;
    h.plant.ch[3].ntc_sink_c = 72.0f;
    ticks(1, true);
    CHECK((h.pad.ch[3].faults & PAD_FAULT_SINK_OVERTEMP) && channel_off(3));
}

static void supply_faults_stop_everything(void) {
    start(8);
    h.plant.supply_v = 9.0f;
    ticks(1, true);
    CHECK(h.pad.faults & PAD_FAULT_SUPPLY_UNDERVOLTAGE);
    for (uint8_t i = 0; i < 4; i++) {
        CHECK(channel_off(i) && (pad_channel_faults(&h.pad, i) & PAD_FAULT_SUPPLY_UNDERVOLTAGE));
    }
    h.plant.supply_v = 15.5f;
    w(REGMAP_HR_CLEAR_FAULTS, 0x8000);
    ticks(1, true);
    CHECK(h.pad.faults & PAD_FAULT_SUPPLY_OVERVOLTAGE);
    h.plant.supply_v = 12.0f;
    w(REGMAP_HR_CLEAR_FAULTS, 0x8000);
    ticks(3, true);
    CHECK(h.pad.faults == 0u && h.pad.ch[0].duty_permille != 0);
}

static void watchdog(void) {
    start(9);
    /* Heartbeats stop: trips at 3 s (30 ticks), all outputs off. */
    int t = 0;
    while (t < 60 && !(h.pad.faults & PAD_FAULT_WATCHDOG)) {
        ticks(1, false);
        t++;
    }
    CHECK_MSG(t >= 28 && t <= 31, "watchdog tripped after %d ticks", t);
    for (uint8_t i = 0; i < 4; i++) {
        CHECK(channel_off(i));
    }
    uint16_t fw_state = 0;
    CHECK(pad_regs_read(&h.pad, MB_TABLE_INPUT, REGMAP_IN_FW_STATE, 1, &fw_state) == PAD_OK);
    CHECK(fw_state == REGMAP_FW_STATE_FAULT);
    /* A heartbeat alone does not clear a latched trip; clearing does. */
    w(REGMAP_HR_HEARTBEAT, 5);
    ticks(2, false);
    CHECK(h.pad.faults & PAD_FAULT_WATCHDOG);
    w(REGMAP_HR_CLEAR_FAULTS, 0x8000);
    ticks(3, true);
    CHECK(h.pad.faults == 0u && h.pad.ch[0].duty_permille != 0);
    /* Not armed while no channel is enabled. */
    for (uint8_t i = 0; i < 4; i++) {
        w(REGMAP_HR_CH_ENABLE(i), 0);
    }
    ticks(100, false);
    CHECK(h.pad.faults == 0u);
}

static void hal_failure_is_internal(void) {
    start(10);
    h.hal_fail_ch = 1;
    ticks(1, true);
    CHECK(h.pad.faults & PAD_FAULT_INTERNAL);
    ticks(1, true);
    CHECK(channel_off(0) && channel_off(3));
}

static void overcurrent_on_fake_hal(void) {
    fake_hal_t f;
    pad_hal_t hal;
    static pad_t pad;
    pad_cfg_t cfg;
    fake_hal_init(&f, &hal);
    pad_cfg_default(&cfg);
    CHECK(pad_init(&pad, &hal, &cfg) == PAD_OK);
    const uint16_t one = 1;
    CHECK(pad_regs_write(&pad, REGMAP_HR_CH_ENABLE(0), 1, &one) == PAD_OK);
    f.now_ms += 100;
    pad_tick(&pad);
    CHECK(pad.ch[0].faults == 0u && f.duty[0] > 0);
    f.adc[0][PAD_ADC_CURRENT] = 2600; /* 5.2 A > 4.0 A */
    f.now_ms += 100;
    pad_tick(&pad);
    CHECK((pad.ch[0].faults & PAD_FAULT_OVERCURRENT) && f.duty[0] == 0);
    /* Current with the output off: the driver is stuck; the load switch opens. */
    f.adc[0][PAD_ADC_CURRENT] = 400;
    pad_faults_clear(&pad, 0x1);
    const uint16_t zero = 0;
    CHECK(pad_regs_write(&pad, REGMAP_HR_CH_ENABLE(0), 1, &zero) == PAD_OK);
    f.now_ms += 100;
    pad_tick(&pad);
    CHECK((pad.ch[0].faults & PAD_FAULT_DRIVER_STUCK) && !f.load_switch);
    /* Open and short thermistors. */
    f.adc[1][PAD_ADC_FACE] = 4095;
    f.adc[2][PAD_ADC_SINK] = 3;
    f.now_ms += 100;
    pad_tick(&pad);
    CHECK(pad.ch[1].faults & PAD_FAULT_THERMISTOR_OPEN);
    CHECK(pad.ch[2].faults & PAD_FAULT_THERMISTOR_SHORT);
    CHECK(pad.ch[1].face_cdegc == PAD_TEMP_INVALID);
}

int main(void) {
    injected("face_sensor_open", PLANT_INJECT_FACE_SENSOR_OPEN, PAD_FAULT_THERMISTOR_OPEN, 2);
    injected("face_sensor_short", PLANT_INJECT_FACE_SENSOR_SHORT, PAD_FAULT_THERMISTOR_SHORT, 2);
    injected("sink_sensor_open", PLANT_INJECT_SINK_SENSOR_OPEN, PAD_FAULT_THERMISTOR_OPEN, 2);
    injected("sink_sensor_short", PLANT_INJECT_SINK_SENSOR_SHORT, PAD_FAULT_THERMISTOR_SHORT, 2);
    injected("peltier_open", PLANT_INJECT_PELTIER_OPEN, PAD_FAULT_PELTIER_OPEN, 2);
    injected("driver_stuck", PLANT_INJECT_DRIVER_STUCK, PAD_FAULT_DRIVER_STUCK, 2);
    injected("fan_failure", PLANT_INJECT_FAN_FAILURE, PAD_FAULT_FAN_FAULT, 2);
    /* Runaway needs its watch window (30 s); the reversed module trips on moving the wrong way. */
    injected("face_sensor_detached", PLANT_INJECT_FACE_SENSOR_DETACHED, PAD_FAULT_THERMAL_RUNAWAY, 1200);
    injected("peltier_reversed", PLANT_INJECT_PELTIER_REVERSED, PAD_FAULT_THERMAL_RUNAWAY, 1200);
    persisting_fault_relatches();
    overtemp();
    supply_faults_stop_everything();
    watchdog();
    hal_failure_is_internal();
    overcurrent_on_fake_hal();
    TEST_END();
}
