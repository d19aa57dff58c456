"""Inline-Thumb twin of `device.dsp.features_td.td3` (identical outputs; see that
module for the definitions, units and parameter layout). ARM MicroPython only:
the code uses the armv6m (Thumb-1) subset, so one source runs on Cortex-M0/M0+
(RP2040) and M3/M4/M7. Importing it where `@micropython.asm_thumb` is missing
raises ImportError (CPython) or SyntaxError (other MicroPython ports and archs).

asm_thumb passes ints as machine words and arrays as the address of their data:
r0 = &buf[0] (uint16 slots), r1 = base (slot), r2 = &p[0] (int32), r3 = &out[0].
Per channel: pass 1 gives S = sum(x), WL and the rail count; S // N is the floor
mean m; pass 2 gives sum(|d|) and sum((d >> vshift)**2) with d = x - m; both
passes take two samples per loop. Armv6m has no divide instruction, so the three
floor divisions per channel are a subroutine: a shift for a power of two, else
shift-subtract (non-negative operands below 2**30).

Bounds on 32-bit words (the same integers as the Python definition, none
wraps): model load bounds WINDOW N <= 1024 and span <= 65535 (`device.config`),
so x <= span, S and WL <= N * span < 2**26, sum(|d|) <= N * (span / 2 + 1) and
16 * sum(|d|) <= 2**29 + 16 N < 2**30 (formed after the loop, as in Python);
sum((d >> vshift)**2) < 2**30 by the choice of vshift (`var_shift`), and each
partial sum is of non-negative terms, so it never exceeds its final value.
Returns 0 (no object is created: nothing is allocated per call).

Labels are L0, L1, ... (the name each stands for is the comment on its
`label` line), the same names in `features_td_asm` and `network_asm`: on a
board that compiles device/ from .py every distinct label is a qstr in RAM,
and with descriptive names the running App used 64.9 KB of heap, 60.2 KB so.
"""

import micropython


