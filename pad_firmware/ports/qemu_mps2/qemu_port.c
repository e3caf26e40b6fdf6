/* padfw-qemu: the pad firmware's core, cross-compiled for ARMv6-M, on QEMU's mps2-an385 with
 * the plant model (ports/host/plant.c) as the world and Modbus RTU on the machine's UART0.
 *
 * Clocks. CMSDK TIMER1 runs free at SYSCLK (25 MHz) and is the bus clock (bus_clock_us =
 * cycles / 25); TIMER0 interrupts every 1 ms to wake the main loop. QEMU runs the machine's
 * clock in real time (or, with -icount, from the instruction count), so the bus clock faces
 * the master in real time, like padfw-sim's. The firmware clock (clock_ms) is the plant's
 * simulated time, which the main loop advances by time_scale x the bus time that passed, in
 * 10 ms plant steps, running the control tick when one falls due: the same contract as
 * padfw-sim (`--time-scale`, register sim_time_scale).
 *
 * UART. The RX interrupt takes each byte with its arrival time from the bus clock into a small
 * ring; the main loop hands them to the core's RTU framer with a time stamp each, so t1.5 and
 * t3.5 are measured between arrivals, not between polls. When the ring is full the interrupt
 * leaves the byte in the UART and masks itself (QEMU then holds the line, nothing is lost).
 * TX is polled.
 *
 * QEMU's CMSDK UART has no line timing: it hands over the next byte only after the guest has
 * read the previous one, through QEMU's main loop, which takes 50 us to a few ms on an idle
 * host and over 100 ms on a loaded one, in the middle of a request the master wrote in one go.
 * That silence never happened on the line. So while the framer holds a request that its
 * function code says is incomplete (mb_rtu_request_len), a byte that comes within
 * QEMU_STALL_US is stamped at most one character time after its predecessor, as it would
 * arrive on a real line, and the framer's clock is held back until then. Frames of known
 * length still end after t3.5 of silence, unknown or truncated ones after QEMU_STALL_US.
 *
 * Boot arguments (time scale, ambient, noise seed) are written by QEMU's generic loader into
 * .sim_args before reset (sim/padfw.py); without them the defaults of padfw-sim apply. */
#include <stdbool.h>
#include <stddef.h>

#include "mps2.h"
#include "pad.h"
#include "plant.h"
#include "qemu_port.h"
#include "sim_regs.h"

#define SIM_BSS __attribute__((section(".sim_bss")))
#define CYCLES_PER_MS (MPS2_SYSCLK_HZ / 1000u)
#define CYCLES_PER_US (MPS2_SYSCLK_HZ / 1000000u)
#define NS_PER_CYCLE (1000000000u / MPS2_SYSCLK_HZ)
#define PLANT_STEP_MS 10u
#define MAX_CATCH_UP_US 1000000u /* a stalled emulator does not catch up more than 1 s */
#define BAUD 115200u
#define RX_RING 32u /* power of two */
#define CHAR_US ((11u * 1000000u + BAUD - 1u) / BAUD) /* one character on the line, 11 bits */
#define QEMU_STALL_US 40000u /* a request's bytes further apart than this are a real gap (< the 50 ms
                               * tests/pad_firmware leaves between a bad frame and the next) */
#define REQUEST_LEN_KNOWN_AT 7u /* mb_rtu_request_len knows every length from 7 bytes on */

#define SIM_ARGS_MAGIC 0x51454D55u /* "QEMU" */
typedef struct sim_args {
    uint32_t magic;
    uint32_t time_scale_x10;
    int32_t ambient_cdegc;
    uint32_t seed;
} sim_args_t;

__attribute__((section(".sim_args"), used)) volatile sim_args_t g_sim_args;

/* The world (outside the 4 KiB). */
SIM_BSS static plant_t g_plant;
SIM_BSS static double g_time_scale;
SIM_BSS static sim_port_stats_t g_stats;
SIM_BSS static sim_world_t g_world;
SIM_BSS static uint32_t g_plant_lag_us; /* bus time not yet turned into plant steps */

