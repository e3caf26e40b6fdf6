#include "mb_server.h"

#include "crc16.h"

#define FC_READ_HOLDING 0x03u
#define FC_READ_INPUT 0x04u
#define FC_WRITE_SINGLE 0x06u
#define FC_DIAGNOSTICS 0x08u
#define FC_WRITE_MULTIPLE 0x10u
#define FC_MEI 0x2Bu
#define MEI_READ_DEVICE_ID 0x0Eu
#define DIAG_RETURN_QUERY_DATA 0x0000u
#define UNIT_BROADCAST 0u

static uint16_t get_u16(const uint8_t *p) {
    return (uint16_t)(((uint16_t)p[0] << 8) | p[1]);
}

static void put_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)(v >> 8);
    p[1] = (uint8_t)(v & 0xFFu);
}

/* Append the CRC to the len bytes in s->tx; returns the ADU length. */
static size_t seal(mb_server_t *s, size_t len) {
    const uint16_t crc = crc16_modbus(s->tx, len);
    s->tx[len] = (uint8_t)(crc & 0xFFu);
    s->tx[len + 1u] = (uint8_t)(crc >> 8);
    return len + 2u;
}

/* A response that repeats the first n bytes of the request PDU (write acknowledgements, the
 * diagnostics loopback). */
static size_t echo(mb_server_t *s, const uint8_t *pdu, size_t n) {
    s->tx[0] = s->unit;
    for (size_t i = 0; i < n; i++) {
        s->tx[1u + i] = pdu[i];
    }
    return seal(s, 1u + n);
}

static size_t exception(mb_server_t *s, uint8_t fc, pad_err_t err) {
    const uint8_t code = PAD_ERR_IS_MB_EXCEPTION(err) ? (uint8_t)err : (uint8_t)PAD_ERR_MB_DEVICE_FAILURE;
    s->tx[0] = s->unit;
    s->tx[1] = (uint8_t)(fc | 0x80u);
    s->tx[2] = code;
    s->cnt.exceptions++;
    return seal(s, 3);
}

static pad_err_t as_exception(pad_err_t err) {
    if (err == PAD_OK || PAD_ERR_IS_MB_EXCEPTION(err)) {
        return err;
    }
    return PAD_ERR_MB_DEVICE_FAILURE;
}

/* FC 03 / 04. pdu = function code onwards, n = PDU length. */
static size_t do_read(mb_server_t *s, const uint8_t *pdu, size_t n, mb_table_t table) {
    if (n != 5u) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_VALUE);
    }
    const uint16_t addr = get_u16(pdu + 1);
    const uint16_t count = get_u16(pdu + 3);
    if (count < 1u || count > MB_READ_MAX) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_VALUE);
    }
    if ((uint32_t)addr + count > 0x10000u) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_ADDRESS);
    }
    const pad_err_t err = as_exception(s->ops->read(s->ctx, table, addr, count, s->regs));
    if (err != PAD_OK) {
        return exception(s, pdu[0], err);
    }
    s->tx[0] = s->unit;
    s->tx[1] = pdu[0];
    s->tx[2] = (uint8_t)(count * 2u);
    for (uint16_t i = 0; i < count; i++) {
        put_u16(&s->tx[3u + 2u * i], s->regs[i]);
    }
    return seal(s, 3u + 2u * count);
}

static size_t do_write_single(mb_server_t *s, const uint8_t *pdu, size_t n) {
    if (n != 5u) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_VALUE);
    }
    const uint16_t addr = get_u16(pdu + 1);
    const uint16_t value = get_u16(pdu + 3);
    const pad_err_t err = as_exception(s->ops->write(s->ctx, addr, 1, &value));
    if (err != PAD_OK) {
        return exception(s, pdu[0], err);
    }
    return echo(s, pdu, 5u);
}

static size_t do_write_multiple(mb_server_t *s, const uint8_t *pdu, size_t n) {
    if (n < 6u) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_VALUE);
    }
    const uint16_t addr = get_u16(pdu + 1);
    const uint16_t count = get_u16(pdu + 3);
    const uint8_t bytes = pdu[5];
    if (count < 1u || count > MB_WRITE_MAX || bytes != count * 2u || n != 6u + bytes) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_VALUE);
    }
    if ((uint32_t)addr + count > 0x10000u) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_ADDRESS);
    }
    for (uint16_t i = 0; i < count; i++) {
        s->regs[i] = get_u16(pdu + 6u + 2u * i);
    }
    const pad_err_t err = as_exception(s->ops->write(s->ctx, addr, count, s->regs));
    if (err != PAD_OK) {
        return exception(s, pdu[0], err);
    }
    return echo(s, pdu, 5u);
}

static size_t do_diagnostics(mb_server_t *s, const uint8_t *pdu, size_t n) {
    if (n < 3u) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_VALUE);
    }
    if (get_u16(pdu + 1) != DIAG_RETURN_QUERY_DATA) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_FUNCTION);
    }
    /* Echo the whole request PDU. n <= 253 so it fits with address and CRC. */
    return echo(s, pdu, n);
}

static const char *ident_object(const mb_ident_t *id, uint8_t object) {
    switch (object) {
    case 0: return id->vendor;
    case 1: return id->product;
    case 2: return id->revision;
    default: return NULL;
    }
}

static size_t str_len(const char *str) {
    size_t n = 0;
    while (str[n] != '\0' && n < 64u) {
        n++;
    }
    return n;
}

