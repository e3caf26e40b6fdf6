/* The STM32G071 port's peripheral set-up (ports/stm32g0/stm32g0_config.c), run on the host
 * against a fake register file (STM32G0_FAKE_REGS): what each init function wrote, decoded
 * back into the physical quantities it is meant to produce. The fake plays the hardware only
 * where the code waits for it (PLL lock, clock switch, ADC calibration and ready flags). */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "regmap.h"
#include "stm32g0_board.h"
#include "stm32g0_regs.h"
#include "test_util.h"

stm32g0_fake_t g_stm32g0_fake;
static int g_pll_locks = 1;   /* 0: the PLL never locks */
static int g_adcal_seen = 0;

void stm32g0_fake_hw(void) {
    stm32g0_fake_t *f = &g_stm32g0_fake;
    if ((f->rcc.cr & RCC_CR_PLLON) && g_pll_locks) {
        f->rcc.cr |= RCC_CR_PLLRDY;
    }
    f->rcc.cfgr = (f->rcc.cfgr & ~RCC_CFGR_SWS_MASK) | ((f->rcc.cfgr & RCC_CFGR_SW_MASK) << RCC_CFGR_SWS_SHIFT);
    if (f->adc.cr & ADC_CR_ADCAL) {
        g_adcal_seen = 1;
        f->adc.cr &= ~ADC_CR_ADCAL;
        f->adc.isr |= ADC_ISR_EOCAL;
    }
    if (f->adc.chselr != 0u) {
        f->adc.isr |= ADC_ISR_CCRDY;
    }
    if (f->adc.cr & ADC_CR_ADEN) {
        f->adc.isr |= ADC_ISR_ADRDY;
    }
}

static void fake_reset(void) {
    memset(&g_stm32g0_fake, 0, sizeof g_stm32g0_fake);
    g_pll_locks = 1;
    g_adcal_seen = 0;
}

static uint32_t field(uint32_t v, unsigned shift, unsigned bits) {
    return (v >> shift) & ((1u << bits) - 1u);
}

static uint32_t gpio_mode_of(const gpio_regs_t *g, unsigned pin) {
    return field(g->moder, 2u * pin, 2u);
}

static uint32_t gpio_af_of(const gpio_regs_t *g, unsigned pin) {
    return field(g->afr[pin >> 3], 4u * (pin & 7u), 4u);
}

static void test_clock_tree_is_hsi16_pll_64mhz_with_two_wait_states(void) {
    fake_reset();
    CHECK(stm32g0_clock_init() == PAD_OK);
    const stm32g0_fake_t *f = &g_stm32g0_fake;
    CHECK(field(f->flash.acr, 0, 3) == 2u);
    CHECK(f->flash.acr & FLASH_ACR_PRFTEN);
    const uint32_t pll = f->rcc.pllcfgr;
    CHECK(field(pll, 0, 2) == 2u); /* HSI16 */
    const double m = field(pll, 4, 3) + 1.0, n = field(pll, 8, 7), r = field(pll, 29, 3) + 1.0;
    const double vco_hz = 16e6 / m * n;
    CHECK_MSG(vco_hz >= 64e6 && vco_hz <= 344e6, "VCO %.0f Hz outside 64..344 MHz", vco_hz);
    CHECK_MSG(16e6 / m >= 2.66e6 && 16e6 / m <= 16e6, "PLL input %.0f Hz", 16e6 / m);
    CHECK_MSG(vco_hz / r == 64e6, "SYSCLK %.0f Hz", vco_hz / r);
    CHECK(pll & RCC_PLLCFGR_PLLREN);
    CHECK(field(f->rcc.cfgr, 0, 3) == RCC_CFGR_SW_PLLRCLK);
    CHECK(field(f->rcc.cfgr, 8, 4) == 0u && field(f->rcc.cfgr, 12, 3) == 0u); /* HCLK = PCLK = SYSCLK */
    CHECK((f->rcc.apbenr2 & (RCC_APBENR2_TIM1EN | RCC_APBENR2_USART1EN | RCC_APBENR2_ADCEN)) ==
          (RCC_APBENR2_TIM1EN | RCC_APBENR2_USART1EN | RCC_APBENR2_ADCEN));
    CHECK(f->rcc.ahbenr & RCC_AHBENR_DMA1EN);
}

