/* The STM32G071 registers the port touches, written from the reference manual RM0444
 * and the Armv6-M Architecture Reference Manual; no vendor headers.
 *
 * Cited by chapter and register name (the register description sections of each chapter);
 * section numbers drift between revisions of RM0444.
 *   memory map          "System and memory overview": peripheral register boundary addresses
 *   FLASH_ACR           "Embedded flash memory (FLASH)": read access latency, FLASH_ACR
 *   RCC                 "Reset and clock control (RCC)": RCC_CR, _CFGR, _PLLCFGR, _IOPENR,
 *                       _AHBENR, _APBENR1/2, _CSR
 *   GPIO                "General-purpose I/Os (GPIO)": GPIOx_MODER, _AFRL/H, _BSRR
 *   DMA / DMAMUX        "Direct memory access controller (DMA)": DMA_CCRx..CMARx;
 *                       "DMA request multiplexer (DMAMUX)": DMAMUX_CxCR and the table
 *                       "DMAMUX: assignment of multiplexer inputs to resources"
 *   ADC                 "Analog-to-digital converter (ADC)": ADC_ISR, _CR, _CFGR1, _CFGR2,
 *                       _SMPR, _CHSELR, _DR
 *   TIM1                "Advanced-control timer (TIM1)": TIM1_CR1 .. TIM1_BDTR
 *   TIM2                "General-purpose timers (TIM2/TIM3/TIM4)": same layout up to ARR
 *   IWDG                "Independent watchdog (IWDG)": IWDG_KR, _PR, _RLR, _SR
 *   USART               "Universal synchronous receiver transmitter (USART)" (Rev 5: §33):
 *                       USART_CR1..CR3, _BRR, _RTOR, _ISR, _ICR, _RDR, _TDR
 *   SysTick, NVIC       Armv6-M Architecture Reference Manual B3.3 (SysTick), B3.4 (NVIC);
 *                       the IRQ number from RM0444's vector table ("Interrupts and events")
 *
 * With STM32G0_FAKE_REGS defined (host unit tests) every peripheral pointer refers to a RAM
 * struct in g_stm32g0_fake instead of its bus address, so the configuration code runs on the
 * host and a test reads back what it wrote. */
#ifndef PADFW_STM32G0_REGS_H
#define PADFW_STM32G0_REGS_H

#include <stddef.h>
#include <stdint.h>

typedef volatile uint32_t reg32_t;

typedef struct flash_regs {
    reg32_t acr;
} flash_regs_t;
#define FLASH_ACR_LATENCY_MASK 0x7u
#define FLASH_ACR_PRFTEN (1u << 8)
#define FLASH_ACR_ICEN (1u << 9)

typedef struct rcc_regs {
    reg32_t cr;         /* 0x00 */
    reg32_t icscr;      /* 0x04 */
    reg32_t cfgr;       /* 0x08 */
    reg32_t pllcfgr;    /* 0x0C */
    reg32_t res0[2];    /* 0x10 */
    reg32_t cier;       /* 0x18 */
    reg32_t cifr;       /* 0x1C */
    reg32_t cicr;       /* 0x20 */
    reg32_t ioprstr;    /* 0x24 */
    reg32_t ahbrstr;    /* 0x28 */
    reg32_t apbrstr1;   /* 0x2C */
    reg32_t apbrstr2;   /* 0x30 */
    reg32_t iopenr;     /* 0x34 */
    reg32_t ahbenr;     /* 0x38 */
    reg32_t apbenr1;    /* 0x3C */
    reg32_t apbenr2;    /* 0x40 */
    reg32_t iopsmenr;   /* 0x44 */
    reg32_t ahbsmenr;   /* 0x48 */
    reg32_t apbsmenr1;  /* 0x4C */
    reg32_t apbsmenr2;  /* 0x50 */
    reg32_t ccipr;      /* 0x54 */
    reg32_t ccipr2;     /* 0x58 */
    reg32_t bdcr;       /* 0x5C */
    reg32_t csr;        /* 0x60 */
} rcc_regs_t;
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_CFGR_SW_MASK 0x7u
#define RCC_CFGR_SW_PLLRCLK 0x2u
#define RCC_CFGR_SWS_SHIFT 3
#define RCC_CFGR_SWS_MASK (0x7u << RCC_CFGR_SWS_SHIFT)
#define RCC_CFGR_HPRE_MASK (0xFu << 8)
#define RCC_CFGR_PPRE_MASK (0x7u << 12)
#define RCC_PLLCFGR_PLLSRC_HSI16 0x2u
#define RCC_PLLCFGR_PLLM_SHIFT 4   /* division factor M = PLLM + 1 */
#define RCC_PLLCFGR_PLLN_SHIFT 8   /* multiplication factor N = PLLN (8..86) */
#define RCC_PLLCFGR_PLLREN (1u << 28)
#define RCC_PLLCFGR_PLLR_SHIFT 29  /* division factor R = PLLR + 1 (PLLR = 0 is not allowed) */
#define RCC_IOPENR_GPIOAEN (1u << 0)
#define RCC_IOPENR_GPIOBEN (1u << 1)
#define RCC_IOPENR_GPIOCEN (1u << 2)
#define RCC_AHBENR_DMA1EN (1u << 0)
#define RCC_APBENR1_TIM2EN (1u << 0)
#define RCC_APBENR2_TIM1EN (1u << 11)
#define RCC_APBENR2_USART1EN (1u << 14)
#define RCC_APBENR2_ADCEN (1u << 20)
#define RCC_CSR_LSION (1u << 0)
#define RCC_CSR_RMVF (1u << 23)
#define RCC_CSR_PINRSTF (1u << 26)
#define RCC_CSR_PWRRSTF (1u << 27) /* BOR or POR/PDR */
#define RCC_CSR_SFTRSTF (1u << 28)
#define RCC_CSR_IWDGRSTF (1u << 29)
#define RCC_CSR_WWDGRSTF (1u << 30)