/* FC 43 / MEI 14. Read codes: 01 basic stream, 02/03 answered at our (basic) level,
 * 04 one object. Conformity level 0x81: basic identification, stream and individual access. */
static size_t do_device_id(mb_server_t *s, const uint8_t *pdu, size_t n) {
    if (n != 4u || pdu[1] != MEI_READ_DEVICE_ID) {
        return exception(s, pdu[0], n >= 2u && pdu[1] != MEI_READ_DEVICE_ID ? PAD_ERR_MB_ILLEGAL_FUNCTION
                                                                            : PAD_ERR_MB_ILLEGAL_VALUE);
    }
    const uint8_t code = pdu[2];
    uint8_t object = pdu[3];
    if (code < 1u || code > 4u) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_VALUE);
    }
    if (code == 4u && ident_object(s->ident, object) == NULL) {
        return exception(s, pdu[0], PAD_ERR_MB_ILLEGAL_ADDRESS);
    }
    if (code != 4u && ident_object(s->ident, object) == NULL) {
        object = 0; /* stream access restarts at the first object */
    }
    s->tx[0] = s->unit;
    s->tx[1] = FC_MEI;
    s->tx[2] = MEI_READ_DEVICE_ID;
    s->tx[3] = code;
    s->tx[4] = 0x81u;
    s->tx[5] = 0x00u; /* more follows: no, three short objects always fit */
    s->tx[6] = 0x00u; /* next object id */
    size_t len = 8;
    uint8_t count = 0;
    const uint8_t last = code == 4u ? object : 2u;
    for (uint8_t o = object; o <= last; o++) {
        const char *str = ident_object(s->ident, o);
        const size_t sl = str_len(str);
        s->tx[len++] = o;
        s->tx[len++] = (uint8_t)sl;
        for (size_t i = 0; i < sl; i++) {
            s->tx[len++] = (uint8_t)str[i];
        }
        count++;
    }
    s->tx[7] = count;
    return seal(s, len);
}

size_t mb_server_handle_adu(mb_server_t *s, const uint8_t *adu, size_t len) {
    if (len < MB_RTU_ADU_MIN || len > MB_RTU_ADU_MAX) {
        return 0;
    }
    const uint8_t unit = adu[0];
    if (unit != s->unit && unit != UNIT_BROADCAST) {
        s->cnt.other_unit++;
        return 0;
    }
    s->cnt.frames_ok++;
    const uint8_t *pdu = adu + 1;
    const size_t n = len - 3u; /* without address and CRC */
    const uint8_t fc = pdu[0];
    if (unit == UNIT_BROADCAST) {
        /* Only writes are meaningful as broadcast; never reply. */
        s->cnt.broadcasts++;
        if (fc == FC_WRITE_SINGLE && n == 5u) {
            const uint16_t value = get_u16(pdu + 3);
            (void)s->ops->write(s->ctx, get_u16(pdu + 1), 1, &value);
        } else if (fc == FC_WRITE_MULTIPLE) {
            /* Builds a reply (or an exception) that is then thrown away. */
            const uint16_t before = s->cnt.exceptions;
            (void)do_write_multiple(s, pdu, n);
            s->cnt.exceptions = before;
        }
        return 0;
    }
    switch (fc) {
    case FC_READ_HOLDING: return do_read(s, pdu, n, MB_TABLE_HOLDING);
    case FC_READ_INPUT: return do_read(s, pdu, n, MB_TABLE_INPUT);
    case FC_WRITE_SINGLE: return do_write_single(s, pdu, n);
    case FC_WRITE_MULTIPLE: return do_write_multiple(s, pdu, n);
    case FC_DIAGNOSTICS: return do_diagnostics(s, pdu, n);
    case FC_MEI: return do_device_id(s, pdu, n);
    default: return exception(s, fc, PAD_ERR_MB_ILLEGAL_FUNCTION);
    }
}

static void on_frame(void *ctx, const uint8_t *adu, size_t len) {
    mb_server_t *s = ctx;
    const size_t reply = mb_server_handle_adu(s, adu, len);
    if (reply > 0u) {
        (void)s->ops->send(s->ctx, s->tx, (uint16_t)reply);
    }
    s->unit = s->next_unit;
}

void mb_server_init(mb_server_t *s, uint8_t unit, uint32_t baud, const mb_regs_ops_t *ops, void *ctx,
                    const mb_ident_t *ident) {
    mb_rtu_init(&s->rtu, baud, on_frame, s);
    s->unit = unit;
    s->next_unit = unit;
    s->ops = ops;
    s->ctx = ctx;
    s->ident = ident;
    s->cnt.frames_ok = 0;
    s->cnt.exceptions = 0;
    s->cnt.broadcasts = 0;
    s->cnt.other_unit = 0;
}

pad_err_t mb_server_set_unit(mb_server_t *s, uint8_t unit) {
    if (unit < 1u || unit > 247u) {
        return PAD_ERR_MB_ILLEGAL_VALUE;
    }
    s->next_unit = unit;
    return PAD_OK;
}

void mb_server_rx(mb_server_t *s, const uint8_t *data, size_t n, uint32_t now_us) {
    mb_rtu_rx(&s->rtu, data, n, now_us);
}

void mb_server_poll(mb_server_t *s, uint32_t now_us) {
    mb_rtu_poll(&s->rtu, now_us);
}
