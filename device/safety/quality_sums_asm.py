"""Inline-Thumb first phase of `device.safety.quality_asm`'s measure (identical
integers to `device.safety.quality_ref.measure`; ARM MicroPython only, armv6m
subset): `sums(tab)` runs the four passes over the channel at tab byte 48
(window: sums; window: |d|, flat runs; hop: |x - x_prev|, sums; hop: notch
residuals) and leaves their sums in tab bytes 52-112 (as in `quality_asm`'s doc,
which then forms the figures). Labels L0..L13, L21..L26 are the names
`quality_asm` uses (each distinct label is a qstr in RAM compiled from .py);
register forms missing from the assembler are data(2, ...) with the instruction
in the comment (tests/test_features_fd_asm.py re-encodes them)."""

import micropython


@micropython.asm_thumb
def sums(r0):
    mov(r7, r0)
    mov(r1, r8)
    str(r1, [r7, 56])
    mov(r1, r9)
    str(r1, [r7, 60])
    mov(r1, r10)
    str(r1, [r7, 64])
    mov(r1, r11)
    str(r1, [r7, 68])
    mov(r11, r7)                # r11: table, all along
    # ---- window sums: r0 sample address, r1 end, r2 S, r3 sum y, r4 sum of prefix sums, r5 k
    mov(r7, r11)
    ldr(r0, [r7, 48])
    ldr(r1, [r7, 12])
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    mov(r2, 0)
    mov(r3, 0)
    mov(r4, 0)
    ldr(r5, [r7, 36])
    label(L1)                   # PA
    ldrh(r6, [r0, 0])
    add(r2, r2, r6)
    lsr(r6, r5)                 # y = x >> k
    add(r3, r3, r6)
    add(r4, r4, r3)
    add(r0, 2)
    cmp(r0, r1)
    bne(L1)
    str(r3, [r7, 76])
    str(r4, [r7, 80])
    mov(r0, r2)
    ldr(r1, [r7, 12])
    bl(L21)
    mov(r7, r11)
    str(r0, [r7, 52])           # m = S // N
    # ---- window: r0 address, r1 m, r2 sum|d|, r3 run, r4 best, r5 the run's reference d,
    # r6 d, r7 |.|; r8 end, r9 P_RUN_REF
    mov(r1, r0)
    ldr(r0, [r7, 116])
    mov(r9, r0)
    ldr(r0, [r7, 48])
    ldr(r2, [r7, 12])
    lsl(r2, r2, 1)
    add(r2, r2, r0)
    mov(r8, r2)
    ldrh(r5, [r0, 0])
    sub(r5, r5, r1)
    mov(r2, 0)
    mov(r3, 0)
    mov(r4, 0)
    label(L2)                   # PB
    ldrh(r6, [r0, 0])
    sub(r6, r6, r1)             # d = x - m
    mov(r7, r6)
    bpl(L3)
    neg(r7, r7)
    label(L3)                   # PBABS
    add(r2, r2, r7)
    sub(r7, r6, r5)             # d - the reference
    bpl(L4)
    neg(r7, r7)
    label(L4)                   # PBG
    cmp(r7, 2)                  # FLAT_STEP
    bhi(L5)
    add(r3, 1)
    cmp(r3, r4)
    bls(L26)
    mov(r4, r3)
    label(L26)                  # PBREF
    mov(r7, r9)
    cmp(r7, 0)
    bne(L6)                     # RUN_REF_FIRST: the reference stays
    mov(r5, r6)                 # RUN_REF_PREV: the previous sample
    b(L6)
    label(L5)                   # PBRESET
    mov(r3, 0)
    mov(r5, r6)                 # a new run starts here
    label(L6)                   # PBNEXT
    add(r0, 2)
    data(2, 0x4540)  # cmp r0, r8
    bne(L2)
    mov(r7, r11)
    str(r2, [r7, 84])
    str(r4, [r7, 88])
    # ---- newest hop from hb = max(end - H, start + 2): r0 address, r1 end, r2 S_DIFF,
    # r3 hop sum, r4 sum of its prefix sums, r5 previous x, r6 x, r7 |x - previous x|
    ldr(r0, [r7, 48])
    ldr(r1, [r7, 12])
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    ldr(r2, [r7, 16])
    lsl(r2, r2, 1)
    sub(r2, r1, r2)
    add(r3, r0, 4)
    cmp(r2, r3)
    bcs(L7)
    mov(r2, r3)
    label(L7)                   # HB
    str(r2, [r7, 112])
    sub(r3, r1, r2)
    lsr(r3, r3, 1)
    str(r3, [r7, 108])          # hn
    mov(r0, r2)
    sub(r5, r0, 2)
    ldrh(r5, [r5, 0])
    mov(r2, 0)
    mov(r3, 0)
    mov(r4, 0)
    label(L8)                   # PC
    ldrh(r6, [r0, 0])
    sub(r7, r6, r5)
    bpl(L9)
    neg(r7, r7)
    label(L9)                   # PCG
    add(r2, r2, r7)
    add(r3, r3, r6)
    add(r4, r4, r3)
    mov(r5, r6)
    add(r0, 2)
    cmp(r0, r1)
    bne(L8)
    mov(r7, r11)
    str(r2, [r7, 92])
    str(r3, [r7, 96])
    str(r4, [r7, 100])
    # ---- notch residuals over the hop: r0 address, r1 m, r2 r50, r3 r60, r4 p1, r5 p2 then q,
    # r6 d, r7 scratch; r8 end, r9 K50, r10 K60
    mov(r8, r1)
    ldr(r2, [r7, 20])
    mov(r9, r2)
    ldr(r2, [r7, 24])
    mov(r10, r2)
    ldr(r1, [r7, 52])
    ldr(r0, [r7, 112])
    sub(r4, r0, 2)
    ldrh(r4, [r4, 0])
    sub(r4, r4, r1)
    sub(r5, r0, 4)
    ldrh(r5, [r5, 0])
    sub(r5, r5, r1)
    mov(r2, 0)
    mov(r3, 0)
    label(L10)                  # PD
    ldrh(r6, [r0, 0])
    sub(r6, r6, r1)             # d
    add(r5, r5, r6)             # q = d + p2
    mov(r7, r9)
    mul(r7, r4)
    asr(r7, r7, 12)
    sub(r7, r5, r7)             # q - ((K50 p1) >> 12)
    bpl(L11)
    neg(r7, r7)
    label(L11)                  # PD50
    add(r2, r2, r7)
    mov(r7, r10)
    mul(r7, r4)
    asr(r7, r7, 12)
    sub(r7, r5, r7)
    bpl(L12)
    neg(r7, r7)
    label(L12)                  # PD60
    add(r3, r3, r7)
    mov(r5, r4)
    mov(r4, r6)
    add(r0, 2)
    data(2, 0x4540)  # cmp r0, r8
    bne(L10)
    cmp(r3, r2)
    bcs(L13)
    mov(r2, r3)
    label(L13)                  # PDMIN
    mov(r7, r11)
    str(r2, [r7, 104])
    b(L25)
    # ---- r0 = r0 // r1 for 0 <= r0 < 2**30, r1 > 0 (shift-subtract); uses r4-r6
    label(L21)                  # DIV
    mov(r4, 0)
    mov(r5, 1)
    mov(r6, r1)
    label(L22)                  # DIVUP
    cmp(r6, r0)
    bcs(L23)
    lsl(r6, r6, 1)
    lsl(r5, r5, 1)
    b(L22)
    label(L23)                  # DIVDOWN
    cmp(r0, r6)
    bcc(L24)
    sub(r0, r0, r6)
    add(r4, r4, r5)
    label(L24)                  # DIVNEXT
    lsr(r6, r6, 1)
    lsr(r5, r5, 1)
    bne(L23)
    mov(r0, r4)
    bx(lr)
    label(L25)                  # END
    mov(r7, r11)
    ldr(r1, [r7, 56])
    mov(r8, r1)
    ldr(r1, [r7, 60])
    mov(r9, r1)
    ldr(r1, [r7, 64])
    mov(r10, r1)
    ldr(r1, [r7, 68])
    mov(r11, r1)
    mov(r0, 0)