typedef struct gpio_regs {
    reg32_t moder;   /* 0x00: 2 bits per pin, 00 input 01 output 10 alternate 11 analog */
    reg32_t otyper;  /* 0x04 */
    reg32_t ospeedr; /* 0x08 */
    reg32_t pupdr;   /* 0x0C */
    reg32_t idr;     /* 0x10 */
    reg32_t odr;     /* 0x14 */
    reg32_t bsrr;    /* 0x18: bits 0..15 set, 16..31 reset */
    reg32_t lckr;    /* 0x1C */
    reg32_t afr[2];  /* 0x20, 0x24: 4 bits per pin */
    reg32_t brr;     /* 0x28 */
} gpio_regs_t;
#define GPIO_MODE_OUTPUT 0x1u
#define GPIO_MODE_AF 0x2u
#define GPIO_MODE_ANALOG 0x3u

typedef struct dma_channel_regs {
    reg32_t ccr;
    reg32_t cndtr;
    reg32_t cpar;
    reg32_t cmar;
    reg32_t res;
} dma_channel_regs_t;
typedef struct dma_regs {
    reg32_t isr;                 /* 0x00 */
    reg32_t ifcr;                /* 0x04 */
    dma_channel_regs_t ch[7];    /* 0x08 + 0x14 x (channel - 1) */
} dma_regs_t;
#define DMA_CCR_EN (1u << 0)
#define DMA_CCR_DIR_FROM_MEM (1u << 4)
#define DMA_CCR_CIRC (1u << 5)
#define DMA_CCR_MINC (1u << 7)
#define DMA_CCR_PSIZE_16 (1u << 8)
#define DMA_CCR_MSIZE_16 (1u << 10)
#define DMA_CCR_PL_HIGH (2u << 12)

typedef struct dmamux_regs {
    reg32_t ccr[7]; /* DMAMUX channel n feeds DMA channel n + 1 */
} dmamux_regs_t;
#define DMAMUX_REQ_ADC 5u        /* DMAMUX input table */
#define DMAMUX_REQ_USART1_TX 51u

typedef struct adc_regs {
    reg32_t isr;        /* 0x00 */
    reg32_t ier;        /* 0x04 */
    reg32_t cr;         /* 0x08 */
    reg32_t cfgr1;      /* 0x0C */
    reg32_t cfgr2;      /* 0x10 */
    reg32_t smpr;       /* 0x14 */
    reg32_t res0[2];    /* 0x18 */
    reg32_t awd1tr;     /* 0x20 */
    reg32_t awd2tr;     /* 0x24 */
    reg32_t chselr;     /* 0x28 */
    reg32_t awd3tr;     /* 0x2C */
    reg32_t res1[4];    /* 0x30 */
    reg32_t dr;         /* 0x40 */
} adc_regs_t;
#define ADC_ISR_ADRDY (1u << 0)
#define ADC_ISR_EOCAL (1u << 11)
#define ADC_ISR_CCRDY (1u << 13)
#define ADC_CR_ADEN (1u << 0)
#define ADC_CR_ADSTART (1u << 2)
#define ADC_CR_ADVREGEN (1u << 28)
#define ADC_CR_ADCAL (1u << 31)
#define ADC_CFGR1_DMAEN (1u << 0)
#define ADC_CFGR1_DMACFG (1u << 1)   /* circular DMA */
#define ADC_CFGR1_OVRMOD (1u << 12)  /* overrun: overwrite with the newest conversion */
#define ADC_CFGR1_CONT (1u << 13)
#define ADC_CFGR1_CHSELRMOD (1u << 21)
#define ADC_CFGR2_OVSE (1u << 0)
#define ADC_CFGR2_OVSR_SHIFT 2       /* ratio 2^(OVSR + 1) */
#define ADC_CFGR2_OVSS_SHIFT 5       /* right shift by OVSS bits */
#define ADC_CFGR2_CKMODE_PCLK_DIV2 (1u << 30)
#define ADC_SMPR_SMP1_160_5 0x7u     /* 160.5 ADC clock cycles */

