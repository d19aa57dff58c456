"""Inline-Thumb first phase of `device.dsp.features_fd_asm`'s fd8 (identical
integers to `device.dsp.features_fd.fd8`; ARM MicroPython only, armv6m subset):
`load(tab)` takes the channel at tab byte 68 through pass 1 (sum, rails), zeroes
im and loads re bit-reversed (d >> pre), and sets the stage state (64 bound B,
56 e, 60 h, 76 twiddle step, 72 sum|d|, 108 rail count); bytes of `tab` as in
`features_fd_asm`'s doc, which then runs the stages. Labels L1..L7 are the names
`features_fd_asm` uses (each distinct label is a qstr in RAM compiled from .py);
register forms missing from the assembler are data(2, ...) with the instruction
in the comment (tests/test_features_fd_asm.py re-encodes them)."""

import micropython


@micropython.asm_thumb
def load(r0):
    mov(r7, r0)
    mov(r1, r8)
    str(r1, [r7, 92])
    mov(r1, r9)
    str(r1, [r7, 96])
    mov(r1, r11)
    str(r1, [r7, 104])
    mov(r11, r7)                # r11: table, all along
    # ---- pass 1: r0 sample address, r1 end, r2 S, r3 rails, r4 x, r5 span
    mov(r7, r11)
    ldr(r0, [r7, 68])
    ldr(r1, [r7, 48])
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    mov(r2, 0)
    mov(r3, 0)
    ldr(r5, [r7, 16])
    label(L1)                   # P1
    ldrh(r4, [r0, 0])
    add(r2, r2, r4)
    cmp(r4, r5)
    beq(L2)
    cmp(r4, 0)
    bne(L3)
    label(L2)                   # P1RAIL
    add(r3, 1)
    label(L3)                   # P1NEXT
    add(r0, 2)
    cmp(r0, r1)
    bne(L1)
    str(r3, [r7, 108])
    ldr(r1, [r7, 20])
    lsr(r2, r1)                 # m = S >> log2 N (S >= 0: the floor mean)
    # ---- im = 0 (N >= 8 halfwords, 16-byte steps)
    ldr(r0, [r7, 36])
    ldr(r1, [r7, 48])
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    mov(r3, 0)
    label(L4)                   # ZERO
    str(r3, [r0, 0])
    str(r3, [r0, 4])
    str(r3, [r0, 8])
    str(r3, [r0, 12])
    add(r0, 16)
    cmp(r0, r1)
    bne(L4)
    # ---- pass 2, bit-reversed load: r0 &rev[i], r1 re - rev, r2 channel
    # address, r3 m, r4 sum|d|, r5 pre, r6 d, r7 v; r8 end, r9 max|d|
    mov(r3, r2)
    mov(r7, r11)
    ldr(r0, [r7, 24])
    ldr(r1, [r7, 48])
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    mov(r8, r1)
    ldr(r1, [r7, 32])
    sub(r1, r1, r0)
    ldr(r2, [r7, 68])
    ldr(r5, [r7, 12])
    mov(r4, 0)
    mov(r9, r4)
    label(L5)                   # P2
    ldrh(r6, [r0, 0])
    lsl(r6, r6, 1)
    data(2, 0x5B96)  # ldrh r6, [r2, r6]
    sub(r6, r6, r3)             # d = x - m
    mov(r7, r6)
    asr(r7, r5)                 # v = d >> pre
    data(2, 0x5247)  # strh r7, [r0, r1]
    cmp(r6, 0)
    bge(L6)
    neg(r6, r6)
    label(L6)                   # P2POS
    add(r4, r4, r6)
    data(2, 0x454E)  # cmp r6, r9
    bls(L7)
    mov(r9, r6)
    label(L7)                   # P2MAX
    add(r0, 2)
    data(2, 0x4540)  # cmp r0, r8
    bne(L5)
    mov(r7, r11)
    str(r4, [r7, 72])
    mov(r0, r9)
    mov(r1, 1)
    lsl(r1, r5)
    sub(r1, 1)
    add(r0, r0, r1)
    asr(r0, r5)
    str(r0, [r7, 64])           # bound B = ceil(max|d| / 2**pre) >= every |v|
    mov(r0, 0)
    str(r0, [r7, 56])           # e = 0
    mov(r0, 1)
    str(r0, [r7, 60])           # h = 1
    ldr(r0, [r7, 48])
    str(r0, [r7, 76])           # twiddle step: 2 * (N/2) / h bytes
    mov(r7, r11)
    ldr(r1, [r7, 92])
    mov(r8, r1)
    ldr(r1, [r7, 96])
    mov(r9, r1)
    ldr(r1, [r7, 104])
    mov(r11, r1)
    mov(r0, 0)