/* The firmware (inside the 4 KiB). */
static pad_t g_pad;
static uint8_t g_rx_byte[RX_RING];
static uint32_t g_rx_us[RX_RING];
static volatile uint8_t g_rx_head; /* written by the ISR */
static volatile uint8_t g_rx_tail; /* written by the main loop */
static uint32_t g_last_arrival_us;

static inline uint32_t irq_save(void) {
    uint32_t primask;
    __asm volatile("mrs %0, primask\n cpsid i" : "=r"(primask)::"memory");
    return primask;
}

static inline void irq_restore(uint32_t primask) {
    __asm volatile("msr primask, %0" ::"r"(primask) : "memory");
}

/* ---- bus clock (TIMER1 free-running, TIMER0 the 1 ms wake-up) ---------------------------- */
/* SYSCLK cycles since boot: TIMER1 counts down from 2^32 - 1 and wraps every 171 s; the
 * elapsed count is extended to 64 bits here, which runs at least every millisecond. */
static uint64_t bus_cycles64(void) {
    static uint64_t total;
    static uint32_t last;
    const uint32_t pm = irq_save();
    const uint32_t up = ~MPS2_TIMER1->value;
    total += (uint32_t)(up - last);
    last = up;
    const uint64_t t = total;
    irq_restore(pm);
    return t;
}

static uint32_t bus_us(void) {
    return (uint32_t)(bus_cycles64() / CYCLES_PER_US);
}

/* ---- UART ------------------------------------------------------------------------------ */
/* Called from the interrupt, and from the main loop with interrupts off. */
static void uart_rx_take(void) {
    cmsdk_uart_t *u = MPS2_UART0;
    /* Clear the interrupt before reading, never after: a byte landing in between would keep
     * RXFULL set with no interrupt to fetch it, and QEMU sends nothing more until it is read. */
    u->intstatus = CMSDK_UART_INT_RX;
    while (u->state & CMSDK_UART_STATE_RXFULL) {
        const uint8_t head = g_rx_head;
        if ((uint8_t)(head - g_rx_tail) >= RX_RING) {
            u->ctrl &= ~CMSDK_UART_CTRL_RXIE; /* the main loop drains, then takes over */
            break;
        }
        g_rx_us[head & (RX_RING - 1u)] = bus_us();
        g_rx_byte[head & (RX_RING - 1u)] = (uint8_t)u->data;
        g_rx_head = (uint8_t)(head + 1u);
    }
}

void qemu_irq_dispatch(void) {
    if (MPS2_TIMER0->intstatus & 1u) {
        MPS2_TIMER0->intstatus = 1u;
        (void)bus_cycles64(); /* keeps the 64-bit extension fed while main sleeps */
    }
    if (MPS2_UART0->intstatus & CMSDK_UART_INT_RX) {
        uart_rx_take();
    }
}

static void uart_putc(cmsdk_uart_t *u, uint8_t c) {
    while (u->state & CMSDK_UART_STATE_TXFULL) {
    }
    u->data = c;
}

/* ---- HAL ------------------------------------------------------------------------------- */
static int32_t hal_pwm_set(void *arg, uint8_t ch, int16_t duty_permille) {
    (void)arg;
    plant_pwm_set(&g_plant, ch, duty_permille);
    return 0;
}

static int32_t hal_load_switch_set(void *arg, bool closed) {
    (void)arg;
    g_plant.load_switch_closed = closed;
    return 0;
}

static int32_t hal_adc_read(void *arg, uint8_t ch, pad_adc_input_t input) {
    (void)arg;
    return plant_adc_read(&g_plant, ch, input);
}

static int32_t hal_fan_read_rpm(void *arg, uint8_t ch) {
    (void)arg;
    return plant_fan_rpm(&g_plant, ch);
}

/* Received bytes reach the framer with their arrival times (bus_service), not through here. */
static int32_t hal_uart_read(void *arg, uint8_t *buf, uint16_t len) {
    (void)arg;
    (void)buf;
    (void)len;
    return 0;
}

static int32_t hal_uart_write(void *arg, const uint8_t *buf, uint16_t len) {
    (void)arg;
    for (uint16_t i = 0; i < len; i++) {
        uart_putc(MPS2_UART0, buf[i]);
    }
    return len;
}

