/* Sharing one electrical power limit between channels.
 *
 * Weighted water-filling: every channel with a demand gets min(demand, fair share), where the
 * fair share of what is left is proportional to its weight; what a satisfied channel does not
 * use is shared again among the others. Channels of weight 0 only get what the weighted ones
 * leave. Integer arithmetic, so sum(alloc) <= limit holds exactly. */
#ifndef PADFW_BUDGET_H
#define PADFW_BUDGET_H

#include <stdint.h>

#define BUDGET_MAX_CHANNELS 8u

/* demand_mw[n], weight[n] in; alloc_mw[n] out. n <= BUDGET_MAX_CHANNELS.
 * Returns the total allocated (always <= limit_mw). */
uint32_t budget_allocate_mw(const uint32_t *demand_mw, const uint16_t *weight, uint32_t n,
                            uint32_t limit_mw, uint32_t *alloc_mw);

/* The hard cap: whatever is asked, at most 10.0 W. */
#define BUDGET_HARD_LIMIT_MW 10000u
uint32_t budget_clamp_mw(uint32_t requested_mw);

#endif
