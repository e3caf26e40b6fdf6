/* The pad firmware: four Peltier marker channels, a 10 W power cap, latched safety, a heartbeat
 * watchdog and the Modbus RTU server, on top of a pad_hal_t.
 *
 * The caller owns the pad_t (no heap): pad_init() once, then pad_poll() as often as possible
 * (it services the UART every call and runs one control tick when tick_ms has passed).
 *
 * One control tick (pad_tick):
 *   1. sense:   supply, per channel face/sink NTC, module current, fan tach. Measured power
 *               = |duty x supply| x current of the duty applied by the previous tick.
 *   2. protect: latch faults (pad_safety_check); a latched fault zeroes the output in this tick.
 *   3. control: target = setpoint, or reference +/- contrast; per channel a feedforward current
 *               (the current whose Peltier heat balances the module's leak and the face's loss
 *               at the target) plus a PI on the face error (amperes).
 *   4. share:   each demand's power bound (drive.h, from the operating point just measured)
 *               -> weighted water-filling under min(power_limit, 10 W) minus the margin
 *               -> the largest voltage whose bound fits the share -> duty.
 *   5. actuate: pwm_set per channel, load switch.
 */
#ifndef PADFW_PAD_H
#define PADFW_PAD_H

#include <stdbool.h>
#include <stdint.h>

#include "ctrl_pi.h"
#include "mb_server.h"
#include "pad_err.h"
#include "pad_hal.h"
#include "regmap.h"
#include "thermistor.h"
#include "wdog.h"

#define PAD_CHANNELS REGMAP_CHANNELS
#define PAD_TEMP_INVALID ((int16_t)REGMAP_IN_CH_FACE_TEMP_C_INVALID)

/* Per channel: the hardware behind it (module, sensors) and its limits. */
typedef struct pad_channel_cfg {
    thermistor_cfg_t face_ntc;
    thermistor_cfg_t sink_ntc;
    float r_ohm;                 /* module electrical resistance, nominal at 25 degC */
    float seebeck_v_per_k;       /* module Seebeck coefficient */
    float current_ma_per_count;  /* current-sense scale */
    float module_k_w_per_k;      /* module thermal conductance (feedforward) */
    float face_loss_w_per_k;     /* face to air, convection + radiation (feedforward) */
    float p_max_w;               /* this channel never gets more, whatever the budget */
    ctrl_pi_cfg_t pi;            /* error in K, output in A (out_max = current ceiling) */
    float overcurrent_a;         /* latch overcurrent above this */
    int16_t face_max_cdegc;      /* latch face_overtemp above this */
    int16_t sink_max_cdegc;      /* latch sink_overtemp above this */
    uint16_t fan_min_rpm;        /* latch fan_fault below this while enabled (0: no fan) */
    float runaway_min_power_w;   /* runaway watch runs only while drawing at least this */
} pad_channel_cfg_t;

typedef struct pad_cfg {
    pad_channel_cfg_t ch[PAD_CHANNELS];
    uint32_t baud;               /* for RTU frame timing */
    uint32_t tick_ms;            /* control period */
    float supply_mv_per_count;
    uint16_t supply_min_mv;      /* latch supply_undervoltage below */
    uint16_t supply_max_mv;      /* latch supply_overvoltage above */
    float budget_margin;         /* fraction of the limit held back for model error ... */
    uint16_t budget_margin_min_mw; /* ... but at least this: current-ADC noise x voltage */
    uint16_t runaway_window_ticks;
    int16_t runaway_min_progress_cdegk; /* progress toward the target required per window */
    int16_t runaway_wrong_way_cdegk;    /* movement away from the target that trips at once */
    int16_t holding_band_cdegk;         /* |error| below this: state holding */
} pad_cfg_t;

/* The tland pad: ch0 a 40x40 mm module under the 10 cm ArUco plate, ch1..3 20x20 mm modules
 * under the 4 cm blobs (parameters and their sources in src/pad_cfg.c). */
void pad_cfg_default(pad_cfg_t *cfg);