static uint32_t hal_clock_ms(void *arg) {
    (void)arg;
    return (uint32_t)(uint64_t)(g_plant.time_s * 1000.0 + 0.5);
}

static uint32_t hal_bus_clock_us(void *arg) {
    (void)arg;
    return bus_us();
}

static uint16_t hal_reset_reason(void *arg) {
    (void)arg;
    return REGMAP_RESET_REASON_POWER_ON;
}

static pad_err_t hal_ext_read(void *arg, mb_table_t table, uint16_t addr, uint16_t count, uint16_t *out) {
    (void)arg;
    return sim_regs_read(&g_world, table, addr, count, out);
}

static pad_err_t hal_ext_write(void *arg, uint16_t addr, uint16_t count, const uint16_t *values) {
    (void)arg;
    return sim_regs_write(&g_world, addr, count, values);
}

static const pad_hal_t g_hal = {
    hal_pwm_set,  hal_load_switch_set, hal_adc_read,     hal_fan_read_rpm, hal_uart_read, hal_uart_write,
    hal_clock_ms, hal_bus_clock_us,    hal_reset_reason, hal_ext_read,     hal_ext_write, NULL,
};

/* ---- main loop ------------------------------------------------------------------------- */
static uint16_t stack_peak_b(void) {
    const uint32_t *p = &_sstack;
    while (p < &_estack && *p == QEMU_STACK_PAINT) {
        p++;
    }
    return (uint16_t)((uintptr_t)&_estack - (uintptr_t)p);
}

/* True while the framer holds the first bytes of a request whose length, by its function
 * code, says more must follow (or too few bytes to tell). */
static bool request_incomplete(const mb_rtu_t *rtu) {
    if (rtu->len == 0u) {
        return false;
    }
    const size_t need = mb_rtu_request_len(rtu->buf, rtu->len);
    return need == 0u ? rtu->len < REQUEST_LEN_KNOWN_AT : need > rtu->len;
}

/* Line time of a byte that arrived at arrived_us (see the top of this file, "UART"). */
static uint32_t line_time_us(const mb_rtu_t *rtu, uint32_t arrived_us) {
    if (request_incomplete(rtu) && arrived_us - g_last_arrival_us < QEMU_STALL_US) {
        const uint32_t back_to_back = rtu->last_rx_us + CHAR_US;
        return (int32_t)(arrived_us - back_to_back) > 0 ? back_to_back : arrived_us;
    }
    return arrived_us;
}

static void bus_service(void) {
    mb_rtu_t *rtu = &g_pad.mb.rtu;
    for (;;) {
        const uint8_t tail = g_rx_tail;
        if (tail == g_rx_head) {
            break;
        }
        const uint8_t b = g_rx_byte[tail & (RX_RING - 1u)];
        const uint32_t arrived_us = g_rx_us[tail & (RX_RING - 1u)];
        mb_server_rx(&g_pad.mb, &b, 1u, line_time_us(rtu, arrived_us));
        g_last_arrival_us = arrived_us;
        g_rx_tail = (uint8_t)(tail + 1u);
    }
    if (MPS2_UART0->state & CMSDK_UART_STATE_RXFULL) { /* the ring had filled up */
        const uint32_t pm = irq_save();
        uart_rx_take();
        MPS2_UART0->ctrl |= CMSDK_UART_CTRL_RXIE;
        irq_restore(pm);
    }
    const uint32_t now_us = bus_us();
    const bool held = request_incomplete(rtu) && now_us - g_last_arrival_us < QEMU_STALL_US;
    mb_server_poll(&g_pad.mb, held ? rtu->last_rx_us : now_us);
}

static void control_service(void) {
    const uint32_t ticks = g_pad.ticks;
    const uint64_t c0 = bus_cycles64();
    pad_poll_control(&g_pad);
    if (g_pad.ticks == ticks) {
        return;
    }
    g_stats.tick_ns = (uint32_t)(bus_cycles64() - c0) * NS_PER_CYCLE;
    if (g_stats.tick_ns > g_stats.tick_max_ns) {
        g_stats.tick_max_ns = g_stats.tick_ns;
    }
    if (_sstack != QEMU_STACK_PAINT) {
        qemu_panic("STACK OVERFLOW (canary at the bottom of the stack overwritten)");
    }
    g_stats.stack_peak_b = stack_peak_b();
}

