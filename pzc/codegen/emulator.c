/* The host side of pzc.codegen.emulate: the instruction counter (a unicorn block hook)
   and the loop that calls the emulated pzc_law_decide once per verification point.
   Built once per process with the host compiler and loaded with ctypes; it calls
   libunicorn through the function pointers it is given (no unicorn headers needed).
   The structs mirror emulate._BlockCounter and emulate._Emulator. */
#include <stdint.h>
#include <string.h>

struct pzc_block_counter {
    const uint8_t *code;        /* a copy of the mapped flash, from base */
    uint64_t base, size;
    uint64_t count, limit;      /* instructions so far; uc_emu_stop at limit */
    int (*stop)(void *uc);
};

/* uc_cb_hookcode_t for UC_HOOK_BLOCK: the Thumb instructions of the block, 32-bit when
   the first halfword starts 0b11101, 0b11110 or 0b11111 (ARMv7-M A5.1), else 16-bit. */
void pzc_count_block(void *uc, uint64_t address, uint32_t size, void *user)
{
    struct pzc_block_counter *c = user;
    uint64_t at = address - c->base, end = at + size;
    if (address < c->base || end > c->size)
        end = at;  /* outside the copy: not in the hooked range */
    while (at + 1 < end) {
        unsigned top = (unsigned)(c->code[at] | c->code[at + 1] << 8) >> 11;
        at += (top == 0x1d || top == 0x1e || top == 0x1f) ? 4 : 2;
        c->count++;
    }
    if (c->count >= c->limit)
        c->stop(uc);
}

struct pzc_emulator {
    void *uc, *context;         /* the engine and the registers of every call but r0 */
    int (*context_restore)(void *uc, void *context);
    int (*reg_write)(void *uc, int reg, const void *value);
    int (*reg_read)(void *uc, int reg, void *value);
    int (*emu_start)(void *uc, uint64_t begin, uint64_t until, uint64_t timeout, size_t count);
    int reg_r0, reg_pc;
    uint64_t entry, until;
    struct pzc_block_counter *counter;
    uint8_t *ram;               /* the emulated RAM (this process's memory) */
    const uint8_t *image_ram;   /* its first image_end bytes as loaded (.data, .bss) */
    uint64_t image_end, window, ram_size, guard;
    uint8_t paint;
    int repaint_all;
    uint8_t *state, *plan;      /* the caller's x and plan (in the arguments' page) */
    uint64_t state_bytes;
};

/* Bytes below the top of RAM that the call wrote: the lowest byte off the paint, in
   the window, or in the whole stack after a call that reached the window's guard. */
static uint32_t stack_depth(struct pzc_emulator *e)
{
    uint64_t base = e->window, at = base;
    while (at < e->ram_size && e->ram[at] == e->paint)
        at++;
    if (at < e->ram_size && at - base < e->guard && base > e->image_end) {
        e->repaint_all = 1;
        base = at = e->image_end;
        while (at < e->ram_size && e->ram[at] == e->paint)
            at++;
    }
    return at < e->ram_size ? (uint32_t)(e->ram_size - at) : 0;
}

/* pzc_law_decide(k[i], x_i, plan) for i = 0, 1, ... < n, each from the image's RAM as
   loaded and a painted stack, while *total (the instructions emulated so far) is under
   budget. Per point: action[i], plans[i * steps ..] (steps - k[i] entries), count[i],
   stack[i]. Returns the number of points run; *status is 0, the uc_err of a failed
   emu_start, or -1 when the law did not return (at most counter->limit instructions). */
int64_t pzc_emulate(struct pzc_emulator *e, int64_t n, const int32_t *k, const uint8_t *xs,
                    int32_t steps, uint64_t budget, uint64_t *total, int32_t *action,
                    int8_t *plans, uint64_t *count, uint32_t *stack, int *status)
{
    int64_t i;
    *status = 0;
    for (i = 0; i < n && *total < budget; i++) {
        uint32_t r0 = (uint32_t)k[i], pc = 0;
        memcpy(e->ram, e->image_ram, e->image_end);
        memset(e->ram + (e->repaint_all ? e->image_end : e->window), e->paint,
               e->ram_size - (e->repaint_all ? e->image_end : e->window));
        e->repaint_all = 0;
        memcpy(e->state, xs + (uint64_t)i * e->state_bytes, e->state_bytes);
        e->context_restore(e->uc, e->context);
        e->reg_write(e->uc, e->reg_r0, &r0);
        e->counter->count = 0;
        *status = e->emu_start(e->uc, e->entry, e->until, 0, 0);
        if (*status)
            return i;
        e->reg_read(e->uc, e->reg_pc, &pc);
        if ((pc & ~1u) != e->until) {
            *status = -1;
            return i;
        }
        e->reg_read(e->uc, e->reg_r0, &r0);
        action[i] = (int32_t)r0;
        if (steps > k[i])
            memcpy(plans + i * steps, e->plan, (size_t)(steps - k[i]));
        count[i] = e->counter->count;
        stack[i] = stack_depth(e);
        *total += count[i];
    }
    return i;
}