typedef struct pad_channel {
    /* holding registers (raw) */
    uint16_t enable;
    uint16_t mode;
    int16_t setpoint_cdegc;
    int16_t contrast_target_ck;
    uint16_t polarity;
    uint16_t priority;
    /* sensed at the last tick */
    int16_t face_cdegc; /* PAD_TEMP_INVALID when the sensor faulted */
    int16_t sink_cdegc;
    uint16_t current_ma;
    int16_t voltage_mv;
    uint16_t power_mw;
    int32_t fan_rpm;
    /* decided at the last tick */
    int16_t target_cdegc;
    int16_t duty_permille;
    uint16_t alloc_mw;
    float drive_v;      /* applied module voltage (>= 0, in the drive direction) */
    float expected_a;   /* current the applied drive should give at the next tick */
    float predicted_w;  /* upper bound of the power of the drive applied (drive.h) */
    uint16_t faults;    /* latched channel faults (PAD_FAULT_*) */
    uint8_t state;      /* REGMAP_CHANNEL_STATE_* */
    ctrl_pi_t pi;
    float ff_a;              /* feedforward current of the last tick */
    uint16_t rw_ticks;       /* runaway watch: ticks in the current window */
    int16_t rw_start_cdegc;  /* runaway watch: face at the start of the window */
} pad_channel_t;

typedef struct pad {
    const pad_hal_t *hal;
    pad_cfg_t cfg;
    pad_channel_t ch[PAD_CHANNELS];
    /* global holding registers */
    uint16_t heartbeat;
    uint16_t power_limit_mw; /* already clamped to 10 W */
    int16_t reference_cdegc;
    uint16_t watchdog_timeout_ms;
    uint16_t heartbeat_count;
    /* global state */
    uint16_t faults;         /* latched global faults (watchdog, supply, internal) */
    uint16_t supply_mv;
    uint16_t total_power_mw;
    bool load_switch_closed;
    uint32_t ticks;
    uint32_t next_tick_ms;
    uint32_t boot_ms;
    uint16_t reset_reason;
    wdog_t wdog;
    mb_server_t mb;
    mb_regs_ops_t mb_ops;
    mb_ident_t ident;
} pad_t;

/* cfg is copied. Outputs start off, all channels disabled. */
pad_err_t pad_init(pad_t *pad, const pad_hal_t *hal, const pad_cfg_t *cfg);

/* Service the UART and run a control tick when one is due. */
void pad_poll(pad_t *pad);

/* Service the UART only (bytes, frame timing, replies). */
void pad_poll_bus(pad_t *pad);

/* Run the control tick if one is due (pad_poll = pad_poll_bus + pad_poll_control). */
void pad_poll_control(pad_t *pad);

/* One control tick now (pad_poll calls it on schedule; tests call it directly). */
void pad_tick(pad_t *pad);

/* Register access, the same path Modbus uses (mb_regs_ops_t contract). */
pad_err_t pad_regs_read(pad_t *pad, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out);
pad_err_t pad_regs_write(pad_t *pad, uint16_t addr, uint16_t count, const uint16_t *values);
/* All-or-nothing validation of a multi-register write: ``check`` is called for each word; the
 * first PAD_ERR_MB_ILLEGAL_ADDRESS (02) is returned at once, else any other error (03), else OK.
 * Shared by the core's holding block and a port's extension blocks (ext_write). */
pad_err_t pad_regs_check_all(uint16_t addr, uint16_t count, const uint16_t *values,
                             pad_err_t (*check)(uint16_t addr, uint16_t value));

/* Set the power limit (mW, clamped to 10 W). A lower limit takes effect at once: outputs are
 * scaled down before this returns, so no later measurement exceeds it. */
void pad_power_limit_set_mw(pad_t *pad, uint32_t limit_mw);

/* The power the budget may hand out under the limit in force (limit minus margin). */
uint32_t pad_budget_mw(const pad_t *pad);

/* Clear latched faults: bit n clears channel n, bit 15 the global faults. */
void pad_faults_clear(pad_t *pad, uint16_t mask);

/* Faults a channel shows in its register: its own plus the global ones. */
uint16_t pad_channel_faults(const pad_t *pad, uint8_t ch);

/* Global faults plus the union of the channels'. */
uint16_t pad_faults_all(const pad_t *pad);

#endif
