/* The RTU framer and the server on split, merged, garbage and bad-CRC input, every function
 * code, exceptions 01/02/03/04, broadcast, unit address change; bytes with times through the
 * same entry points the firmware uses. */
#include <string.h>

#include "crc16.h"
#include "fake_hal.h"
#include "test_util.h"

static fake_hal_t f;
static pad_hal_t hal;
static pad_t pad;

static void reset(void) {
    pad_cfg_t cfg;
    fake_hal_init(&f, &hal);
    pad_cfg_default(&cfg);
    CHECK(pad_init(&pad, &hal, &cfg) == PAD_OK);
    f.now_us = 1000000;
}

static size_t seal(uint8_t *b, size_t n) {
    const uint16_t c = crc16_modbus(b, n);
    b[n] = (uint8_t)(c & 0xFF);
    b[n + 1] = (uint8_t)(c >> 8);
    return n + 2;
}

/* Feed bytes at the current time, then let the line go quiet. Returns the reply length. */
static size_t feed(const uint8_t *b, size_t n, uint32_t quiet_us) {
    f.tx_len = 0;
    mb_server_rx(&pad.mb, b, n, f.now_us);
    f.now_us += quiet_us;
    mb_server_poll(&pad.mb, f.now_us);
    return f.tx_len;
}

static size_t request(const uint8_t *pdu, size_t n, uint8_t unit) {
    uint8_t b[260];
    b[0] = unit;
    memcpy(b + 1, pdu, n);
    const size_t len = seal(b, n + 1);
    f.now_us += 5000;
    return feed(b, len, 2000);
}

static uint8_t exception_code(uint8_t fc) {
    return f.tx_len == 5 && f.tx[1] == (fc | 0x80) ? f.tx[2] : 0;
}

static void t35_values(void) {
    CHECK(mb_rtu_t35_us(115200) == 1750u && mb_rtu_t15_us(115200) == 750u);
    CHECK(mb_rtu_t35_us(9600) == 4010u); /* 3.5 x 11 bits / 9600 baud */
    CHECK(mb_rtu_t35_us(19200) == 2005u);
}

static void read_input_and_timing(void) {
    reset();
    uint8_t b[16] = {0x01, 0x04, 0x00, 0x60, 0x00, 0x03};
    const size_t n = seal(b, 6);
    /* Not complete before t3.5 of silence. */
    f.tx_len = 0;
    mb_server_rx(&pad.mb, b, n, f.now_us);
    f.now_us += 1700;
    mb_server_poll(&pad.mb, f.now_us);
    CHECK(f.tx_len == 0);
    f.now_us += 100;
    mb_server_poll(&pad.mb, f.now_us);
    CHECK(f.tx_len == 3 + 6 + 2);
    CHECK(f.tx[0] == 1 && f.tx[1] == 4 && f.tx[2] == 6);
    CHECK(f.tx[3] == 0 && f.tx[4] == 0 && f.tx[6] == 1); /* version 0.1.x */
    CHECK(crc16_modbus(f.tx, f.tx_len) == 0);
}

static void split_frames(void) {
    reset();
    uint8_t b[16] = {0x01, 0x03, 0x00, 0x01, 0x00, 0x01};
    const size_t n = seal(b, 6);
    /* Three pieces, 500 us apart (< t1.5): one frame. */
    f.tx_len = 0;
    mb_server_rx(&pad.mb, b, 3, f.now_us);
    f.now_us += 500;
    mb_server_rx(&pad.mb, b + 3, 2, f.now_us);
    f.now_us += 500;
    mb_server_rx(&pad.mb, b + 5, n - 5, f.now_us);
    f.now_us += 2000;
    mb_server_poll(&pad.mb, f.now_us);
    CHECK(f.tx_len == 7 && f.tx[3] == (10000 >> 8) && f.tx[4] == (10000 & 0xFF));
    /* A gap above t1.5 inside the frame spoils it (counted as garbage). */
    const uint16_t garbage = pad.mb.rtu.cnt.garbage;
    f.tx_len = 0;
    mb_server_rx(&pad.mb, b, 4, f.now_us);
    f.now_us += 1000;
    mb_server_rx(&pad.mb, b + 4, n - 4, f.now_us);
    f.now_us += 2000;
    mb_server_poll(&pad.mb, f.now_us);
    CHECK(f.tx_len == 0 && pad.mb.rtu.cnt.garbage == garbage + 1u);
}