@micropython.asm_thumb
def td3(r0, r1, r2, r3):
    lsl(r1, r1, 1)
    add(r0, r0, r1)             # r0: address of channel 0's first sample
    ldr(r1, [r2, 8])            # r1: channels left
    cmp(r1, 0)
    bne(L0)                  # conditional branches reach +-256 bytes only
    b(L20)
    label(L0)                   # START
    mov(r4, 12)
    mul(r4, r1)
    add(r4, r4, r3)             # r4: &out[3 ch + c] (MAD copy)
    lsl(r5, r1, 2)              # r5: 4 ch bytes (MAD copy -> rail count)
    label(L1)                   # CHAN
    # frame: sp+0 sample address, +4 channels left, +8 &p, +12 &out[3c], +16 &out[3ch+c], +20 4ch
    push({r0, r1, r2, r3, r4, r5})
    # ---- pass 1: r0 sample address, r1 end, r2 prev / scratch, r3 S, r4 WL,
    # r5 rail count, r6 span - 1, r7 x. Two samples per loop; an odd N first
    # takes sample 0 alone.
    ldr(r1, [r2, 0])
    mov(r7, 1)
    and_(r7, r1)                # N & 1
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    ldr(r6, [r2, 24])
    sub(r6, r6, 1)              # x is at a rail iff unsigned(x - 1) >= span - 1
    ldrh(r2, [r0, 0])
    mov(r3, 0)
    mov(r4, 0)
    mov(r5, 0)
    cmp(r7, 0)
    beq(L4)
    ldrh(r7, [r0, 0])
    add(r3, r3, r7)
    sub(r2, r2, r7)             # prev - x
    bpl(L2)
    neg(r2, r2)
    label(L2)                   # P1_ABS_0
    add(r4, r4, r2)
    sub(r2, r7, 1)
    cmp(r2, r6)
    bcc(L3)
    add(r5, 1)
    label(L3)                   # P1_RAIL_0
    mov(r2, r7)
    add(r0, 2)
    label(L4)                   # P1
    ldrh(r7, [r0, 0])
    add(r3, r3, r7)
    sub(r2, r2, r7)             # prev - x
    bpl(L5)
    neg(r2, r2)
    label(L5)                   # P1_ABS_1
    add(r4, r4, r2)
    sub(r2, r7, 1)
    cmp(r2, r6)
    bcc(L6)
    add(r5, 1)
    label(L6)                   # P1_RAIL_1
    mov(r2, r7)
    ldrh(r7, [r0, 2])
    add(r3, r3, r7)
    sub(r2, r2, r7)             # prev - x
    bpl(L7)
    neg(r2, r2)
    label(L7)                   # P1_ABS_2
    add(r4, r4, r2)
    sub(r2, r7, 1)
    cmp(r2, r6)
    bcc(L8)
    add(r5, 1)
    label(L8)                   # P1_RAIL_2
    mov(r2, r7)
    add(r0, 4)
    cmp(r0, r1)
    bne(L4)
    mov(r7, sp)
    ldr(r0, [r7, 12])
    str(r4, [r0, 8])            # out[3c + 2] = WL
    ldr(r0, [r7, 16])
    ldr(r1, [r7, 20])
    add(r0, r0, r1)
    str(r5, [r0, 0])            # out[4ch + c] = rail count
    ldr(r2, [r7, 8])
    ldr(r1, [r2, 0])
    mov(r0, r3)
    bl(L13)                     # r0 = m = S // N
    # ---- pass 2: r0 sample address, r1 end, r2 m, r3 sum of squares,
    # r4 sum(|d|), r5 vshift, r6 scratch, r7 d. Two samples per loop, as pass 1.
    mov(r2, r0)
    mov(r7, sp)
    ldr(r0, [r7, 0])
    ldr(r3, [r7, 8])
    ldr(r5, [r3, 12])
    ldr(r1, [r3, 0])
    mov(r7, 1)
    and_(r7, r1)
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    mov(r3, 0)
    mov(r4, 0)
    cmp(r7, 0)
    beq(L10)
    ldrh(r7, [r0, 0])
    sub(r7, r7, r2)             # d = x - m
    mov(r6, r7)
    asr(r6, r5)                 # d >> vshift; flags: N iff d < 0
    bpl(L9)
    neg(r7, r7)
    label(L9)                   # P2_ABS_0
    mul(r6, r6)
    add(r3, r3, r6)
    add(r4, r4, r7)
    add(r0, 2)
    label(L10)                  # P2
    ldrh(r7, [r0, 0])
    sub(r7, r7, r2)             # d = x - m
    mov(r6, r7)
    asr(r6, r5)                 # d >> vshift; flags: N iff d < 0
    bpl(L11)
    neg(r7, r7)
    label(L11)                  # P2_ABS_1
    mul(r6, r6)
    add(r3, r3, r6)
    add(r4, r4, r7)
    ldrh(r7, [r0, 2])
    sub(r7, r7, r2)             # d = x - m
    mov(r6, r7)
    asr(r6, r5)                 # d >> vshift; flags: N iff d < 0
    bpl(L12)
    neg(r7, r7)
    label(L12)                  # P2_ABS_2
    mul(r6, r6)
    add(r3, r3, r6)
    add(r4, r4, r7)
    add(r0, 4)
    cmp(r0, r1)
    bne(L10)
    mov(r7, sp)
    ldr(r2, [r7, 8])
    ldr(r1, [r2, 0])
    lsl(r0, r4, 4)
    bl(L13)                     # r0 = MAD = 16 sum(|d|) // N
    mov(r7, sp)
    ldr(r2, [r7, 12])
    str(r0, [r2, 4])
    ldr(r2, [r7, 16])
    str(r0, [r2, 0])
    ldr(r2, [r7, 8])
    ldr(r1, [r2, 0])
    sub(r1, 1)
    mov(r0, r3)
    bl(L13)                     # r0 = VAR = sum of squares // (N - 1)
    mov(r7, sp)
    ldr(r2, [r7, 12])
    str(r0, [r2, 0])
    pop({r0, r1, r2, r3, r4, r5})
    ldr(r6, [r2, 4])
    lsl(r6, r6, 1)
    add(r0, r0, r6)             # next channel's first sample
    add(r3, 12)
    add(r4, 4)
    sub(r1, 1)
    beq(L20)
    b(L1)
    # ---- r0 = r0 // r1 for 0 <= r0 < 2**30, r1 > 0; uses r1, r4-r6. A power
    # of two divides by shifting, anything else by shift-subtract.
    label(L13)                  # DIV
    sub(r4, r1, 1)
    tst(r4, r1)
    bne(L16)
    label(L14)                  # DIV_POW2
    lsr(r1, r1, 1)
    beq(L15)
    lsr(r0, r0, 1)
    b(L14)
    label(L15)                  # DIV_RET
    bx(lr)
    label(L16)                  # DIV_ANY
    mov(r4, 0)                  # quotient
    mov(r5, 1)                  # quotient bit
    mov(r6, r1)                 # divisor << k
    label(L17)                  # DIV_UP
    cmp(r6, r0)
    bcs(L18)
    lsl(r6, r6, 1)
    lsl(r5, r5, 1)
    b(L17)
    label(L18)                  # DIV_DOWN
    cmp(r0, r6)
    bcc(L19)
    sub(r0, r0, r6)
    add(r4, r4, r5)
    label(L19)                  # DIV_NEXT
    lsr(r6, r6, 1)
    lsr(r5, r5, 1)
    bne(L18)
    mov(r0, r4)
    bx(lr)
    label(L20)                  # DONE
    mov(r0, 0)
