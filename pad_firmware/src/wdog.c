#include "wdog.h"

void wdog_init(wdog_t *w, uint32_t timeout_ms, uint32_t now_us) {
    w->timeout_ms = timeout_ms;
    w->last_feed_us = now_us;
    w->armed = false;
    w->tripped = false;
}

void wdog_feed(wdog_t *w, uint32_t now_us) {
    w->last_feed_us = now_us;
}

void wdog_arm(wdog_t *w, bool armed, uint32_t now_us) {
    if (armed && !w->armed) {
        w->last_feed_us = now_us;
    }
    w->armed = armed;
}

void wdog_clear(wdog_t *w, uint32_t now_us) {
    w->tripped = false;
    w->last_feed_us = now_us;
}

static uint32_t elapsed_ms(const wdog_t *w, uint32_t now_us) {
    return (uint32_t)(now_us - w->last_feed_us) / 1000u;
}

bool wdog_check(wdog_t *w, uint32_t now_us) {
    if (w->armed && !w->tripped && elapsed_ms(w, now_us) >= w->timeout_ms) {
        w->tripped = true;
    }
    return w->tripped;
}

uint32_t wdog_left_ms(const wdog_t *w, uint32_t now_us) {
    if (w->tripped) {
        return 0;
    }
    if (!w->armed) {
        return w->timeout_ms;
    }
    const uint32_t e = elapsed_ms(w, now_us);
    return e >= w->timeout_ms ? 0u : w->timeout_ms - e;
}