typedef struct tim_regs {
    reg32_t cr1;    /* 0x00 */
    reg32_t cr2;    /* 0x04 */
    reg32_t smcr;   /* 0x08 */
    reg32_t dier;   /* 0x0C */
    reg32_t sr;     /* 0x10 */
    reg32_t egr;    /* 0x14 */
    reg32_t ccmr1;  /* 0x18 */
    reg32_t ccmr2;  /* 0x1C */
    reg32_t ccer;   /* 0x20 */
    reg32_t cnt;    /* 0x24 */
    reg32_t psc;    /* 0x28 */
    reg32_t arr;    /* 0x2C */
    reg32_t rcr;    /* 0x30 */
    reg32_t ccr[4]; /* 0x34 .. 0x40 */
    reg32_t bdtr;   /* 0x44 (TIM1 only) */
} tim_regs_t;
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_EGR_UG (1u << 0)
#define TIM_CCMR_OC_PWM1 0x6u   /* OCxM = 0110: active while CNT < CCRx */
#define TIM_CCMR_OCPE (1u << 3) /* preload: a new CCRx takes effect at the next update */
#define TIM_BDTR_DTG_MASK 0xFFu
#define TIM_BDTR_OSSI (1u << 10)
#define TIM_BDTR_OSSR (1u << 11)
#define TIM_BDTR_MOE (1u << 15)

typedef struct iwdg_regs {
    reg32_t kr;   /* 0x00 */
    reg32_t pr;   /* 0x04: divider 4 x 2^PR */
    reg32_t rlr;  /* 0x08: 12 bits */
    reg32_t sr;   /* 0x0C: PVU, RVU, WVU busy flags */
    reg32_t winr; /* 0x10 */
} iwdg_regs_t;
#define IWDG_KEY_START 0xCCCCu
#define IWDG_KEY_UNLOCK 0x5555u
#define IWDG_KEY_REFRESH 0xAAAAu
#define IWDG_LSI_HZ 32000u /* LSI, typical (datasheet DS12232: 29.5 .. 34 kHz) */

typedef struct usart_regs {
    reg32_t cr1;   /* 0x00 */
    reg32_t cr2;   /* 0x04 */
    reg32_t cr3;   /* 0x08 */
    reg32_t brr;   /* 0x0C */
    reg32_t gtpr;  /* 0x10 */
    reg32_t rtor;  /* 0x14 */
    reg32_t rqr;   /* 0x18 */
    reg32_t isr;   /* 0x1C */
    reg32_t icr;   /* 0x20 */
    reg32_t rdr;   /* 0x24 */
    reg32_t tdr;   /* 0x28 */
    reg32_t presc; /* 0x2C */
} usart_regs_t;
#define USART_CR1_UE (1u << 0)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_PCE (1u << 10) /* parity control (off: 8N1) */
#define USART_CR1_M0 (1u << 12)  /* M[1:0] = 00: 8-bit word */
#define USART_CR1_DEDT_SHIFT 16  /* 5 bits, in sample times (1/16 bit with OVER8 = 0) */
#define USART_CR1_DEAT_SHIFT 21
#define USART_CR1_DE_MAX 31u
#define USART_CR1_RTOIE (1u << 26)
#define USART_CR2_RTOEN (1u << 23)
#define USART_CR3_DMAT (1u << 7)
#define USART_CR3_DEM (1u << 14) /* DEP = 0: DE active high */
#define USART_RTOR_RTO_MASK 0xFFFFFFu
#define USART_ISR_PE (1u << 0)
#define USART_ISR_FE (1u << 1)
#define USART_ISR_NE (1u << 2)
#define USART_ISR_ORE (1u << 3)
#define USART_ISR_RXNE (1u << 5)
#define USART_ISR_TC (1u << 6)
#define USART_ISR_RTOF (1u << 11)
#define USART_ICR_ERRORS 0xFu    /* PECF FECF NECF ORECF */
#define USART_ICR_TCCF (1u << 6)
#define USART_ICR_RTOCF (1u << 11)
#define USART_SAMPLES_PER_BIT 16u