static void merged_frames(void) {
    reset();
    uint8_t b[64];
    uint8_t r1[8] = {0x01, 0x03, 0x00, 0x01, 0x00, 0x01};
    uint8_t r2[8] = {0x01, 0x04, 0x00, 0x64, 0x00, 0x01};
    seal(r1, 6);
    seal(r2, 6);
    memcpy(b, r1, 8);
    memcpy(b + 8, r2, 8);
    const uint16_t ok = pad.mb.cnt.frames_ok;
    feed(b, 16, 2000);
    CHECK(pad.mb.cnt.frames_ok == ok + 2u);
    /* Both replies went out: 7 bytes each. */
    CHECK(f.tx_len == 14 && f.tx[7 + 1] == 0x04 && f.tx[7 + 4] == 4);
    /* A write-multiple merged with a read. */
    uint8_t wm[16] = {0x01, 0x10, 0x00, 0x02, 0x00, 0x01, 0x02, 0x09, 0xC4}; /* reference 25.00 C */
    const size_t nw = seal(wm, 9);
    memcpy(b, wm, nw);
    memcpy(b + nw, r1, 8);
    feed(b, nw + 8, 2000);
    CHECK(pad.reference_cdegc == 2500);
    CHECK(f.tx_len == 8 + 7);
}

static void garbage_and_bad_crc(void) {
    reset();
    const uint8_t junk[] = {0x55, 0xAA, 0x00};
    feed(junk, sizeof junk, 2000);
    CHECK(pad.mb.rtu.cnt.garbage == 1u && f.tx_len == 0);
    uint8_t b[16] = {0x01, 0x04, 0x00, 0x00, 0x00, 0x02};
    const size_t n = seal(b, 6);
    b[3] ^= 0x01;
    feed(b, n, 2000);
    CHECK(pad.mb.rtu.cnt.crc_errors == 1u && f.tx_len == 0);
    /* 300 bytes: overflow, dropped. */
    uint8_t big[300];
    memset(big, 0x01, sizeof big);
    feed(big, sizeof big, 2000);
    CHECK(pad.mb.rtu.cnt.garbage == 2u && f.tx_len == 0);
    /* Garbage, silence, a good frame: the frame is served. */
    feed(junk, sizeof junk, 2000);
    b[3] ^= 0x01;
    CHECK(feed(b, n, 2000) == 3 + 4 + 2);
    /* Another unit's frame: ignored and counted. */
    uint8_t o[16] = {0x07, 0x04, 0x00, 0x00, 0x00, 0x02};
    const size_t no = seal(o, 6);
    CHECK(feed(o, no, 2000) == 0 && pad.mb.cnt.other_unit == 1u);
}

