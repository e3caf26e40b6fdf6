/* Fault detection for one channel at one control tick. Pure: it reads the channel's fresh
 * measurements and the drive applied during the last tick, and returns the PAD_FAULT_* bits
 * that are present now (the caller latches them).
 *
 *   thermistor_open/short  from the ADC range (thermistor_adc_to_cdegc)
 *   face/sink_overtemp     reading above the configured limit
 *   overcurrent            current above the configured limit
 *   peltier_open           the drive should give >= 0.15 A but less than 30 % of it flows
 *   driver_stuck           more current than the drive explains: > 1.5 x expected + 0.3 A
 *                          (with the output off: any current above 0.3 A)
 *   fan_fault              tach below fan_min_rpm while the channel is enabled
 *   thermal_runaway        while tracking (|error| > 1 K) and drawing >= runaway_min_power_w:
 *                          less than runaway_min_progress toward the target per window
 *                          (after Marlin's "thermal runaway protection" watch period), or a
 *                          move of runaway_wrong_way away from it at any time in the window
 */
#ifndef PADFW_SAFETY_H
#define PADFW_SAFETY_H

#include <stdint.h>

#include "pad.h"

/* sensor_faults: bits already found while converting the NTC readings. */
uint16_t safety_check_channel(const pad_cfg_t *cfg, uint8_t ch_index, pad_channel_t *ch,
                              uint16_t sensor_faults);

#endif
