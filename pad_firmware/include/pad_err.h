/* One error type for the whole firmware.
 *
 *   0            PAD_OK
 *   1 .. 4       Modbus exception codes (the value IS the exception code put on the wire)
 *   negative     internal errors (never sent on the wire; a register handler returning one
 *                becomes exception 04, server device failure)
 */
#ifndef PADFW_PAD_ERR_H
#define PADFW_PAD_ERR_H

typedef enum pad_err {
    PAD_OK = 0,
    PAD_ERR_MB_ILLEGAL_FUNCTION = 1, /* Modbus exception 01 */
    PAD_ERR_MB_ILLEGAL_ADDRESS = 2,  /* Modbus exception 02 */
    PAD_ERR_MB_ILLEGAL_VALUE = 3,    /* Modbus exception 03 */
    PAD_ERR_MB_DEVICE_FAILURE = 4,   /* Modbus exception 04 */
    PAD_ERR_INVALID_ARG = -1,        /* a caller broke a documented precondition */
    PAD_ERR_HAL = -2,                /* a HAL call returned an error */
    PAD_ERR_SENSOR_OPEN = -3,        /* ADC at the open-circuit end of its range */
    PAD_ERR_SENSOR_SHORT = -4,       /* ADC at the short-circuit end of its range */
    PAD_ERR_FRAME_SHORT = -5,        /* RTU frame shorter than address + function + CRC */
    PAD_ERR_FRAME_LONG = -6,         /* RTU frame longer than 256 bytes */
    PAD_ERR_FRAME_CRC = -7,          /* RTU frame with a bad CRC */
    PAD_ERR_FRAME_GAP = -8,          /* inter-character gap above t1.5 inside a frame */
} pad_err_t;

/* True when err is one of the four Modbus exception codes. */
#define PAD_ERR_IS_MB_EXCEPTION(err) ((err) >= PAD_ERR_MB_ILLEGAL_FUNCTION && (err) <= PAD_ERR_MB_DEVICE_FAILURE)

/* A short constant English description, for logs. Never NULL. */
const char *pad_strerror(pad_err_t err);

#endif
