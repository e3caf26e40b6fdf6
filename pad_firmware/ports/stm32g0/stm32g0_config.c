/* Peripheral set-up of the STM32G071 port (register level, RM0444; see stm32g0_regs.h for the
 * chapters). Everything here also runs on the host against the fake register file. */
#include "stm32g0_board.h"

#include <stddef.h>

#include "mb_rtu.h"
#include "regmap.h"
#include "stm32g0_regs.h"

#define WAIT_LOOPS 100000u
#define PORT_A 0u
#define PORT_B 1u
#define PORT_C 2u

typedef struct pin {
    uint8_t port;
    uint8_t pin;
} pin_t;

static const pin_t k_pwm_pins[REGMAP_CHANNELS] = {{PORT_A, 8}, {PORT_A, 9}, {PORT_A, 10}, {PORT_A, 11}};
static const pin_t k_dir_pins[REGMAP_CHANNELS] = {{PORT_C, 0}, {PORT_C, 1}, {PORT_C, 2}, {PORT_C, 3}};
static const pin_t k_sleep_pin = {PORT_C, 6};
static const pin_t k_load_pin = {PORT_C, 8};
static const pin_t k_led_pin = {PORT_A, 5};
#define AF_TIM1 2u
#define AF_USART1_TXRX 0u
#define AF_USART1_DE 1u
static const pin_t k_usart_tx = {PORT_B, 6}, k_usart_rx = {PORT_B, 7}, k_usart_de = {PORT_A, 12};

/* ADC channel per (input, channel) and the pin it is on. */
typedef struct adc_in {
    uint8_t channel;
    pin_t pin;
} adc_in_t;
static const adc_in_t k_adc[3][REGMAP_CHANNELS] = {
    [PAD_ADC_FACE] = {{0, {PORT_A, 0}}, {1, {PORT_A, 1}}, {4, {PORT_A, 4}}, {6, {PORT_A, 6}}},
    [PAD_ADC_SINK] = {{7, {PORT_A, 7}}, {8, {PORT_B, 0}}, {9, {PORT_B, 1}}, {10, {PORT_B, 2}}},
    [PAD_ADC_CURRENT] = {{11, {PORT_B, 10}}, {15, {PORT_B, 11}}, {16, {PORT_B, 12}}, {17, {PORT_C, 4}}},
};
static const adc_in_t k_adc_supply = {18, {PORT_C, 5}};

static gpio_regs_t *gpio_port(uint8_t port) {
    return port == PORT_A ? GPIOA : port == PORT_B ? GPIOB : GPIOC;
}

static void gpio_mode(pin_t p, uint32_t mode, uint32_t af) {
    gpio_regs_t *g = gpio_port(p.port);
    const uint32_t shift2 = 2u * p.pin;
    const uint32_t shift4 = 4u * (p.pin & 7u);
    g->afr[p.pin >> 3] = (g->afr[p.pin >> 3] & ~(0xFu << shift4)) | (af << shift4);
    g->moder = (g->moder & ~(3u << shift2)) | (mode << shift2);
}

static void gpio_write(pin_t p, bool high) {
    gpio_port(p.port)->bsrr = high ? (1u << p.pin) : (1u << (p.pin + 16u));
}

/* Spin until (*reg & mask) == want; false after WAIT_LOOPS (a peripheral that never answers). */
static bool wait_bits(const reg32_t *reg, uint32_t mask, uint32_t want) {
    for (uint32_t i = 0; i < WAIT_LOOPS; i++) {
        if ((*reg & mask) == want) {
            return true;
        }
#ifdef STM32G0_FAKE_REGS
        stm32g0_fake_hw();
#endif
    }
    return false;
}