typedef struct systick_regs {
    reg32_t csr;   /* ENABLE 0, TICKINT 1, CLKSOURCE 2 (processor clock) */
    reg32_t rvr;   /* 24-bit reload */
    reg32_t cvr;
    reg32_t calib;
} systick_regs_t;
#define SYSTICK_CSR_ENABLE (1u << 0)
#define SYSTICK_CSR_TICKINT (1u << 1)
#define SYSTICK_CSR_CLKSOURCE_CPU (1u << 2)

typedef struct nvic_regs {
    reg32_t iser;
} nvic_regs_t;
#define STM32G0_IRQ_USART1 27u /* RM0444 vector table */

#ifdef STM32G0_FAKE_REGS
typedef struct stm32g0_fake {
    flash_regs_t flash;
    rcc_regs_t rcc;
    gpio_regs_t gpio[3];
    dma_regs_t dma1;
    dmamux_regs_t dmamux;
    adc_regs_t adc;
    tim_regs_t tim1, tim2;
    iwdg_regs_t iwdg;
    usart_regs_t usart1;
    systick_regs_t systick;
    nvic_regs_t nvic;
} stm32g0_fake_t;
extern stm32g0_fake_t g_stm32g0_fake;
/* Called on every iteration of a register wait: the test plays the hardware there. */
void stm32g0_fake_hw(void);
#define STM32G0_PERIPH(name, addr, type) (&g_stm32g0_fake.name)
#define GPIOA (&g_stm32g0_fake.gpio[0])
#define GPIOB (&g_stm32g0_fake.gpio[1])
#define GPIOC (&g_stm32g0_fake.gpio[2])
#else
#define STM32G0_PERIPH(name, addr, type) ((type *)(addr))
#define GPIOA ((gpio_regs_t *)0x50000000u)
#define GPIOB ((gpio_regs_t *)0x50000400u)
#define GPIOC ((gpio_regs_t *)0x50000800u)
#endif

#define FLASH_R STM32G0_PERIPH(flash, 0x40022000u, flash_regs_t)
#define RCC STM32G0_PERIPH(rcc, 0x40021000u, rcc_regs_t)
#define DMA1 STM32G0_PERIPH(dma1, 0x40020000u, dma_regs_t)
#define DMAMUX1 STM32G0_PERIPH(dmamux, 0x40020800u, dmamux_regs_t)
#define ADC1 STM32G0_PERIPH(adc, 0x40012400u, adc_regs_t)
#define TIM1 STM32G0_PERIPH(tim1, 0x40012C00u, tim_regs_t)
#define TIM2 STM32G0_PERIPH(tim2, 0x40000000u, tim_regs_t)
#define IWDG STM32G0_PERIPH(iwdg, 0x40003000u, iwdg_regs_t)
#define USART1 STM32G0_PERIPH(usart1, 0x40013800u, usart_regs_t)
#define SYSTICK STM32G0_PERIPH(systick, 0xE000E010u, systick_regs_t)
#define NVIC STM32G0_PERIPH(nvic, 0xE000E100u, nvic_regs_t)

/* A typo in an offset above would silently write the wrong register. */
_Static_assert(offsetof(rcc_regs_t, iopenr) == 0x34, "RCC_IOPENR");
_Static_assert(offsetof(rcc_regs_t, apbenr2) == 0x40, "RCC_APBENR2");
_Static_assert(offsetof(rcc_regs_t, csr) == 0x60, "RCC_CSR");
_Static_assert(offsetof(gpio_regs_t, brr) == 0x28, "GPIOx_BRR");
_Static_assert(offsetof(dma_regs_t, ch[1]) == 0x1C, "DMA_CCR2");
_Static_assert(offsetof(adc_regs_t, chselr) == 0x28, "ADC_CHSELR");
_Static_assert(offsetof(adc_regs_t, dr) == 0x40, "ADC_DR");
_Static_assert(offsetof(tim_regs_t, ccr[3]) == 0x40, "TIMx_CCR4");
_Static_assert(offsetof(tim_regs_t, bdtr) == 0x44, "TIM1_BDTR");
_Static_assert(offsetof(usart_regs_t, rtor) == 0x14, "USART_RTOR");
_Static_assert(offsetof(usart_regs_t, tdr) == 0x28, "USART_TDR");

#endif
