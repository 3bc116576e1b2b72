/* The Cortex-M0+'s alignment rule for the emulated core, as a unicorn code hook in C.
 *
 * ARMv6-M has no unaligned access: a halfword or word load or store at an address that is not a
 * multiple of its size is a HardFault. Unicorn (QEMU 5) does not check it for the M0. A memory
 * hook would see every access, but unicorn then recovers the guest PC for each one it hands a
 * hook (a search of the translated blocks, some 400 ns), so the check looks at instructions
 * instead: before each load or store the core runs, this hook works out the address it is about
 * to access from the registers and the encoding (Thumb-1, the M0's whole set of memory
 * instructions) and, if it is unaligned and falls in checked memory, records it and asks the
 * engine to stop before the instruction runs; the emulator raises the HardFault that names the
 * address. Byte accesses and PC-relative literal loads (aligned by their encoding) need no look.
 * What an instruction is, is kept per halfword of flash (flash does not change while running).
 */
#include <stddef.h>
#include <stdint.h>

#define RANGES 8
#define KNOWN 0x80000000u

struct memcheck {
    uint64_t address; /* the first unaligned access since the emulator last looked */
    int32_t size;
    int32_t store; /* 1: a store, 0: a load */
    int32_t hits;
    int32_t ranges; /* how many of begin/end are in use */
    int (*stop)(void *uc);                                   /* uc_emu_stop */
    int (*reg_read)(void *uc, int regid, void *value);       /* uc_reg_read */
    int (*mem_read)(void *uc, uint64_t address, void *bytes, uint64_t size); /* uc_mem_read */
    uint64_t begin[RANGES]; /* checked memory, inclusive bounds */
    uint64_t end[RANGES];
    uint64_t cache_base; /* instructions seen, one word per halfword from here */
    uint64_t cache_halfwords;
    uint32_t *cache; /* 0: not seen yet, else KNOWN | the instruction */
    int32_t regs[9]; /* unicorn's ids of r0..r7 and sp */
};

void memcheck_hook(void *uc, uint64_t address, uint32_t size, void *user_data);

static uint32_t reg(struct memcheck *m, void *uc, int n)
{
    uint32_t value = 0;
    m->reg_read(uc, m->regs[n], &value);
    return value;
}

static int checked(const struct memcheck *m, uint64_t address)
{
    for (int32_t i = 0; i < m->ranges; i++) {
        if (m->begin[i] <= address && address <= m->end[i]) {
            return 1;
        }
    }
    return 0;
}

static uint32_t instruction(struct memcheck *m, void *uc, uint64_t address)
{
    uint64_t index = (address - m->cache_base) >> 1;
    if (address >= m->cache_base && index < m->cache_halfwords) {
        uint32_t known = m->cache[index];
        if (known == 0) {
            uint16_t ins = 0;
            m->mem_read(uc, address, &ins, sizeof ins);
            known = m->cache[index] = KNOWN | ins;
        }
        return known & 0xFFFFu;
    }
    uint16_t ins = 0;
    m->mem_read(uc, address, &ins, sizeof ins); /* code outside flash: read each time */
    return ins;
}

static int popcount9(uint32_t bits)
{
    int n = 0;
    for (; bits; bits &= bits - 1) {
        n++;
    }
    return n;
}

void memcheck_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    struct memcheck *m = user_data;
    if (size != 2) {
        return; /* BL, MSR, MRS, the barriers: no memory access */
    }
    uint32_t ins = instruction(m, uc, address);
    uint32_t top = ins >> 12;
    uint64_t at;
    int32_t bytes = 4;
    int32_t store = (ins & 0x0800u) == 0;
    if (top == 0x5) { /* register offset: STR STRH STRB LDRSB LDR LDRH LDRB LDRSH */
        static const int8_t sizes[8] = {4, 2, 1, 1, 4, 2, 1, 2};
        uint32_t op = ins >> 9 & 7;
        bytes = sizes[op];
        if (bytes == 1) {
            return;
        }
        store = op < 3;
        at = (uint64_t)(uint32_t)(reg(m, uc, (int)(ins >> 3 & 7)) + reg(m, uc, (int)(ins >> 6 & 7)));
    } else if (top == 0x6) { /* STR/LDR rt, [rn, #imm5 * 4] */
        at = (uint64_t)(uint32_t)(reg(m, uc, (int)(ins >> 3 & 7)) + ((ins >> 6 & 31) << 2));
    } else if (top == 0x8) { /* STRH/LDRH rt, [rn, #imm5 * 2] */
        bytes = 2;
        at = (uint64_t)(uint32_t)(reg(m, uc, (int)(ins >> 3 & 7)) + ((ins >> 6 & 31) << 1));
    } else if (top == 0x9) { /* STR/LDR rt, [sp, #imm8 * 4] */
        at = (uint64_t)(uint32_t)(reg(m, uc, 8) + ((ins & 0xFFu) << 2));
    } else if ((ins & 0xFE00u) == 0xB400u) { /* PUSH: the lowest word first */
        store = 1;
        at = (uint64_t)(uint32_t)(reg(m, uc, 8) - 4u * (uint32_t)popcount9(ins & 0x1FFu));
    } else if ((ins & 0xFE00u) == 0xBC00u) { /* POP */
        store = 0;
        at = reg(m, uc, 8);
    } else if (top == 0xC) { /* STM/LDM rn!, {...} */
        at = reg(m, uc, (int)(ins >> 8 & 7));
    } else {
        return; /* byte immediate forms, literal loads, everything else */
    }
    if ((at & (uint64_t)(bytes - 1)) == 0 || !checked(m, at)) {
        return;
    }
    if (m->hits++ == 0) {
        m->address = at;
        m->size = bytes;
        m->store = store;
        m->stop(uc); /* before the instruction runs, as the fault is taken on the chip */
    }
}