static void test_clock_init_gives_up_on_a_pll_that_never_locks(void) {
    fake_reset();
    g_pll_locks = 0;
    CHECK(stm32g0_clock_init() == PAD_ERR_HAL);
    CHECK(field(g_stm32g0_fake.rcc.cfgr, 0, 3) == 0u); /* still on HSISYS */
}

static void test_systick_is_1ms_and_bus_timer_1mhz(void) {
    fake_reset();
    stm32g0_systick_init();
    stm32g0_bus_timer_init();
    const stm32g0_fake_t *f = &g_stm32g0_fake;
    CHECK_MSG((f->systick.rvr + 1u) * 1000u == STM32G0_SYSCLK_HZ, "SysTick reload %u", (unsigned)f->systick.rvr);
    CHECK(f->systick.csr == (SYSTICK_CSR_CLKSOURCE_CPU | SYSTICK_CSR_TICKINT | SYSTICK_CSR_ENABLE));
    CHECK(STM32G0_SYSCLK_HZ / (f->tim2.psc + 1u) == 1000000u);
    CHECK(f->tim2.arr == 0xFFFFFFFFu && (f->tim2.cr1 & TIM_CR1_CEN));
}

static void test_pins_are_in_their_alternate_functions(void) {
    fake_reset();
    stm32g0_gpio_init();
    const stm32g0_fake_t *f = &g_stm32g0_fake;
    for (unsigned pin = 8; pin <= 11; pin++) { /* TIM1_CH1..4 */
        CHECK_MSG(gpio_mode_of(&f->gpio[0], pin) == GPIO_MODE_AF && gpio_af_of(&f->gpio[0], pin) == 2u, "PA%u", pin);
    }
    for (unsigned pin = 0; pin <= 3; pin++) { /* PH */
        CHECK_MSG(gpio_mode_of(&f->gpio[2], pin) == GPIO_MODE_OUTPUT, "PC%u", pin);
    }
    CHECK(gpio_mode_of(&f->gpio[1], 6) == GPIO_MODE_AF && gpio_af_of(&f->gpio[1], 6) == 0u); /* USART1_TX */
    CHECK(gpio_mode_of(&f->gpio[1], 7) == GPIO_MODE_AF && gpio_af_of(&f->gpio[1], 7) == 0u); /* USART1_RX */
    CHECK(gpio_mode_of(&f->gpio[0], 12) == GPIO_MODE_AF && gpio_af_of(&f->gpio[0], 12) == 1u); /* USART1_DE */
    CHECK(gpio_mode_of(&f->gpio[0], 5) == GPIO_MODE_OUTPUT); /* LED */
    CHECK(gpio_mode_of(&f->gpio[2], 6) == GPIO_MODE_OUTPUT && gpio_mode_of(&f->gpio[2], 8) == GPIO_MODE_OUTPUT);
    CHECK(gpio_mode_of(&f->gpio[2], 5) == GPIO_MODE_ANALOG); /* supply */
    for (uint8_t ch = 0; ch < REGMAP_CHANNELS; ch++) {
        CHECK(stm32g0_adc_channel(ch, PAD_ADC_FACE) <= 18u);
    }
}

static void test_pwm_is_25khz_with_2560_steps_and_no_dead_time(void) {
    fake_reset();
    stm32g0_pwm_init();
    const tim_regs_t *t = &g_stm32g0_fake.tim1;
    const double f_hz = (double)STM32G0_SYSCLK_HZ / ((t->psc + 1u) * (t->arr + 1u));
    CHECK_MSG(f_hz == 25000.0, "PWM %.1f Hz", f_hz);
    CHECK_MSG(t->arr + 1u == 2560u && log2(t->arr + 1.0) > 11.0, "resolution %u steps", (unsigned)(t->arr + 1u));
    CHECK(field(t->ccmr1, 4, 3) == TIM_CCMR_OC_PWM1 && field(t->ccmr1, 12, 3) == TIM_CCMR_OC_PWM1);
    CHECK(field(t->ccmr2, 4, 3) == TIM_CCMR_OC_PWM1 && field(t->ccmr2, 12, 3) == TIM_CCMR_OC_PWM1);
    CHECK((t->ccmr1 & (TIM_CCMR_OCPE | TIM_CCMR_OCPE << 8)) == (TIM_CCMR_OCPE | TIM_CCMR_OCPE << 8));
    CHECK(t->ccer == 0x1111u); /* CC1E..CC4E, active high, no complementary outputs */
    CHECK(field(t->bdtr, 0, 8) == 0u); /* DTG: the DRV8874 makes its own dead time */
    CHECK(t->bdtr & TIM_BDTR_MOE);
    CHECK((t->bdtr & (TIM_BDTR_OSSR | TIM_BDTR_OSSI)) == (TIM_BDTR_OSSR | TIM_BDTR_OSSI));
    CHECK((t->cr1 & (TIM_CR1_CEN | TIM_CR1_ARPE)) == (TIM_CR1_CEN | TIM_CR1_ARPE));
    for (unsigned i = 0; i < 4; i++) {
        CHECK(t->ccr[i] == 0u); /* outputs start off */
    }
}

