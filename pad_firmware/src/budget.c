#include "budget.h"

#include <stdbool.h>

uint32_t budget_clamp_mw(uint32_t requested_mw) {
    return requested_mw > BUDGET_HARD_LIMIT_MW ? BUDGET_HARD_LIMIT_MW : requested_mw;
}

/* One water-filling pass over the channels selected by `use_weight` (weighted) or the
 * zero-weight ones (equal shares). Returns what it allocated. */
static uint32_t fill(const uint32_t *demand_mw, const uint16_t *weight, uint32_t n,
                     uint32_t remaining_mw, uint32_t *alloc_mw, bool weighted) {
    bool done[BUDGET_MAX_CHANNELS] = {false};
    uint32_t given = 0;
    for (uint32_t i = 0; i < n; i++) {
        const bool mine = weighted ? weight[i] > 0u : weight[i] == 0u;
        done[i] = !mine || demand_mw[i] == 0u;
    }
    for (;;) {
        uint64_t total_w = 0;
        for (uint32_t i = 0; i < n; i++) {
            if (!done[i]) {
                total_w += weighted ? weight[i] : 1u;
            }
        }
        if (total_w == 0u) {
            return given;
        }
        /* Satisfy every channel whose demand fits its fair share, then recompute. */
        bool fixed_any = false;
        for (uint32_t i = 0; i < n; i++) {
            if (done[i]) {
                continue;
            }
            const uint64_t w = weighted ? weight[i] : 1u;
            const uint64_t share = (uint64_t)remaining_mw * w / total_w;
            if (demand_mw[i] <= share) {
                alloc_mw[i] = demand_mw[i];
                remaining_mw -= demand_mw[i];
                given += demand_mw[i];
                done[i] = true;
                fixed_any = true;
            }
        }
        if (fixed_any) {
            continue;
        }
        /* Nobody fits: everyone left gets exactly its (floored) share. */
        const uint32_t pool = remaining_mw;
        for (uint32_t i = 0; i < n; i++) {
            if (!done[i]) {
                const uint64_t w = weighted ? weight[i] : 1u;
                alloc_mw[i] = (uint32_t)((uint64_t)pool * w / total_w);
                given += alloc_mw[i];
                done[i] = true;
            }
        }
        return given;
    }
}

uint32_t budget_allocate_mw(const uint32_t *demand_mw, const uint16_t *weight, uint32_t n,
                            uint32_t limit_mw, uint32_t *alloc_mw) {
    if (n > BUDGET_MAX_CHANNELS) {
        n = BUDGET_MAX_CHANNELS;
    }
    for (uint32_t i = 0; i < n; i++) {
        alloc_mw[i] = 0;
    }
    const uint32_t first = fill(demand_mw, weight, n, limit_mw, alloc_mw, true);
    const uint32_t second = fill(demand_mw, weight, n, limit_mw - first, alloc_mw, false);
    return first + second;
}
