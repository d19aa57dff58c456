"""Inline-Thumb twin of `device.safety.quality.measure` (identical outputs; the
figures, units, parameter layout and bounds are in that module). ARM
MicroPython only, armv6m (Thumb-1) subset; elsewhere importing it raises
ImportError, SyntaxError or AttributeError and `device.safety.quality` keeps viper.

`measure(buf, base, p, st)` is viper: it copies `p` and the data addresses
into the scratch table `_TAB` and runs two phases on it per channel:
`quality_sums_asm.sums` (the four passes) and `_measure` (the figures; next channel). `_TAB` bytes:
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

from device.safety.quality_sums_asm import sums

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
    t[12] = t[0]                # channel 0's first sample
    t[18] = t[10]               # &st[0]
    ch = int(q[2])
    t[11] = ch
    c = 0
    while c < ch:
        sums(_TAB)
        _measure(_TAB)
        c += 1
