"""Inline-Thumb first phase of `device.dsp.network_asm`'s network (identical
integers to `device.dsp.network.mlp`'s inputs; ARM MicroPython only, armv6m
subset): `inputs(tab)` writes the standardised inputs z16[i] from feats (the
log2 transform when the table's word 3 is set), words of `tab` as in
`network_asm`'s doc. `network_asm` runs it, then the layers. Labels L0..L12
are the names `network_asm` uses (each distinct label is a qstr in RAM when
device/ is compiled from .py)."""

import micropython


@micropython.asm_thumb
def inputs(r0):
    mov(r7, r0)                 # r7: table, all along
    # ---- inputs: z[i] = clamp(((min(u >> pre, 32767) - off) * mul) >> 8)
    mov(r4, 255)
    lsl(r4, r4, 7)
    add(r4, 127)                # r4: 32767
    mov(r5, 0)                  # r5: i
    label(L0)                   # IN
    ldr(r0, [r7, 48])
    lsl(r1, r5, 2)
    add(r0, r0, r1)
    ldr(r0, [r0, 0])            # u = feats[i]
    ldr(r1, [r7, 12])
    cmp(r1, 0)
    beq(L8)
    add(r0, 1)                  # x = u + 1; r1: floor(log2 x) by binary search
    mov(r1, 0)
    mov(r2, r0)
    lsr(r3, r2, 16)
    beq(L1)
    mov(r2, r3)
    add(r1, 16)
    label(L1)                   # L8
    lsr(r3, r2, 8)
    beq(L2)
    mov(r2, r3)
    add(r1, 8)
    label(L2)                   # L4
    lsr(r3, r2, 4)
    beq(L3)
    mov(r2, r3)
    add(r1, 4)
    label(L3)                   # L2
    lsr(r3, r2, 2)
    beq(L4)
    mov(r2, r3)
    add(r1, 2)
    label(L4)                   # L1
    lsr(r3, r2, 1)
    beq(L5)
    add(r1, 1)
    label(L5)                   # L0
    mov(r2, r1)
    sub(r2, 7)
    bmi(L6)
    lsr(r0, r2)                 # x >> (b - 7)
    b(L7)
    label(L6)                   # LEFT
    neg(r2, r2)
    lsl(r0, r2)                 # x << (7 - b)
    label(L7)                   # MANT
    mov(r2, 127)
    and_(r0, r2)
    lsl(r0, r0, 1)
    ldr(r2, [r7, 44])
    add(r0, r0, r2)
    ldrh(r0, [r0, 0])           # LOG2_Q8[mant]
    lsl(r1, r1, 8)
    add(r0, r0, r1)             # u = 256 b + LOG2_Q8[mant]
    label(L8)                   # NOLOG
    ldr(r6, [r7, 24])
    lsl(r1, r5, 1)
    add(r6, r6, r1)             # &w[i]
    ldrh(r1, [r6, 0])
    lsr(r0, r1)                 # t = u >> pre
    cmp(r0, r4)
    ble(L9)
    mov(r0, r4)
    label(L9)                   # T1
    ldr(r1, [r7, 0])
    lsl(r1, r1, 1)
    add(r2, r6, r1)             # &w[F + i]
    ldrh(r3, [r2, 0])
    lsl(r3, r3, 16)
    asr(r3, r3, 16)
    sub(r0, r0, r3)             # t - off
    add(r2, r2, r1)             # &w[2F + i]
    ldrh(r3, [r2, 0])
    lsl(r3, r3, 16)
    asr(r3, r3, 16)
    mul(r0, r3)
    asr(r0, r0, 8)
    cmp(r0, r4)
    ble(L10)
    mov(r0, r4)
    label(L10)                  # T2
    neg(r3, r4)
    cmp(r0, r3)
    bge(L11)
    mov(r0, r3)
    label(L11)                  # T3
    ldr(r2, [r7, 32])
    lsl(r1, r5, 1)
    add(r2, r2, r1)
    strh(r0, [r2, 0])           # z[i]
    add(r5, 1)
    ldr(r1, [r7, 0])
    cmp(r5, r1)
    bge(L12)                # conditional branches reach +-256 bytes only
    b(L0)
    label(L12)                  # IN_DONE
    mov(r0, 0)
