/* The host port: pad_hal_t on top of the plant model and a file descriptor for the UART.
 *
 * Clocks: clock_ms is the plant's simulated time. bus_clock_us is real time (CLOCK_MONOTONIC)
 * when the port faces a real master (padfw-sim), or simulated time in lockstep runs (tests,
 * padfw-bench), so the heartbeat watchdog and RTU timing follow whoever talks to the pad. */
#ifndef PADFW_HOST_HAL_H
#define PADFW_HOST_HAL_H

#include <stdbool.h>
#include <stdint.h>

#include "pad.h"
#include "plant.h"
#include "sim_regs.h"

#define HOST_PLANT_STEP_S 0.01

typedef struct host {
    plant_t plant;
    pad_t pad;
    pad_hal_t hal;
    int uart_fd;            /* -1: no UART */
    bool realtime_bus;
    double time_scale;      /* simulated seconds per real second (padfw-sim) */
    uint32_t baud;
    bool emulate_line;      /* delay replies by their (and their request's) time on the wire */
    uint32_t rx_since_tx;   /* bytes received since the last reply, for emulate_line */
    uint64_t bus_t0_ns;
    int32_t hal_fail_ch;    /* tests: pwm_set on this channel fails (-1: never) */
    sim_world_t world;      /* the sim-only registers' view of plant and time_scale */
} host_t;

/* Build plant, HAL and firmware. uart_fd may be -1. Returns pad_init's result. */
pad_err_t host_init(host_t *h, float ambient_c, uint32_t seed, int uart_fd, bool realtime_bus);

/* Advance simulated time by dt_s in plant steps of HOST_PLANT_STEP_S, running every control
 * tick that falls due (the bus is not serviced; call pad_poll_bus for that). */
void host_advance(host_t *h, double dt_s);

#endif
