#include "regs.h"
#include "target.h"

/* HSISYS = HSI48 >> HSIDIV: the one setting that makes SYSCLK = HCLK = PCLK (SW, HPRE and PPRE keep
   their reset values: SYSCLK = HSISYS, AHB and APB undivided). CLOCK_HZ is what everything else is
   worked out from, so the divider follows it, and a CLOCK_HZ HSI48 cannot give does not build. */
#define HSI48_HZ 48000000u
#define HSIDIV (CLOCK_HZ == HSI48_HZ        ? 0u                                                   \
                : CLOCK_HZ == HSI48_HZ / 2u ? 1u                                                   \
                : CLOCK_HZ == HSI48_HZ / 4u ? 2u                                                   \
                : CLOCK_HZ == HSI48_HZ / 8u ? 3u                                                   \
                                            : 8u)
_Static_assert(HSIDIV < 8u && (HSI48_HZ >> HSIDIV) == CLOCK_HZ, "CLOCK_HZ must be HSI48 / 1, 2, 4 or 8");
/* Flash: zero wait states are good to 24 MHz, one above (RM0490, FLASH_ACR.LATENCY). */
#define LATENCY (CLOCK_HZ > 24000000u ? FLASH_ACR_LATENCY_1WS : 0u)

void clock_init(void)
{
    /* Wait state first: raising HCLK above 24 MHz with none, even for one instruction, fails. */
    FLASH_ACR = (FLASH_ACR & ~FLASH_ACR_LATENCY_MASK) | LATENCY;
    while ((FLASH_ACR & FLASH_ACR_LATENCY_MASK) != LATENCY) {
    }
    RCC_CR = (RCC_CR & ~RCC_CR_HSIDIV_MASK) | (HSIDIV << 11);
    while ((RCC_CR & RCC_CR_HSIRDY) == 0) {
    }
    SCB_VTOR = 0x08000000u; /* the table in flash, also when booted through the aliased address 0 */
}