static void test_pwm_duty_goes_to_ccr_and_sign_to_ph(void) {
    fake_reset();
    stm32g0_pwm_init();
    const stm32g0_fake_t *f = &g_stm32g0_fake;
    CHECK(stm32g0_pwm_write(0, 500) == 0);
    CHECK(f->tim1.ccr[0] == 1280u);
    CHECK(f->gpio[2].bsrr == (1u << 16)); /* PC0 low: heat */
    CHECK(stm32g0_pwm_write(3, -1000) == 0);
    CHECK(f->tim1.ccr[3] == f->tim1.arr + 1u); /* 100 %: CCR above ARR keeps the output high */
    CHECK(f->gpio[2].bsrr == (1u << 3)); /* PC3 high: cool */
    CHECK(stm32g0_pwm_write(2, 1) == 0 && f->tim1.ccr[2] == 2u);
    CHECK(stm32g0_pwm_write(1, 1001) == PAD_ERR_INVALID_ARG);
    CHECK(stm32g0_pwm_write(4, 0) == PAD_ERR_INVALID_ARG);
}

static void test_adc_converts_13_inputs_in_one_dma_sequence(void) {
    fake_reset();
    static volatile uint16_t buf[STM32G0_ADC_INPUTS];
    CHECK(stm32g0_adc_init(buf) == PAD_OK);
    const stm32g0_fake_t *f = &g_stm32g0_fake;
    const adc_regs_t *a = &f->adc;
    const uint32_t want = (1u << 0) | (1u << 1) | (1u << 4) | (1u << 6) | (1u << 7) | (1u << 8) | (1u << 9) |
                          (1u << 10) | (1u << 11) | (1u << 15) | (1u << 16) | (1u << 17) | (1u << 18);
    CHECK_MSG(a->chselr == want, "CHSELR 0x%05x", (unsigned)a->chselr);
    CHECK((a->cfgr1 & ADC_CFGR1_CHSELRMOD) == 0u); /* bitmap mode: more than 8 channels */
    CHECK(field(a->cfgr1, 3, 2) == 0u);            /* 12 bit */
    CHECK((a->cfgr1 & (ADC_CFGR1_DMAEN | ADC_CFGR1_DMACFG | ADC_CFGR1_CONT)) ==
          (ADC_CFGR1_DMAEN | ADC_CFGR1_DMACFG | ADC_CFGR1_CONT));
    CHECK(g_adcal_seen);
    CHECK((a->cr & (ADC_CR_ADEN | ADC_CR_ADSTART | ADC_CR_ADVREGEN)) == (ADC_CR_ADEN | ADC_CR_ADSTART | ADC_CR_ADVREGEN));
    /* oversampling 16x >> 4 keeps 12 bits; ADC clock PCLK / 2 */
    const uint32_t ratio = 2u << field(a->cfgr2, 2, 3), shift = field(a->cfgr2, 5, 4);
    CHECK_MSG((a->cfgr2 & ADC_CFGR2_OVSE) && ratio == 16u && shift == 4u, "OVSR x%u >> %u", (unsigned)ratio, (unsigned)shift);
    CHECK(field(a->cfgr2, 30, 2) == 1u);
    /* one full sequence, 160.5 + 12.5 cycles per sample, well inside a 100 ms control tick */
    const double seq_ms = (160.5 + 12.5) * ratio * STM32G0_ADC_INPUTS / (STM32G0_SYSCLK_HZ / 2.0) * 1e3;
    CHECK_MSG(field(a->smpr, 0, 3) == 7u && seq_ms < 2.0, "SMP %u, sequence %.2f ms", (unsigned)field(a->smpr, 0, 3), seq_ms);
    const dma_channel_regs_t *d = &f->dma1.ch[0];
    CHECK(f->dmamux.ccr[0] == 5u); /* ADC request into DMA channel 1 */
    CHECK(d->cpar == (uint32_t)(uintptr_t)&f->adc.dr && d->cmar == (uint32_t)(uintptr_t)buf);
    CHECK(d->cndtr == STM32G0_ADC_INPUTS);
    const uint32_t ccr_want = DMA_CCR_PSIZE_16 | DMA_CCR_MSIZE_16 | DMA_CCR_MINC | DMA_CCR_CIRC | DMA_CCR_EN;
    CHECK((d->ccr & ccr_want) == ccr_want && (d->ccr & DMA_CCR_DIR_FROM_MEM) == 0u);
    /* every (input, channel) has its own slot, in conversion (ascending channel) order */
    unsigned seen = 0;
    for (uint8_t ch = 0; ch < REGMAP_CHANNELS; ch++) {
        for (int in = PAD_ADC_FACE; in <= PAD_ADC_CURRENT; in++) {
            const uint8_t s = stm32g0_adc_slot(ch, (pad_adc_input_t)in);
            CHECK(s < STM32G0_ADC_INPUTS && !(seen & (1u << s)));
            seen |= 1u << s;
        }
    }
    CHECK(stm32g0_adc_slot(0, PAD_ADC_SUPPLY) == 12u && stm32g0_adc_slot(0, PAD_ADC_FACE) == 0u);
    CHECK(stm32g0_adc_slot(3, PAD_ADC_FACE) == 3u && stm32g0_adc_slot(0, PAD_ADC_CURRENT) == 8u);
}

