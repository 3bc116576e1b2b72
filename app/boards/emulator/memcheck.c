/* The Cortex-M0+'s alignment rule for the emulated core, as a unicorn memory hook in C.
 *
 * ARMv6-M has no unaligned access: a halfword or word load or store at an address that is not a
 * multiple of its size is a HardFault. Unicorn (QEMU 5) does not check it for the M0, and a hook
 * written in Python would run on every load and store (halving the emulator's speed); this one
 * costs a compare. The first unaligned access is recorded and the engine is asked to stop; the
 * emulator raises the HardFault that names the address.
 */
#include <stdint.h>

struct memcheck {
    uint64_t address; /* the first unaligned access since the emulator last looked */
    int32_t size;
    int32_t type; /* unicorn's UC_MEM_READ or UC_MEM_WRITE */
    int32_t hits;
    int32_t reserved;
    int (*stop)(void *uc); /* uc_emu_stop */
};

void memcheck_hook(void *uc, int type, uint64_t address, int size, int64_t value, void *user_data);

void memcheck_hook(void *uc, int type, uint64_t address, int size, int64_t value, void *user_data)
{
    struct memcheck *m = user_data;
    (void)value;
    if (size <= 1 || (address & (uint64_t)(size - 1)) == 0) {
        return;
    }
    if (m->hits++ == 0) {
        m->address = address;
        m->size = size;
        m->type = type;
        m->stop(uc);
    }
}
