/* libFuzzer target: the Modbus RTU frame handler of the real firmware (framing, CRC, every
 * function code, the register map), on a fake HAL.
 *
 * Input format: a sequence of chunks [gap][len][len bytes]; gap (x 100 us) is the line silence
 * before the chunk, so the fuzzer explores t1.5/t3.5 timing, split, merged and garbage frames.
 * Every reply must be a well-formed ADU with a good CRC.
 *
 *   build/fw/fuzz_modbus -max_total_time=60 build/fw/fuzz-corpus pad_firmware/tests/fuzz_seeds
 *   long run: build/fw/fuzz_modbus -jobs=2 -workers=2 -max_total_time=3600 build/fw/fuzz-corpus
 */
#include <stdlib.h>

#include "fake_hal.h"
#include "pad.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    static fake_hal_t f;
    static pad_hal_t hal;
    static pad_t pad;
    static pad_cfg_t cfg;
    fake_hal_init(&f, &hal);
    pad_cfg_default(&cfg);
    if (pad_init(&pad, &hal, &cfg) != PAD_OK) {
        abort();
    }
    size_t i = 0;
    while (i + 2u <= size) {
        const uint32_t gap_us = (uint32_t)data[i] * 100u;
        size_t len = data[i + 1];
        i += 2;
        if (len > size - i) {
            len = size - i;
        }
        f.now_us += gap_us;
        f.now_ms = f.now_us / 1000u;
        mb_server_rx(&pad.mb, data + i, len, f.now_us);
        mb_server_poll(&pad.mb, f.now_us);
        i += len;
        pad_poll_control(&pad);
    }
    f.now_us += 5000u;
    mb_server_poll(&pad.mb, f.now_us);
    /* Invariants whatever was written: every reply is one well-formed ADU, the limit in force
     * never exceeds 10 W, and no output is driven while its channel is disabled. */
    if (f.bad_reply || pad.power_limit_mw > 10000u) {
        abort();
    }
    for (unsigned c = 0; c < PAD_CHANNELS; c++) {
        if (pad.ch[c].enable == 0u && f.duty[c] != 0) {
            abort();
        }
    }
    return 0;
}
