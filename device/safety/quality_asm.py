"""Inline-Thumb twin of `device.safety.quality.measure` (identical outputs; the
figures, units, parameter layout and bounds are in that module). ARM
MicroPython only, armv6m (Thumb-1) subset; elsewhere importing it raises
ImportError, SyntaxError or AttributeError and `device.safety.quality` keeps viper.

`measure(buf, base, p, st)` is viper: it copies `p` and the data addresses
into the scratch table `_TAB` and calls `_measure(_TAB)`. `_TAB` bytes:
0 &buf[base], 4 stride (bytes), 8 channels, 12 N, 16 H, 20 K50, 24 K60,
28 TDEN, 32 WDEN, 36 window shift, 40 &st, 116 P_RUN_REF; the rest is the
routine's scratch (44 channels left, 48 channel address, 52 m, 56-68 r8-r11,
72 &st[c*NSTAT], 76 sum y, 80 sum of its prefix sums, 84 S_ABS, 88 longest
flat run, 92 S_DIFF, 96 hop sum, 100 sum of its prefix sums, 104 min notch
residual, 108 hn, 112 &hop).
Not re-entrant (one table): main loop only.

Same integers as the definition, in four passes per channel (window: sums;
window: |d|, flat runs; hop: |x - x_prev|, sums; hop: notch residuals) and with
sum j y_j = n sum y - sum_j (y_0 + ... + y_j) (no multiply per sample), so
t = 2 sum j y_j - (n - 1) sum y = (n + 1) sum y - 2 sum_j (y_0 + ... + y_j); every
such sum is <= n * n * (span >> k) < 2**29 (the definition's bounds), and the
divisions (shift-subtract, armv6m has none) have operands in 0..2**30 - 1 and
a divisor >= 1 (the wrapper refuses N < 3, where the definition divides by 0).

Register forms of ldrh and cmp with r8-r12 are emitted as data(2, ...) with
the instruction in the comment (tests/test_features_fd_asm.py re-encodes them).
Labels are L0, L1, ..., as in the other asm modules (qstrs when compiled from .py).
"""

from array import array

import micropython

_TAB = array("i", bytes(4 * 30))


@micropython.asm_thumb
def _measure(r0):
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
    ldr(r0, [r7, 0])
    str(r0, [r7, 48])
    ldr(r0, [r7, 40])
    str(r0, [r7, 72])
    ldr(r0, [r7, 8])
    str(r0, [r7, 44])
    cmp(r0, 0)
    bne(L0)
    b(L25)
    label(L0)                   # CHAN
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
    # ---- figures into st[c*NSTAT + S_*]
    ldr(r6, [r7, 72])
    ldr(r0, [r7, 92])
    str(r0, [r6, 0])            # S_DIFF
    ldr(r0, [r7, 88])
    cmp(r0, 0)
    beq(L14)
    add(r0, 1)
    label(L14)                  # RUN0
    str(r0, [r6, 4])            # S_RUN = best + 1 if best else 0
    ldr(r0, [r7, 84])
    str(r0, [r6, 12])           # S_ABS
    ldr(r0, [r7, 104])
    ldr(r1, [r7, 92])
    mov(r2, 1)
    lsl(r2, r2, 24)
    cmp(r0, r2)
    bcs(L15)
    lsl(r0, r0, 5)
    lsr(r1, r1, 3)
    add(r1, 1)
    b(L16)
    label(L15)                  # MBIG
    lsr(r1, r1, 8)
    add(r1, 1)
    label(L16)                  # MDIV
    bl(L21)
    mov(r7, r11)
    ldr(r6, [r7, 72])
    str(r0, [r6, 8])            # S_MAINS
    ldr(r0, [r7, 96])
    lsl(r0, r0, 4)
    ldr(r1, [r7, 108])
    bl(L21)
    mov(r7, r11)
    ldr(r6, [r7, 72])
    str(r0, [r6, 16])           # S_MEAN = (hop sum << 4) // hn
    mov(r3, 0)                  # r3: 1 if the slope is negative (DIV keeps r2, r3, r7)
    ldr(r0, [r7, 108])
    add(r0, 1)
    ldr(r1, [r7, 96])
    mul(r0, r1)
    ldr(r1, [r7, 100])
    lsl(r1, r1, 1)
    sub(r0, r0, r1)             # t = (hn + 1) hs - 2 sum of prefix sums
    bpl(L17)
    neg(r0, r0)
    mov(r3, 1)
    label(L17)                  # TPOS
    mov(r2, 6)
    mul(r0, r2)
    ldr(r1, [r7, 28])
    bl(L21)
    cmp(r3, 0)
    beq(L18)
    neg(r0, r0)
    label(L18)                  # TSIGN
    mov(r7, r11)
    ldr(r6, [r7, 72])
    str(r0, [r6, 32])           # S_TREND
    mov(r3, 0)
    ldr(r0, [r7, 12])
    add(r0, 1)
    ldr(r1, [r7, 76])
    mul(r0, r1)
    ldr(r1, [r7, 80])
    lsl(r1, r1, 1)
    sub(r0, r0, r1)             # tw = (N + 1) sum y - 2 sum of prefix sums
    bpl(L19)
    neg(r0, r0)
    mov(r3, 1)
    label(L19)                  # WPOS
    mov(r2, 6)
    mul(r0, r2)
    ldr(r1, [r7, 32])
    bl(L21)
    mov(r7, r11)
    ldr(r1, [r7, 36])
    lsl(r0, r1)
    cmp(r3, 0)
    beq(L20)
    neg(r0, r0)
    label(L20)                  # WSIGN
    ldr(r6, [r7, 72])
    str(r0, [r6, 40])           # S_WTREND
    add(r6, 48)                 # NSTAT words
    str(r6, [r7, 72])
    ldr(r0, [r7, 48])
    ldr(r1, [r7, 4])
    add(r0, r0, r1)
    str(r0, [r7, 48])
    ldr(r0, [r7, 44])
    sub(r0, 1)
    str(r0, [r7, 44])
    beq(L25)
    b(L0)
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


@micropython.viper
def measure(buf, base: int, p, st):
    q = ptr32(p)
    if int(q[0]) < 3:
        raise ValueError("window too short")
    t = ptr32(_TAB)
    t[0] = uint(ptr16(buf)) + uint(base << 1)
    t[1] = q[1] << 1
    t[2] = q[2]
    t[3] = q[0]
    t[4] = q[3]
    t[5] = q[4]
    t[6] = q[5]
    t[7] = q[6]
    t[8] = q[7]
    t[9] = q[8]
    t[10] = uint(ptr32(st))
    t[29] = q[9]
    _measure(_TAB)
