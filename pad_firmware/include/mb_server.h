/* Modbus RTU server: the application layer (Modbus Application Protocol V1.1b3).
 *
 * Function codes: 03 read holding, 04 read input, 06 write single, 16 write multiple,
 * 08/00 return query data (echo), 43/14 read device identification (basic objects 0..2,
 * stream and individual access). Anything else: exception 01.
 * Unit address 0 is broadcast: writes execute, nothing is replied, reads are ignored.
 *
 * Registers are reached through mb_regs_ops_t. Both calls cover a whole request: the read
 * returns an exception code (02 for any unmapped address) or PAD_OK with every word filled;
 * the write checks every word first (02 unmapped or read-only, 03 out of range) and commits
 * only when all pass, so a refused FC 16 writes nothing. A negative return becomes 04. */
#ifndef PADFW_MB_SERVER_H
#define PADFW_MB_SERVER_H

#include <stddef.h>
#include <stdint.h>

#include "mb_rtu.h"
#include "pad_err.h"

typedef enum mb_table { MB_TABLE_INPUT = 0, MB_TABLE_HOLDING = 1 } mb_table_t;

typedef struct mb_regs_ops {
    pad_err_t (*read)(void *ctx, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out);
    pad_err_t (*write)(void *ctx, uint16_t addr, uint16_t count, const uint16_t *values);
    /* Send a reply; returns bytes written (anything but len is an error, counted nowhere). */
    int32_t (*send)(void *ctx, const uint8_t *adu, uint16_t len);
} mb_regs_ops_t;

typedef struct mb_ident {
    const char *vendor;   /* object 0x00 VendorName */
    const char *product;  /* object 0x01 ProductCode */
    const char *revision; /* object 0x02 MajorMinorRevision */
} mb_ident_t;

typedef struct mb_counters {
    uint16_t frames_ok;
    uint16_t exceptions;
    uint16_t broadcasts;
    uint16_t other_unit;
} mb_counters_t;

#define MB_READ_MAX 125u
#define MB_WRITE_MAX 123u

typedef struct mb_server {
    mb_rtu_t rtu;
    uint8_t unit;
    uint8_t next_unit; /* applied after the current reply went out */
    const mb_regs_ops_t *ops;
    void *ctx;
    const mb_ident_t *ident;
    mb_counters_t cnt;
    uint8_t tx[MB_RTU_ADU_MAX];
    uint16_t regs[MB_READ_MAX];
} mb_server_t;

void mb_server_init(mb_server_t *s, uint8_t unit, uint32_t baud, const mb_regs_ops_t *ops, void *ctx,
                    const mb_ident_t *ident);

/* Request a new unit address; takes effect after the reply in progress. 1..247. */
pad_err_t mb_server_set_unit(mb_server_t *s, uint8_t unit);

/* Received bytes / time passing: forwarded to the framer; complete frames are handled. */
void mb_server_rx(mb_server_t *s, const uint8_t *data, size_t n, uint32_t now_us);
void mb_server_poll(mb_server_t *s, uint32_t now_us);

/* Handle one CRC-checked ADU. Builds the reply in s->tx and returns its length (0: no reply).
 * Does not send; mb_server_rx/poll do. Public for tests and the fuzzer. */
size_t mb_server_handle_adu(mb_server_t *s, const uint8_t *adu, size_t len);

#endif