/* ---- clocks (RCC chapter: "Clocks", PLL; FLASH chapter: read access latency) -------------- */
pad_err_t stm32g0_clock_init(void) {
    /* More wait states before the faster clock, never after. */
    FLASH_R->acr = (FLASH_R->acr & ~FLASH_ACR_LATENCY_MASK) | STM32G0_FLASH_WS | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN;
    if (!wait_bits(&FLASH_R->acr, FLASH_ACR_LATENCY_MASK, STM32G0_FLASH_WS)) {
        return PAD_ERR_HAL;
    }
    /* HSI16 (on at reset) / M = 1 -> 16 MHz into the PLL; VCO x8 = 128 MHz; R = 2 -> 64 MHz. */
    RCC->pllcfgr = RCC_PLLCFGR_PLLSRC_HSI16 | (0u << RCC_PLLCFGR_PLLM_SHIFT) |
                   (STM32G0_PLL_N << RCC_PLLCFGR_PLLN_SHIFT) | RCC_PLLCFGR_PLLREN |
                   ((STM32G0_PLL_R - 1u) << RCC_PLLCFGR_PLLR_SHIFT);
    RCC->cr |= RCC_CR_PLLON;
    if (!wait_bits(&RCC->cr, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        return PAD_ERR_HAL;
    }
    RCC->cfgr = (RCC->cfgr & ~(RCC_CFGR_SW_MASK | RCC_CFGR_HPRE_MASK | RCC_CFGR_PPRE_MASK)) | RCC_CFGR_SW_PLLRCLK;
    if (!wait_bits(&RCC->cfgr, RCC_CFGR_SWS_MASK, RCC_CFGR_SW_PLLRCLK << RCC_CFGR_SWS_SHIFT)) {
        return PAD_ERR_HAL;
    }
    RCC->iopenr |= RCC_IOPENR_GPIOAEN | RCC_IOPENR_GPIOBEN | RCC_IOPENR_GPIOCEN;
    RCC->ahbenr |= RCC_AHBENR_DMA1EN;
    RCC->apbenr1 |= RCC_APBENR1_TIM2EN;
    RCC->apbenr2 |= RCC_APBENR2_TIM1EN | RCC_APBENR2_USART1EN | RCC_APBENR2_ADCEN;
    return PAD_OK;
}

void stm32g0_systick_init(void) {
    SYSTICK->rvr = STM32G0_SYSCLK_HZ / 1000u - 1u;
    SYSTICK->cvr = 0u;
    SYSTICK->csr = SYSTICK_CSR_CLKSOURCE_CPU | SYSTICK_CSR_TICKINT | SYSTICK_CSR_ENABLE;
}

void stm32g0_bus_timer_init(void) {
    TIM2->psc = STM32G0_SYSCLK_HZ / 1000000u - 1u;
    TIM2->arr = 0xFFFFFFFFu; /* TIM2 is the 32-bit one: wraps like bus_clock_us */
    TIM2->egr = TIM_EGR_UG;  /* load the prescaler now, not at the first overflow */
    TIM2->cr1 = TIM_CR1_CEN;
}

/* ---- GPIO ----------------------------------------------------------------------------- */
void stm32g0_gpio_init(void) {
    /* Outputs low before they become outputs: bridges asleep, load switch open, PH = heat. */
    stm32g0_bridges_enable(false);
    stm32g0_led_set(false);
    for (uint8_t i = 0; i < REGMAP_CHANNELS; i++) {
        gpio_write(k_dir_pins[i], false);
        gpio_mode(k_dir_pins[i], GPIO_MODE_OUTPUT, 0u);
        gpio_mode(k_pwm_pins[i], GPIO_MODE_AF, AF_TIM1);
    }
    gpio_mode(k_sleep_pin, GPIO_MODE_OUTPUT, 0u);
    gpio_mode(k_load_pin, GPIO_MODE_OUTPUT, 0u);
    gpio_mode(k_led_pin, GPIO_MODE_OUTPUT, 0u);
    gpio_mode(k_usart_tx, GPIO_MODE_AF, AF_USART1_TXRX);
    gpio_mode(k_usart_rx, GPIO_MODE_AF, AF_USART1_TXRX);
    gpio_mode(k_usart_de, GPIO_MODE_AF, AF_USART1_DE);
    for (uint8_t k = 0; k < 3u; k++) {
        for (uint8_t i = 0; i < REGMAP_CHANNELS; i++) {
            gpio_mode(k_adc[k][i].pin, GPIO_MODE_ANALOG, 0u);
        }
    }
    gpio_mode(k_adc_supply.pin, GPIO_MODE_ANALOG, 0u);
}

void stm32g0_led_set(bool on) {
    gpio_write(k_led_pin, on);
}

void stm32g0_bridges_enable(bool on) {
    gpio_write(k_sleep_pin, on);
    gpio_write(k_load_pin, on);
}

/* ---- PWM (TIM1 chapter: PWM mode, TIMx_CCMRx, TIMx_CCER, TIMx_BDTR) ------------------------ */
void stm32g0_pwm_init(void) {
    TIM1->psc = 0u;
    TIM1->arr = STM32G0_PWM_STEPS - 1u;
    const uint32_t oc = (TIM_CCMR_OC_PWM1 << 4) | TIM_CCMR_OCPE; /* channel 1/3 field; 2/4 at << 8 */
    TIM1->ccmr1 = oc | (oc << 8);
    TIM1->ccmr2 = oc | (oc << 8);
    for (uint8_t i = 0; i < REGMAP_CHANNELS; i++) {
        TIM1->ccr[i] = 0u;
    }
    TIM1->ccer = (1u << 0) | (1u << 4) | (1u << 8) | (1u << 12); /* CC1E..CC4E, active high */
    /* MOE: outputs on. OSSR/OSSI: a disabled or idle channel still drives its inactive (low)
     * level, so EN never floats. No dead time: the DRV8874 has its own. */
    TIM1->bdtr = TIM_BDTR_MOE | TIM_BDTR_OSSR | TIM_BDTR_OSSI | (STM32G0_PWM_DEAD_TIME_NS & TIM_BDTR_DTG_MASK);
    TIM1->egr = TIM_EGR_UG;
    TIM1->cr1 = TIM_CR1_ARPE | TIM_CR1_CEN;
}

int32_t stm32g0_pwm_write(uint8_t ch, int16_t duty_permille) {
    if (ch >= REGMAP_CHANNELS || duty_permille < -1000 || duty_permille > 1000) {
        return PAD_ERR_INVALID_ARG;
    }
    const uint32_t mag = (uint32_t)(duty_permille < 0 ? -duty_permille : duty_permille);
    TIM1->ccr[ch] = mag * STM32G0_PWM_STEPS / 1000u;
    gpio_write(k_dir_pins[ch], duty_permille < 0); /* PH low: heat (current into the face) */
    return 0;
}

/* ---- ADC + DMA (ADC chapter: regulator start-up, calibration, on-off control, channel
 *      selection in CHSELRMOD = 0, oversampler, DMA circular mode) --------------------------- */
static uint32_t adc_chselr(void) {
    uint32_t mask = 1u << k_adc_supply.channel;
    for (uint8_t k = 0; k < 3u; k++) {
        for (uint8_t i = 0; i < REGMAP_CHANNELS; i++) {
            mask |= 1u << k_adc[k][i].channel;
        }
    }
    return mask;
}

uint8_t stm32g0_adc_channel(uint8_t ch, pad_adc_input_t input) {
    return input == PAD_ADC_SUPPLY ? k_adc_supply.channel : k_adc[input][ch & 3u].channel;
}

/* CHSELRMOD = 0, SCANDIR = 0: channels convert in ascending order, so a channel's place in
 * the DMA buffer is the number of selected channels below it. */
uint8_t stm32g0_adc_slot(uint8_t ch, pad_adc_input_t input) {
    const uint32_t below = adc_chselr() & ((1u << stm32g0_adc_channel(ch, input)) - 1u);
    uint8_t n = 0;
    for (uint32_t m = below; m != 0u; m &= m - 1u) {
        n++;
    }
    return n;
}

static void delay_cycles(uint32_t n) {
    for (volatile uint32_t i = 0; i < n / 4u; i++) {
    }
}

pad_err_t stm32g0_adc_init(volatile uint16_t *buf) {
    adc_regs_t *a = ADC1;
    /* PCLK / 2 = 32 MHz (<= 35 MHz); 16x oversampling, >> 4: 12-bit averages. */
    a->cfgr2 = ADC_CFGR2_CKMODE_PCLK_DIV2 | ADC_CFGR2_OVSE | (3u << ADC_CFGR2_OVSR_SHIFT) | (4u << ADC_CFGR2_OVSS_SHIFT);
    a->cr = ADC_CR_ADVREGEN;
    delay_cycles(STM32G0_SYSCLK_HZ / 1000000u * 20u); /* tADCVREG_STUP = 20 us (datasheet) */
    a->cr |= ADC_CR_ADCAL;
    if (!wait_bits(&a->cr, ADC_CR_ADCAL, 0u)) {
        return PAD_ERR_HAL;
    }
    a->cfgr1 = ADC_CFGR1_DMAEN | ADC_CFGR1_DMACFG | ADC_CFGR1_CONT | ADC_CFGR1_OVRMOD; /* 12 bit, right */
    a->smpr = ADC_SMPR_SMP1_160_5; /* 5 us at 32 MHz: the NTC dividers are 5 kOhm sources */
    a->isr = ADC_ISR_CCRDY;
    a->chselr = adc_chselr();
    if (!wait_bits(&a->isr, ADC_ISR_CCRDY, ADC_ISR_CCRDY)) {
        return PAD_ERR_HAL;
    }
    dma_channel_regs_t *d = &DMA1->ch[0];
    d->ccr = 0u;
    DMAMUX1->ccr[0] = DMAMUX_REQ_ADC;
    d->cpar = (uint32_t)(uintptr_t)&a->dr;
    d->cmar = (uint32_t)(uintptr_t)buf;
    d->cndtr = STM32G0_ADC_INPUTS;
    d->ccr = DMA_CCR_PSIZE_16 | DMA_CCR_MSIZE_16 | DMA_CCR_MINC | DMA_CCR_CIRC | DMA_CCR_PL_HIGH | DMA_CCR_EN;
    a->isr = ADC_ISR_ADRDY;
    a->cr |= ADC_CR_ADEN;
    if (!wait_bits(&a->isr, ADC_ISR_ADRDY, ADC_ISR_ADRDY)) {
        return PAD_ERR_HAL;
    }
    a->cr |= ADC_CR_ADSTART;
    return PAD_OK;
}

/* ---- USART1 (USART chapter: baud rate generation, RS-485 driver enable, receiver timeout) -- */
/* t3.5 of the core's framer in bit times, rounded up, so the receiver-timeout interrupt never
 * comes before the framer would end the frame. The framer counts 11-bit characters (fixed
 * 1.75 ms above 19200 baud), as the Modbus serial line spec does: 39 bit times at 19200, not
 * the 35 of 3.5 characters of the 10-bit 8N1 the line carries. */
uint32_t stm32g0_usart_rto_bits(uint32_t baud) {
    return (uint32_t)(((uint64_t)mb_rtu_t35_us(baud) * baud + 999999u) / 1000000u);
}

/* A DE time in sample times (1/16 bit), rounded up and limited to the 5-bit field. */
uint32_t stm32g0_usart_de_samples(uint32_t us, uint32_t baud) {
    const uint64_t s = ((uint64_t)us * baud * USART_SAMPLES_PER_BIT + 999999u) / 1000000u;
    return s > USART_CR1_DE_MAX ? USART_CR1_DE_MAX : (uint32_t)s;
}

void stm32g0_usart_init(uint32_t baud) {
    usart_regs_t *u = USART1;
    u->cr1 = 0u;                                          /* DEAT/DEDT/M/PCE only while UE = 0 */
    u->brr = (STM32G0_SYSCLK_HZ + baud / 2u) / baud;     /* OVER8 = 0: BRR = USARTDIV */
    u->rtor = stm32g0_usart_rto_bits(baud) & USART_RTOR_RTO_MASK;
    u->cr2 = USART_CR2_RTOEN;                             /* 1 stop bit */
    u->cr3 = USART_CR3_DEM | USART_CR3_DMAT;
    dma_channel_regs_t *d = &DMA1->ch[1];
    d->ccr = 0u;
    DMAMUX1->ccr[1] = DMAMUX_REQ_USART1_TX;
    d->cpar = (uint32_t)(uintptr_t)&u->tdr;
    u->cr1 = (stm32g0_usart_de_samples(STM32G0_DE_ASSERT_US, baud) << USART_CR1_DEAT_SHIFT) |
             (stm32g0_usart_de_samples(STM32G0_DE_DEASSERT_US, baud) << USART_CR1_DEDT_SHIFT) | USART_CR1_RTOIE |
             USART_CR1_RXNEIE | USART_CR1_TE | USART_CR1_RE;
    u->cr1 |= USART_CR1_UE;
    NVIC->iser = 1u << STM32G0_IRQ_USART1;
}

bool stm32g0_usart_busy(void) {
    const dma_channel_regs_t *d = &DMA1->ch[1];
    return (d->ccr & DMA_CCR_EN) != 0u && d->cndtr != 0u;
}

int32_t stm32g0_usart_send(const uint8_t *buf, uint16_t len) {
    if (stm32g0_usart_busy()) {
        return PAD_ERR_HAL;
    }
    dma_channel_regs_t *d = &DMA1->ch[1];
    d->ccr = 0u;
    d->cmar = (uint32_t)(uintptr_t)buf;
    d->cndtr = len;
    USART1->icr = USART_ICR_TCCF;
    d->ccr = DMA_CCR_MINC | DMA_CCR_DIR_FROM_MEM | DMA_CCR_EN; /* 8-bit both sides */
    return len;
}

/* ---- IWDG (IWDG chapter: key register sequence, prescaler and reload) --------------------- */
uint32_t stm32g0_iwdg_period_us(uint32_t pr, uint32_t rlr) {
    return (uint32_t)((uint64_t)(4u << pr) * (rlr + 1u) * 1000000u / IWDG_LSI_HZ);
}

pad_err_t stm32g0_iwdg_init(uint32_t timeout_ms) {
    uint32_t pr = 0;
    uint64_t rl = 0;
    for (; pr <= 6u; pr++) { /* divider 4 .. 256 */
        rl = ((uint64_t)timeout_ms * IWDG_LSI_HZ / 1000u) / (4u << pr);
        if (rl >= 1u && rl <= 4096u) {
            break;
        }
    }
    if (pr > 6u) {
        return PAD_ERR_INVALID_ARG;
    }
    IWDG->kr = IWDG_KEY_START; /* also starts LSI */
    IWDG->kr = IWDG_KEY_UNLOCK;
    IWDG->pr = pr;
    IWDG->rlr = (uint32_t)rl - 1u;
    if (!wait_bits(&IWDG->sr, 0x7u, 0u)) {
        return PAD_ERR_HAL;
    }
    IWDG->kr = IWDG_KEY_REFRESH;
    return PAD_OK;
}

void stm32g0_iwdg_feed(void) {
    IWDG->kr = IWDG_KEY_REFRESH;
}

/* ---- reset cause (RCC_CSR) --------------------------------------------------------------- */
uint16_t stm32g0_reset_reason(void) {
    const uint32_t csr = RCC->csr;
    RCC->csr = csr | RCC_CSR_RMVF;
    if (csr & (RCC_CSR_IWDGRSTF | RCC_CSR_WWDGRSTF)) {
        return REGMAP_RESET_REASON_WATCHDOG;
    }
    if (csr & RCC_CSR_SFTRSTF) {
        return REGMAP_RESET_REASON_SOFTWARE;
    }
    if (csr & RCC_CSR_PWRRSTF) {
        /* POR, PDR and BOR share this flag on the G0: a power-up is the common case. */
        return REGMAP_RESET_REASON_POWER_ON;
    }
    return REGMAP_RESET_REASON_UNKNOWN; /* NRST alone (the Nucleo's button, a debugger) */
}
