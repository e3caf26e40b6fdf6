#include "pad_err.h"

const char *pad_strerror(pad_err_t err) {
    switch (err) {
    case PAD_OK: return "ok";
    case PAD_ERR_MB_ILLEGAL_FUNCTION: return "modbus exception 01: illegal function";
    case PAD_ERR_MB_ILLEGAL_ADDRESS: return "modbus exception 02: illegal data address";
    case PAD_ERR_MB_ILLEGAL_VALUE: return "modbus exception 03: illegal data value";
    case PAD_ERR_MB_DEVICE_FAILURE: return "modbus exception 04: server device failure";
    case PAD_ERR_INVALID_ARG: return "invalid argument";
    case PAD_ERR_HAL: return "hardware abstraction layer error";
    case PAD_ERR_SENSOR_OPEN: return "sensor open circuit";
    case PAD_ERR_SENSOR_SHORT: return "sensor short circuit";
    case PAD_ERR_FRAME_SHORT: return "frame too short";
    case PAD_ERR_FRAME_LONG: return "frame too long";
    case PAD_ERR_FRAME_CRC: return "frame CRC mismatch";
    case PAD_ERR_FRAME_GAP: return "inter-character gap inside frame";
    }
    return "unknown error";
}