static void test_usart_is_19200_8n1_with_de_and_t35_receiver_timeout(void) {
    fake_reset();
    stm32g0_usart_init(19200u);
    const stm32g0_fake_t *f = &g_stm32g0_fake;
    const usart_regs_t *u = &f->usart1;
    const double baud = (double)STM32G0_SYSCLK_HZ / u->brr;
    CHECK_MSG(u->brr == 3333u && fabs(baud / 19200.0 - 1.0) < 1e-3, "BRR %u -> %.1f baud", (unsigned)u->brr, baud);
    CHECK((u->cr1 & (USART_CR1_M0 | USART_CR1_PCE | (1u << 28))) == 0u); /* 8N1, as the pad service speaks */
    CHECK(field(u->cr2, 12, 2) == 0u); /* 1 stop bit */
    const uint32_t want_cr1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE | USART_CR1_RTOIE;
    CHECK((u->cr1 & want_cr1) == want_cr1);
    /* receiver timeout at the framer's t3.5: 3.5 characters x 11 bits = 38.5 bit times, rounded
     * up (never before the framer ends the frame; 8N1's own 3.5 characters are 35 bit times) */
    CHECK(u->cr2 & USART_CR2_RTOEN);
    CHECK_MSG(field(u->rtor, 0, 24) == 39u, "RTOR %u bit times", (unsigned)field(u->rtor, 0, 24));
    /* DE: asserted 10 us before the start bit, held 10 us after the stop bit, in 1/16 bits */
    CHECK((u->cr3 & USART_CR3_DEM) && !(u->cr3 & (1u << 15)));
    const double sample_us = 1e6 / (19200.0 * 16.0);
    const double deat_us = field(u->cr1, 21, 5) * sample_us, dedt_us = field(u->cr1, 16, 5) * sample_us;
    CHECK_MSG(deat_us >= 10.0 && deat_us < 10.0 + sample_us, "DEAT %.2f us", deat_us);
    CHECK_MSG(dedt_us >= 10.0 && dedt_us < 10.0 + sample_us, "DEDT %.2f us", dedt_us);
    /* replies by DMA channel 2 from USART1_TX's request, interrupt line 27 */
    CHECK(u->cr3 & USART_CR3_DMAT);
    CHECK(f->dmamux.ccr[1] == 51u && f->dma1.ch[1].cpar == (uint32_t)(uintptr_t)&f->usart1.tdr);
    CHECK(f->nvic.iser == (1u << 27));
}

static void test_usart_timing_above_19200_is_the_fixed_1750us(void) {
    fake_reset();
    stm32g0_usart_init(115200u);
    const usart_regs_t *u = &g_stm32g0_fake.usart1;
    CHECK_MSG(u->brr == 556u, "BRR %u", (unsigned)u->brr);
    CHECK(fabs((double)STM32G0_SYSCLK_HZ / u->brr / 115200.0 - 1.0) < 1e-3);
    CHECK(stm32g0_usart_rto_bits(115200u) == 202u); /* 1.75 ms x 115200 = 201.6 */
    CHECK(stm32g0_usart_de_samples(1000u, 115200u) == USART_CR1_DE_MAX); /* the field saturates */
}

