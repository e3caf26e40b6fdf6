/* CRC-16/MODBUS: poly 0x8005 reflected (0xA001), init 0xFFFF, no final xor.
 * On the wire the CRC goes low byte first. Check value: crc16_modbus("123456789") = 0x4B37. */
#ifndef PADFW_CRC16_H
#define PADFW_CRC16_H

#include <stddef.h>
#include <stdint.h>

uint16_t crc16_modbus(const uint8_t *data, size_t len);

#endif
