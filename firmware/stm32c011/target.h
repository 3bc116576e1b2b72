/* The STM32C011 target layer: what main.c calls, one peripheral per file. */
#ifndef ANTLEG_STM32C011_TARGET_H
#define ANTLEG_STM32C011_TARGET_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* clock.c: SYSCLK = HCLK = PCLK = CLOCK_HZ from HSI48 (its divider and the flash wait states follow
   CLOCK_HZ). The one place the clock is stated: SysTick, the baud rate and the PWM timer are worked
   out from it. */
#define CLOCK_HZ 48000000u
void clock_init(void);

/* sleep.c: sleep (WFI) until a byte has come in or the millisecond clock has moved on. */
void sleep_until_work(void);

/* systick.c: 1 kHz SysTick exception counting milliseconds. */
extern volatile uint32_t systick_ms;
void systick_init(void);
void systick_handler(void);

/* tim1_pwm.c: TIM1 CH1..CH4 at 50 Hz on PA0..PA3, compare registers at 0 (outputs off). */
void pwm_init(void);
void pwm_set(const uint16_t pulse_q[4]);

/* usart1.c: 115200 8N1 on PB6 (TX) / PB7 (RX); RX and TX by interrupt, through two rings. */
void usart1_init(void);
size_t usart1_read(uint8_t *out, size_t cap);
int usart1_rx_pending(void);
uint16_t usart1_take_line_errors(void); /* line errors (overrun, framing, noise) since the last call */
bool usart1_write(void *ctx, const uint8_t *data, size_t len);
void usart1_irq_handler(void);

/* iwdg.c: independent watchdog, about 100 ms, refreshed by the main loop. */
void iwdg_init(void);
void iwdg_refresh(void);

#endif