static void function_codes_and_exceptions(void) {
    reset();
    /* 01: unknown function */
    const uint8_t fc01[] = {0x01, 0x00, 0x00, 0x00, 0x01};
    request(fc01, sizeof fc01, 1);
    CHECK(exception_code(0x01) == 1);
    /* 02: unmapped address, and a read running off a block */
    const uint8_t unmapped[] = {0x04, 0x02, 0x00, 0x00, 0x01};
    request(unmapped, sizeof unmapped, 1);
    CHECK(exception_code(0x04) == 2);
    const uint8_t off_end[] = {0x04, 0x00, 0x4F, 0x00, 0x02};
    request(off_end, sizeof off_end, 1);
    CHECK(exception_code(0x04) == 2);
    /* The whole status block in one request. */
    const uint8_t status[] = {0x04, 0x00, 0x00, 0x00, REGMAP_IN_STATUS_LEN};
    CHECK(request(status, sizeof status, 1) == 3 + 2 * REGMAP_IN_STATUS_LEN + 2);
    /* 03: quantity 0 and 126 */
    const uint8_t q0[] = {0x03, 0x00, 0x00, 0x00, 0x00};
    request(q0, sizeof q0, 1);
    CHECK(exception_code(0x03) == 3);
    const uint8_t q126[] = {0x03, 0x00, 0x00, 0x00, 126};
    request(q126, sizeof q126, 1);
    CHECK(exception_code(0x03) == 3);
    /* 06 out of range -> 03; read-only/reserved -> 02; ok -> echo */
    const uint8_t bad_enable[] = {0x06, 0x00, 0x10, 0x00, 0x05};
    request(bad_enable, sizeof bad_enable, 1);
    CHECK(exception_code(0x06) == 3);
    const uint8_t reserved[] = {0x06, 0x00, 0x0F, 0x00, 0x01};
    request(reserved, sizeof reserved, 1);
    CHECK(exception_code(0x06) == 2);
    const uint8_t limit[] = {0x06, 0x00, 0x01, 0xC3, 0x50}; /* 50 000 mW */
    CHECK(request(limit, sizeof limit, 1) == 8 && memcmp(f.tx + 1, limit, 5) == 0);
    const uint8_t read_limit[] = {0x03, 0x00, 0x01, 0x00, 0x01};
    request(read_limit, sizeof read_limit, 1);
    CHECK(f.tx[3] == (10000 >> 8) && f.tx[4] == (10000 & 0xFF)); /* clamped to 10 W */
    /* 16: one bad value -> 03 and nothing written */
    const uint8_t fc16[] = {0x10, 0x00, 0x12, 0x00, 0x02, 0x04, 0x0B, 0xB8, 0x7F, 0xFF};
    request(fc16, sizeof fc16, 1);
    CHECK(exception_code(0x10) == 3 && pad.ch[0].setpoint_cdegc == REGMAP_HR_CH_SETPOINT_C_DEFAULT);
    const uint8_t fc16ok[] = {0x10, 0x00, 0x12, 0x00, 0x02, 0x04, 0x0B, 0xB8, 0x01, 0xF4};
    CHECK(request(fc16ok, sizeof fc16ok, 1) == 8);
    CHECK(pad.ch[0].setpoint_cdegc == 3000 && pad.ch[0].contrast_target_ck == 500);
    /* 16 with a byte count that does not match */
    const uint8_t fc16bc[] = {0x10, 0x00, 0x12, 0x00, 0x02, 0x03, 0x0B, 0xB8, 0x01};
    request(fc16bc, sizeof fc16bc, 1);
    CHECK(exception_code(0x10) == 3);
    /* 08/00 echo, 08/01 unsupported */
    const uint8_t echo[] = {0x08, 0x00, 0x00, 0xA5, 0x37};
    CHECK(request(echo, sizeof echo, 1) == 8 && memcmp(f.tx + 1, echo, 5) == 0);
    const uint8_t diag1[] = {0x08, 0x00, 0x01, 0x00, 0x00};
    request(diag1, sizeof diag1, 1);
    CHECK(exception_code(0x08) == 1);
    /* 43/14 basic stream and individual */
    const uint8_t devid[] = {0x2B, 0x0E, 0x01, 0x00};
    const size_t nd = request(devid, sizeof devid, 1);
    CHECK(nd > 10 && f.tx[1] == 0x2B && f.tx[7] == 3 && f.tx[8] == 0 && f.tx[9] == 5 && memcmp(f.tx + 10, "tland", 5) == 0);
    const uint8_t devid2[] = {0x2B, 0x0E, 0x04, 0x02};
    request(devid2, sizeof devid2, 1);
    CHECK(f.tx[7] == 1 && f.tx[8] == 2 && f.tx[9] == 5 && memcmp(f.tx + 10, "0.1.0", 5) == 0);
    const uint8_t devid_bad[] = {0x2B, 0x0E, 0x04, 0x09};
    request(devid_bad, sizeof devid_bad, 1);
    CHECK(exception_code(0x2B) == 2);
    const uint8_t devid_code[] = {0x2B, 0x0E, 0x07, 0x00};
    request(devid_code, sizeof devid_code, 1);
    CHECK(exception_code(0x2B) == 3);
    /* 04: a HAL failure behind a write is "server device failure" */
    hal.ext_write = NULL;
    f.fail_pwm = 1;
    pad.ch[1].duty_permille = 100;
    pad.ch[1].enable = 1;
    const uint8_t disable[] = {0x06, 0x00, 0x20, 0x00, 0x00};
    CHECK(request(disable, sizeof disable, 1) == 8); /* the write itself succeeds ... */
    CHECK(pad.faults & PAD_FAULT_INTERNAL);          /* ... and the failed HAL call is a fault */
    f.fail_pwm = 0;
    CHECK(pad.mb.cnt.exceptions >= 10u);
}

static pad_err_t failing_ext_read(void *arg, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out) {
    (void)arg, (void)table, (void)addr, (void)count, (void)out;
    return PAD_ERR_HAL;
}

static void device_failure_is_04(void) {
    reset();
    hal.ext_read = failing_ext_read;
    const uint8_t rd[] = {0x04, 0x10, 0x00, 0x00, 0x01};
    request(rd, sizeof rd, 1);
    CHECK(exception_code(0x04) == 4);
}

static void broadcast_and_unit_change(void) {
    reset();
    /* Broadcast write: executed, no reply. */
    const uint8_t bw[] = {0x06, 0x00, 0x02, 0x07, 0xD0}; /* reference 20.00 */
    pad.reference_cdegc = 0;
    CHECK(request(bw, sizeof bw, 0) == 0 && pad.reference_cdegc == 2000);
    /* Broadcast read: ignored. */
    const uint8_t br[] = {0x04, 0x00, 0x00, 0x00, 0x01};
    CHECK(request(br, sizeof br, 0) == 0 && pad.mb.cnt.broadcasts == 2u);
    /* Unit address change: the reply comes from the old address, then the new one answers. */
    const uint8_t ua[] = {0x06, 0x00, 0x05, 0x00, 0x11};
    CHECK(request(ua, sizeof ua, 1) == 8 && f.tx[0] == 1);
    CHECK(request(br, sizeof br, 1) == 0);
    CHECK(request(br, sizeof br, 0x11) == 7 && f.tx[0] == 0x11);
}

int main(void) {
    t35_values();
    read_input_and_timing();
    split_frames();
    merged_frames();
    garbage_and_bad_crc();
    function_codes_and_exceptions();
    device_failure_is_04();
    broadcast_and_unit_change();
    TEST_END();
}