static void test_usart_send_starts_dma_and_refuses_while_busy(void) {
    fake_reset();
    stm32g0_usart_init(19200u);
    static const uint8_t msg[8] = {1, 4, 0, 0, 0, 80, 0x30, 0x36};
    dma_channel_regs_t *d = &g_stm32g0_fake.dma1.ch[1];
    CHECK(!stm32g0_usart_busy());
    CHECK(stm32g0_usart_send(msg, 8) == 8);
    CHECK(d->cndtr == 8u && d->cmar == (uint32_t)(uintptr_t)msg);
    CHECK((d->ccr & (DMA_CCR_EN | DMA_CCR_DIR_FROM_MEM | DMA_CCR_MINC)) == (DMA_CCR_EN | DMA_CCR_DIR_FROM_MEM | DMA_CCR_MINC));
    CHECK(stm32g0_usart_busy() && stm32g0_usart_send(msg, 8) == PAD_ERR_HAL);
    d->cndtr = 0u; /* the DMA finished */
    CHECK(stm32g0_usart_send(msg, 4) == 4 && d->cndtr == 4u);
}

static void test_iwdg_period_is_256ms(void) {
    fake_reset();
    CHECK(stm32g0_iwdg_init(STM32G0_IWDG_TIMEOUT_MS) == PAD_OK);
    const iwdg_regs_t *w = &g_stm32g0_fake.iwdg;
    const uint32_t period_us = stm32g0_iwdg_period_us(w->pr, w->rlr);
    CHECK_MSG(period_us == 256000u, "PR %u RLR %u -> %u us", (unsigned)w->pr, (unsigned)w->rlr, (unsigned)period_us);
    CHECK(w->pr <= 6u && w->rlr <= 0xFFFu);
    CHECK(w->kr == IWDG_KEY_REFRESH); /* started, unlocked, configured, then refreshed */
    /* the LSI can be 34 kHz: the period stays above two control ticks */
    CHECK((double)(4u << w->pr) * (w->rlr + 1u) / 34000.0 > 0.200);
    CHECK(stm32g0_iwdg_init(10000u) == PAD_OK);
    CHECK(fabs(stm32g0_iwdg_period_us(w->pr, w->rlr) / 1e6 - 10.0) < 0.01);
    CHECK(stm32g0_iwdg_init(40000u) == PAD_ERR_INVALID_ARG); /* above 256 x 4096 / 32 kHz */
}

static void test_reset_reason_reads_and_clears_rcc_csr(void) {
    fake_reset();
    g_stm32g0_fake.rcc.csr = RCC_CSR_IWDGRSTF | RCC_CSR_PINRSTF;
    CHECK(stm32g0_reset_reason() == REGMAP_RESET_REASON_WATCHDOG);
    CHECK(g_stm32g0_fake.rcc.csr & RCC_CSR_RMVF);
    g_stm32g0_fake.rcc.csr = RCC_CSR_PWRRSTF | RCC_CSR_PINRSTF;
    CHECK(stm32g0_reset_reason() == REGMAP_RESET_REASON_POWER_ON);
    g_stm32g0_fake.rcc.csr = RCC_CSR_SFTRSTF | RCC_CSR_PINRSTF;
    CHECK(stm32g0_reset_reason() == REGMAP_RESET_REASON_SOFTWARE);
}

int main(void) {
    test_clock_tree_is_hsi16_pll_64mhz_with_two_wait_states();
    test_clock_init_gives_up_on_a_pll_that_never_locks();
    test_systick_is_1ms_and_bus_timer_1mhz();
    test_pins_are_in_their_alternate_functions();
    test_pwm_is_25khz_with_2560_steps_and_no_dead_time();
    test_pwm_duty_goes_to_ccr_and_sign_to_ph();
    test_adc_converts_13_inputs_in_one_dma_sequence();
    test_usart_is_19200_8n1_with_de_and_t35_receiver_timeout();
    test_usart_timing_above_19200_is_the_fixed_1750us();
    test_usart_send_starts_dma_and_refuses_while_busy();
    test_iwdg_period_is_256ms();
    test_reset_reason_reads_and_clears_rcc_csr();
    TEST_END();
}
