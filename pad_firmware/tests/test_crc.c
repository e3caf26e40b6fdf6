/* CRC-16/MODBUS against published vectors. */
#include <string.h>

#include "crc16.h"
#include "test_util.h"

int main(void) {
    /* The CRC catalogue's check value for CRC-16/MODBUS. */
    CHECK(crc16_modbus((const uint8_t *)"123456789", 9) == 0x4B37);
    /* Modbus over Serial Line V1.02, Appendix B example: 02 07 -> 0x1241 (sent 41 12). */
    const uint8_t ex[] = {0x02, 0x07};
    CHECK(crc16_modbus(ex, 2) == 0x1241);
    /* Read holding registers, unit 1, address 0, count 10: 01 03 00 00 00 0A C5 CD. */
    const uint8_t rd[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x0A};
    CHECK(crc16_modbus(rd, sizeof rd) == 0xCDC5);
    /* Empty input: the initial value. */
    CHECK(crc16_modbus(rd, 0) == 0xFFFF);
    /* A frame followed by its CRC (low byte first) checks to zero. */
    uint8_t fr[8];
    memcpy(fr, rd, 6);
    const uint16_t c = crc16_modbus(rd, 6);
    fr[6] = (uint8_t)(c & 0xFF);
    fr[7] = (uint8_t)(c >> 8);
    CHECK(crc16_modbus(fr, 8) == 0);
    TEST_END();
}
