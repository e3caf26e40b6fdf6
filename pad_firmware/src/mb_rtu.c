#include "mb_rtu.h"

#include "crc16.h"

uint32_t mb_rtu_t35_us(uint32_t baud) {
    if (baud == 0u || baud > 19200u) {
        return 1750u;
    }
    return (uint32_t)(35ull * 1000000ull * 11ull / 10ull / baud);
}

uint32_t mb_rtu_t15_us(uint32_t baud) {
    if (baud == 0u || baud > 19200u) {
        return 750u;
    }
    return (uint32_t)(15ull * 1000000ull * 11ull / 10ull / baud);
}

void mb_rtu_init(mb_rtu_t *rtu, uint32_t baud, mb_rtu_frame_cb on_frame, void *ctx) {
    rtu->len = 0;
    rtu->overflow = false;
    rtu->gap_error = false;
    rtu->last_rx_us = 0;
    rtu->t15_us = mb_rtu_t15_us(baud);
    rtu->t35_us = mb_rtu_t35_us(baud);
    rtu->on_frame = on_frame;
    rtu->ctx = ctx;
    rtu->cnt.crc_errors = 0;
    rtu->cnt.garbage = 0;
}

static bool crc_ok(const uint8_t *adu, size_t len) {
    if (len < MB_RTU_ADU_MIN) {
        return false;
    }
    const uint16_t crc = crc16_modbus(adu, len - 2u);
    return adu[len - 2u] == (uint8_t)(crc & 0xFFu) && adu[len - 1u] == (uint8_t)(crc >> 8);
}

size_t mb_rtu_request_len(const uint8_t *adu, size_t avail) {
    if (avail < 2u) {
        return 0;
    }
    switch (adu[1]) {
    case 0x03:
    case 0x04:
    case 0x06:
    case 0x08:
        return 8;
    case 0x10:
        return avail >= 7u ? 9u + adu[6] : 0u;
    case 0x2B:
        return 7;
    default:
        return 0;
    }
}

/* A whole silence-delimited buffer: deliver it, or split merged requests, or count it. */
static void finish(mb_rtu_t *rtu) {
    const uint8_t *p = rtu->buf;
    size_t left = rtu->len;
    const bool spoiled = rtu->overflow || rtu->gap_error;
    rtu->len = 0;
    rtu->overflow = false;
    rtu->gap_error = false;
    if (spoiled || left < MB_RTU_ADU_MIN) {
        rtu->cnt.garbage++;
        return;
    }
    while (left > 0u) {
        if (crc_ok(p, left)) {
            rtu->on_frame(rtu->ctx, p, left);
            return;
        }
        const size_t want = mb_rtu_request_len(p, left);
        if (want < MB_RTU_ADU_MIN || want >= left || !crc_ok(p, want)) {
            if (left < MB_RTU_ADU_MIN) {
                rtu->cnt.garbage++;
            } else {
                rtu->cnt.crc_errors++;
            }
            return;
        }
        rtu->on_frame(rtu->ctx, p, want);
        p += want;
        left -= want;
    }
}

void mb_rtu_poll(mb_rtu_t *rtu, uint32_t now_us) {
    if ((rtu->len > 0u || rtu->overflow) && (uint32_t)(now_us - rtu->last_rx_us) >= rtu->t35_us) {
        finish(rtu);
    }
}

uint32_t mb_rtu_pending_us(const mb_rtu_t *rtu, uint32_t now_us) {
    if (rtu->len == 0u && !rtu->overflow) {
        return 0;
    }
    const uint32_t quiet = now_us - rtu->last_rx_us;
    return quiet >= rtu->t35_us ? 0u : rtu->t35_us - quiet;
}

void mb_rtu_rx(mb_rtu_t *rtu, const uint8_t *data, size_t n, uint32_t now_us) {
    if (n == 0u) {
        return;
    }
    mb_rtu_poll(rtu, now_us);
    if (rtu->len > 0u && (uint32_t)(now_us - rtu->last_rx_us) > rtu->t15_us) {
        rtu->gap_error = true;
    }
    for (size_t i = 0; i < n; i++) {
        if (rtu->len < MB_RTU_ADU_MAX) {
            rtu->buf[rtu->len++] = data[i];
        } else {
            rtu->overflow = true;
        }
    }
    rtu->last_rx_us = now_us;
}
