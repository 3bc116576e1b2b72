/* A device register window's plain reads, served in C as unicorn's MMIO read callback.
 *
 * Most register reads the firmware makes only return what the model holds: USART1's CR1, its
 * ISR (kept up to date as the USART changes), a timer's CCR. A read through Python costs some
 * microseconds (a ctypes callback, the model's lookups); here it costs the engine's call. A word
 * is plain when it exists, no read hook runs for it and the window's clock is on; an aligned
 * word read of one is answered from the model's own storage (the same bytes Python writes).
 * Everything else (a read hook, a gated clock, a byte or halfword, an offset that does not
 * exist, any write) goes to the window's Python callback, which does what it always did.
 */
#include <stddef.h>
#include <stdint.h>

struct window {
    const uint32_t *words;    /* the window's registers, as Python holds them */
    const uint8_t *plain;     /* per word: 1 = a read returns the held word */
    const uint32_t *gate;     /* the clock enable register, or NULL: always clocked */
    uint32_t gate_bit;
    uint32_t words_n;
    uint64_t (*read)(void *uc, uint64_t offset, unsigned size, void *user_data); /* Python's */
};

uint64_t registers_read(void *uc, uint64_t offset, unsigned size, void *user_data);

uint64_t registers_read(void *uc, uint64_t offset, unsigned size, void *user_data)
{
    const struct window *w = user_data;
    uint64_t index = offset >> 2;
    if (size == 4 && (offset & 3u) == 0 && index < w->words_n && w->plain[index] &&
        (w->gate == NULL || (*w->gate & w->gate_bit) != 0)) {
        return w->words[index];
    }
    return w->read(uc, offset, size, NULL);
}
