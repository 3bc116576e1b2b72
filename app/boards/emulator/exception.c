/* The usual exception return, in C: a handler going back to Thread mode with nothing to chain.
 *
 * Unicorn reports a branch to an EXC_RETURN value to the interrupt hook (QEMU's exception
 * exit); the emulator then pops the frame and jumps back, or tail-chains into the next pending
 * exception. Most returns are the one handler active going back to Thread mode with nothing
 * pending: the emulator says when that may be so (`fast`: one exception active, nothing pending
 * in software or in the NVIC, every enabled interrupt line described here), and this hook then
 * checks the lines' levels from the registers' own words, unstacks the 8-word frame, restores
 * the flags and jumps back, counting the return in `done` for the emulator to account for.
 * Anything else (another exception, a return to a handler, a line that is up, a frame it cannot
 * read) goes to the emulator's Python hook, which does what it always did.
 */
#include <stddef.h>
#include <stdint.h>

#define LINES 4
#define PAIRS 4
#define EXCP_EXCEPTION_EXIT 8u
#define EXC_RETURN_THREAD 0xFFFFFFF9u
#define PADDED (1u << 9) /* stacked xPSR: the frame was aligned with one word of padding */

struct line {                /* a level-sensitive interrupt line, from a peripheral's words */
    const uint32_t *control; /* its enables (USART CR1) */
    const uint32_t *status;  /* its flags (USART ISR, kept as it reads) */
    const uint32_t *gate;    /* its clock enable word, or NULL */
    uint32_t gate_bit;
    int32_t irq; /* NVIC line */
    int32_t pairs;
    uint32_t enable[PAIRS]; /* up while (control & enable[i]) and (status & flags[i]) */
    uint32_t flags[PAIRS];
};

struct returns {
    int32_t fast; /* set by the emulator before a slice, cleared when anything is pended */
    int32_t done; /* returns done here since the emulator last looked */
    uint32_t enabled; /* NVIC ISER */
    int32_t lines;
    int (*reg_read_batch)(void *uc, int const *regs, void **vals, int count);
    int (*reg_write_batch)(void *uc, int const *regs, void *const *vals, int count);
    int (*mem_read)(void *uc, uint64_t address, void *bytes, uint64_t size);
    void (*python)(void *uc, uint32_t intno, void *user_data); /* the emulator's own hook */
    int32_t read_ids[2];   /* sp, pc */
    int32_t write_ids[9];  /* r0-r3, r12, lr, sp, APSR_NZCV, pc */
    struct line line[LINES];
};

void exception_hook(void *uc, uint32_t intno, void *user_data);

static int up(const struct line *l)
{
    if (l->gate != NULL && (*l->gate & l->gate_bit) == 0) {
        return 0;
    }
    for (int32_t i = 0; i < l->pairs; i++) {
        if ((*l->control & l->enable[i]) != 0 && (*l->status & l->flags[i]) != 0) {
            return 1;
        }
    }
    return 0;
}

static int pending(const struct returns *r)
{
    for (int32_t i = 0; i < r->lines; i++) {
        const struct line *l = &r->line[i];
        if ((r->enabled >> l->irq & 1u) != 0 && up(l)) {
            return 1;
        }
    }
    return 0;
}

void exception_hook(void *uc, uint32_t intno, void *user_data)
{
    struct returns *r = user_data;
    if (intno != EXCP_EXCEPTION_EXIT || !r->fast || pending(r)) {
        r->python(uc, intno, NULL);
        return;
    }
    uint64_t at[2] = {0, 0};
    void *at_ptrs[2] = {&at[0], &at[1]};
    uint32_t frame[8];
    if (r->reg_read_batch(uc, r->read_ids, at_ptrs, 2) != 0 || ((uint32_t)at[1] | 1u) != EXC_RETURN_THREAD ||
        r->mem_read(uc, (uint32_t)at[0], frame, sizeof frame) != 0) {
        r->python(uc, intno, NULL); /* nothing changed yet: the emulator does it, or faults */
        return;
    }
    uint32_t sp = (uint32_t)at[0] + (uint32_t)sizeof frame + ((frame[7] & PADDED) != 0 ? 4u : 0u);
    uint64_t values[9] = {frame[0], frame[1], frame[2], frame[3], frame[4], frame[5],
                          sp,       frame[7] & 0xF0000000u, (frame[6] & ~1u) | 1u};
    void *ptrs[9];
    for (int i = 0; i < 9; i++) {
        ptrs[i] = &values[i];
    }
    r->reg_write_batch(uc, r->write_ids, ptrs, 9);
    r->done++;
    r->fast = 0; /* Thread mode now: any further return is the emulator's to judge */
}