static void boot_args(float *ambient_c, uint32_t *seed) {
    g_time_scale = 1.0;
    *ambient_c = 20.0f;
    *seed = 1u;
    if (g_sim_args.magic == SIM_ARGS_MAGIC) {
        const uint32_t ts = g_sim_args.time_scale_x10;
        g_time_scale = (ts >= 1u && ts <= 10000u) ? (double)ts * 0.1 : 1.0;
        *ambient_c = (float)g_sim_args.ambient_cdegc * 0.01f;
        *seed = g_sim_args.seed;
    }
}

int main(void) {
    float ambient_c;
    uint32_t seed;
    boot_args(&ambient_c, &seed);
    plant_init(&g_plant, ambient_c, seed);
    g_world.plant = &g_plant;
    g_world.time_scale = &g_time_scale;
    g_world.stats = &g_stats;
    g_stats.stack_size_b = (uint16_t)((uintptr_t)&_estack - (uintptr_t)&_sstack);

    MPS2_TIMER1->reload = 0xFFFFFFFFu;
    MPS2_TIMER1->value = 0xFFFFFFFFu;
    MPS2_TIMER1->ctrl = CMSDK_TIMER_CTRL_EN;
    MPS2_TIMER0->reload = CYCLES_PER_MS - 1u;
    MPS2_TIMER0->value = CYCLES_PER_MS - 1u;
    MPS2_TIMER0->ctrl = CMSDK_TIMER_CTRL_EN | CMSDK_TIMER_CTRL_IE;
    MPS2_UART1->bauddiv = MPS2_SYSCLK_HZ / BAUD;
    MPS2_UART1->ctrl = CMSDK_UART_CTRL_TXEN;
    MPS2_UART0->bauddiv = MPS2_SYSCLK_HZ / BAUD;
    MPS2_UART0->ctrl = CMSDK_UART_CTRL_TXEN | CMSDK_UART_CTRL_RXEN | CMSDK_UART_CTRL_RXIE;
    /* Empty the receive register. On QEMU this read is also what tells the character backend
     * the UART now takes bytes: enabling RX alone does not, and bytes that came before would
     * wait until something else woke QEMU's main loop. */
    (void)MPS2_UART0->data;
    NVIC_ISER0 = (1u << MPS2_IRQ_UART0_RX) | (1u << MPS2_IRQ_TIMER0);

    pad_cfg_t cfg;
    pad_cfg_default(&cfg);
    if (pad_init(&g_pad, &g_hal, &cfg) != PAD_OK) {
        qemu_panic("pad_init failed");
    }
    qemu_diag_puts("padfw-qemu: firmware up");
    qemu_diag_hex(", stack bytes", g_stats.stack_size_b);
    qemu_diag_puts("\n");

    uint32_t last_us = bus_us();
    for (;;) {
        bus_service();
        const uint32_t now_us = bus_us();
        uint32_t dt_us = now_us - last_us;
        last_us = now_us;
        g_plant_lag_us += dt_us > MAX_CATCH_UP_US ? MAX_CATCH_UP_US : dt_us;
        /* plant steps of 10 simulated ms = 10 000 / time_scale bus microseconds */
        const uint32_t step_us = (uint32_t)((double)(PLANT_STEP_MS * 1000u) / g_time_scale);
        const uint32_t step = step_us > 0u ? step_us : 1u;
        bool stepped = false;
        while (g_plant_lag_us >= step) {
            g_plant_lag_us -= step;
            plant_step(&g_plant, (float)PLANT_STEP_MS * 0.001f);
            control_service();
            bus_service();
            stepped = true;
            if (g_plant_lag_us > MAX_CATCH_UP_US) {
                g_plant_lag_us = MAX_CATCH_UP_US;
            }
        }
        if (!stepped) {
            __asm volatile("wfi"); /* the 1 ms timer or a received byte wakes us */
        }
    }
}
