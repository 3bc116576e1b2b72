/* STM32C011 board: the portable core on the target layer; a main loop that sleeps between
   interrupts (SysTick, USART1), no RTOS. */
#include "board.h"
#include "target.h"
#include "version.h"

static struct board board;

int main(void)
{
    clock_init();
    systick_init();
    pwm_init();
    usart1_init();
    iwdg_init();
    board_init(&board, systick_ms, FIRMWARE_TEXT("stm32c011"), usart1_write, NULL);

    for (;;) {
        uint8_t chunk[64];
        size_t n = usart1_read(chunk, sizeof chunk);
        if (n > 0) {
            board_receive(&board, chunk, n, systick_ms);
        }
        /* A byte the line lost counts as a bad frame does (TELEM's crc_errors): the host sees it. */
        board.decoder.errors += usart1_take_line_errors();
        board_tick(&board, systick_ms);
        pwm_set(board.applied_q);
        iwdg_refresh();
        sleep_until_work();
    }
}
