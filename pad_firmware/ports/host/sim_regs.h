/* The simulation-only register blocks (registers.toml: sim_state, sim_control), shared by the
 * two ports that run the core on the plant model: padfw-sim (ports/host/) and the QEMU board
 * (ports/qemu_mps2/). The core forwards addresses it does not own to the HAL's ext hooks; a
 * port's hooks call these with its world. */
#ifndef PADFW_SIM_REGS_H
#define PADFW_SIM_REGS_H

#include <stdint.h>

#include "pad.h"
#include "plant.h"

/* Figures only an emulated MCU can give (0 where a port does not measure them). */
typedef struct sim_port_stats {
    uint16_t stack_size_b;
    uint16_t stack_peak_b;  /* high-water mark since boot */
    uint32_t tick_ns;       /* duration of the last control tick */
    uint32_t tick_max_ns;
} sim_port_stats_t;

typedef struct sim_world {
    plant_t *plant;
    double *time_scale;             /* simulated seconds per real second */
    const sim_port_stats_t *stats;  /* NULL: not measured, the registers read 0 */
} sim_world_t;

/* mb_regs_ops_t contract: PAD_ERR_MB_ILLEGAL_ADDRESS outside the sim blocks, writes are
 * all-or-nothing. */
pad_err_t sim_regs_read(const sim_world_t *w, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out);
pad_err_t sim_regs_write(const sim_world_t *w, uint16_t addr, uint16_t count, const uint16_t *values);

#endif
