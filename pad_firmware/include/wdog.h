/* Heartbeat watchdog on the bus clock (microseconds, wrapping).
 *
 * Armed while any channel is enabled. Any heartbeat write feeds it. When it expires it trips
 * and stays tripped until wdog_clear(). Wrap-safe for gaps below 2^31 us (35 min); it is checked
 * every control tick, far more often. */
#ifndef PADFW_WDOG_H
#define PADFW_WDOG_H

#include <stdbool.h>
#include <stdint.h>

typedef struct wdog {
    uint32_t timeout_ms;
    uint32_t last_feed_us;
    bool armed;
    bool tripped;
} wdog_t;

void wdog_init(wdog_t *w, uint32_t timeout_ms, uint32_t now_us);
void wdog_feed(wdog_t *w, uint32_t now_us);
/* Arm or disarm; arming restarts the timeout. */
void wdog_arm(wdog_t *w, bool armed, uint32_t now_us);
void wdog_clear(wdog_t *w, uint32_t now_us);
/* Returns true when the watchdog is (now) tripped. */
bool wdog_check(wdog_t *w, uint32_t now_us);
/* Milliseconds left (timeout when not armed, 0 when tripped). */
uint32_t wdog_left_ms(const wdog_t *w, uint32_t now_us);

#endif
