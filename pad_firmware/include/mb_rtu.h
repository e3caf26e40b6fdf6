/* Modbus RTU framing (Modbus over Serial Line V1.02, section 2.5.1).
 *
 * A frame ends after t3.5 of line silence; a gap above t1.5 inside a frame spoils it. Above
 * 19200 baud both are fixed (750 us and 1750 us); below they are 1.5 and 3.5 character times
 * (11 bits per character). Bytes are fed with the bus-clock time they arrived.
 *
 * Received frames are checked here (length 4..256, CRC) and handed to the frame callback; bad
 * ones are dropped and counted. Two requests that arrive back to back without the silence
 * between them fail the CRC as a whole; the framer then splits them by the length the function
 * code implies (03/04/06/08: 8 bytes, 16: 9 + byte count, 43: 7) when each part has a good CRC. */
#ifndef PADFW_MB_RTU_H
#define PADFW_MB_RTU_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define MB_RTU_ADU_MAX 256u
#define MB_RTU_ADU_MIN 4u

/* Called with a frame whose CRC is good (adu includes address and CRC). */
typedef void (*mb_rtu_frame_cb)(void *ctx, const uint8_t *adu, size_t len);

typedef struct mb_rtu_counters {
    uint16_t crc_errors; /* dropped for a bad CRC (length >= 4) */
    uint16_t garbage;    /* dropped as too short, too long or broken by a gap */
} mb_rtu_counters_t;

typedef struct mb_rtu {
    uint8_t buf[MB_RTU_ADU_MAX];
    uint16_t len;
    bool overflow;
    bool gap_error;
    uint32_t last_rx_us;
    uint32_t t15_us;
    uint32_t t35_us;
    mb_rtu_frame_cb on_frame;
    void *ctx;
    mb_rtu_counters_t cnt;
} mb_rtu_t;

/* t1.5 and t3.5 for a baud rate, in microseconds. */
uint32_t mb_rtu_t35_us(uint32_t baud);
uint32_t mb_rtu_t15_us(uint32_t baud);

void mb_rtu_init(mb_rtu_t *rtu, uint32_t baud, mb_rtu_frame_cb on_frame, void *ctx);

/* Bytes that arrived at now_us. A pending frame older than t3.5 is completed first. */
void mb_rtu_rx(mb_rtu_t *rtu, const uint8_t *data, size_t n, uint32_t now_us);

/* Completes the pending frame when the line has been silent for t3.5. Call often. */
void mb_rtu_poll(mb_rtu_t *rtu, uint32_t now_us);

/* Microseconds until the pending frame completes (0: none pending or due now). */
uint32_t mb_rtu_pending_us(const mb_rtu_t *rtu, uint32_t now_us);

/* Request length implied by the first bytes of an ADU (0: not known yet / unknown function). */
size_t mb_rtu_request_len(const uint8_t *adu, size_t avail);

#endif
