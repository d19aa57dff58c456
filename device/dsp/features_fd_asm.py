"""Inline-Thumb twin of `device.dsp.features_fd.fd8` (identical outputs; the
definition, units, block-floating-point rule and bounds are in that module).
ARM MicroPython only, armv6m (Thumb-1) subset, so one source runs on
Cortex-M0/M0+ (RP2040) and M3/M4/M7; elsewhere importing it raises
ImportError, SyntaxError or AttributeError and `device.dsp.kernels` keeps viper.

`fd8(buf, base, plan, out)` is viper: it writes the plan's sizes and the data
addresses of its arrays into the scratch table `_TAB` and runs three phases
on it per channel: `features_fd_load_asm.load` (sum, rails, im = 0, the
bit-reversed load), `_fd8` (the stages but the last) and
`features_fd_bins_asm.bins` (the last stage's bins, MAD, rails; next channel).
`_TAB` bytes: 0 &buf[base], 4 stride (bytes), 8 channels, 12 pre, 16 span,
20 log2 N, 24 &rev, 28 &tw, 32 &re, 36 &im, 40 &bins, 44 &out, 48 N; the rest
is the routine's own scratch (52 c, 56 e, 60 h, 64 bound, 68 channel address,
72 sum|d|, 76 twiddle step (bytes), 80-88 butterfly loop, 92-104 r8-r11,
108 rail count). Not re-entrant (one table): main loop only, as the others.

Same integers as the definition, computed in a cheaper order:
- the butterflies of a stage run twiddle by twiddle (each butterfly touches its
  own two slots, so the order does not change a result);
- the last stage forms only the selected bins (X_k = a_k + t_k, k < N/2);
- (p + 8192) >> 14 is ((p >> 13) + 1) >> 1 (equal for every integer p);
- a part is only stored, never read back, from its low 16 bits, so a + t and
  a - t start from the unsigned halfword of a;
- the block-floating-point shift: before a stage, sh is the number of
  thresholds T_0 = BFP_LIMIT, T_s+1 = 2 T_s + 1 that the largest |part| exceeds
  ((mx >> s) > BFP_LIMIT iff mx > T_s), found by one pass that compares every
  part with the current threshold (|v| > T iff unsigned(v + T) > 2T). The pass
  is skipped while a bound B on every |part| stays <= BFP_LIMIT (then sh = 0):
  after the load B = ceil(max|d| / 2**pre), after a scan B = BFP_LIMIT, and a
  stage maps B to 3B + 1 (|t| <= 2B: |c|, |s| <= 2**14). So quiet windows skip it.
Bounds (machine words, nothing wraps): parts within +/-32752 (the definition),
products < 2**29, the twiddle sums < 2**30, squares < 2**30, sum|d| << 4 < 2**30.

Register forms of ldrh/ldrsh/strh and add/cmp with r8-r12 are missing from
MicroPython's assembler: they are emitted as data(2, ...) with the
instruction in the comment (tests/test_features_fd_asm.py re-encodes every
one). Labels are L0, L1, ... (what each stands for is the comment on its
`label` line), the names `features_td_asm` and `network_asm` use (each distinct
label is a qstr in RAM when device/ is compiled from .py).
"""

from array import array

import micropython

from device.dsp.features_fd_bins_asm import bins
from device.dsp.features_fd_load_asm import load

_TAB = array("i", bytes(4 * 28))


@micropython.asm_thumb
def _fd8(r0):
    mov(r7, r0)
    mov(r1, r8)
    str(r1, [r7, 92])
    mov(r1, r9)
    str(r1, [r7, 96])
    mov(r1, r10)
    str(r1, [r7, 100])
    mov(r1, r11)
    str(r1, [r7, 104])
    mov(r11, r7)                # r11: table, all along
    # ---- stages
    label(L8)                   # STAGE
    mov(r7, r11)
    ldr(r0, [r7, 64])
    mov(r1, 0x34)
    lsl(r1, r1, 8)
    add(r1, 0xF8)               # r1: BFP_LIMIT = 13560
    cmp(r0, r1)
    bgt(L9)
    b(L17)
    # r0 offset (bytes, N-1 .. 0), r1 &re, r2 &im, r3 T, r4 2T, r5 sh, r6 v
    label(L9)                   # SCAN
    mov(r3, r1)
    lsl(r4, r3, 1)
    mov(r5, 0)
    ldr(r1, [r7, 32])
    ldr(r2, [r7, 36])
    ldr(r0, [r7, 48])
    lsl(r0, r0, 1)
    sub(r0, 2)
    label(L10)                  # SCRE
    data(2, 0x5E0E)  # ldrsh r6, [r1, r0]
    add(r6, r6, r3)
    cmp(r6, r4)
    bhi(L12)
    label(L11)                  # SCIM
    data(2, 0x5E16)  # ldrsh r6, [r2, r0]
    add(r6, r6, r3)
    cmp(r6, r4)
    bhi(L13)
    sub(r0, 2)
    bpl(L10)
    b(L14)
    label(L12)                  # SCUPRE |re| > T: sh += 1, T = 2T + 1, check it again
    add(r5, 1)
    lsl(r3, r3, 1)
    add(r3, 1)
    lsl(r4, r3, 1)
    b(L10)
    label(L13)                  # SCUPIM
    add(r5, 1)
    lsl(r3, r3, 1)
    add(r3, 1)
    lsl(r4, r3, 1)
    b(L11)
    label(L14)                  # SCDONE
    cmp(r5, 0)
    beq(L16)
    ldr(r0, [r7, 56])
    add(r0, r0, r5)
    str(r0, [r7, 56])           # e += sh
    ldr(r0, [r7, 48])
    lsl(r0, r0, 1)
    sub(r0, 2)
    label(L15)                  # SHIFT
    data(2, 0x5E0E)  # ldrsh r6, [r1, r0]
    asr(r6, r5)
    data(2, 0x520E)  # strh r6, [r1, r0]
    data(2, 0x5E16)  # ldrsh r6, [r2, r0]
    asr(r6, r5)
    data(2, 0x5216)  # strh r6, [r2, r0]
    sub(r0, 2)
    bpl(L15)
    label(L16)                  # NOSHIFT
    mov(r0, 0x34)
    lsl(r0, r0, 8)
    add(r0, 0xF8)
    str(r0, [r7, 64])           # B = BFP_LIMIT (sh = 0: max <= T_0; else max >> sh <= T_0)
    label(L17)                  # SCALED
    ldr(r0, [r7, 60])
    lsl(r0, r0, 1)
    ldr(r1, [r7, 48])
    cmp(r0, r1)
    bne(L18)
    b(L25)                      # the last stage: features_fd_bins_asm
    # ---- one stage: r8 4h bytes, r9 end of re, r10 im - re; table 80 &re[k], 84 &tw[k*step], 88 &re[h]
    label(L18)                  # BFLY
    ldr(r2, [r7, 60])
    lsl(r2, r2, 1)              # r2: h in bytes, all along
    lsl(r0, r2, 1)
    mov(r8, r0)
    ldr(r0, [r7, 32])
    ldr(r1, [r7, 48])
    lsl(r1, r1, 1)
    add(r1, r1, r0)
    mov(r9, r1)
    ldr(r1, [r7, 36])
    sub(r1, r1, r0)
    mov(r10, r1)
    str(r0, [r7, 80])
    add(r1, r0, r2)
    str(r1, [r7, 88])
    ldr(r1, [r7, 28])
    str(r1, [r7, 84])
    label(L19)                  # TWID
    mov(r7, r11)
    ldr(r1, [r7, 84])
    ldrh(r3, [r1, 0])
    lsl(r3, r3, 16)
    asr(r3, r3, 16)             # r3: c (Q14)
    ldr(r0, [r7, 48])
    add(r1, r1, r0)
    ldrh(r4, [r1, 0])
    lsl(r4, r4, 16)
    asr(r4, r4, 16)             # r4: s (Q14)
    ldr(r0, [r7, 80])           # r0: &re[j]
    mov(r1, r10)
    add(r1, r1, r0)             # r1: &im[j]
    # butterfly: r0 &re[j], r1 &im[j], r2 h bytes (-> slot q = j + h), r3 c, r4 s
    label(L20)                  # BUTTER
    data(2, 0x5E85)  # ldrsh r5, [r0, r2]
    mul(r5, r3)
    data(2, 0x5E8E)  # ldrsh r6, [r1, r2]
    mul(r6, r4)
    add(r5, r5, r6)
    asr(r5, r5, 13)
    add(r5, 1)
    asr(r5, r5, 1)              # tr = (br c + bi s + 8192) >> 14
    data(2, 0x5E8E)  # ldrsh r6, [r1, r2]
    mul(r6, r3)
    data(2, 0x5E87)  # ldrsh r7, [r0, r2]
    mul(r7, r4)
    sub(r6, r6, r7)
    asr(r6, r6, 13)
    add(r6, 1)
    asr(r6, r6, 1)              # ti = (bi c - br s + 8192) >> 14
    ldrh(r7, [r0, 0])
    add(r7, r7, r5)
    strh(r7, [r0, 0])           # re[j] = ar + tr
    sub(r7, r7, r5)
    sub(r7, r7, r5)
    data(2, 0x5287)  # strh r7, [r0, r2]
    ldrh(r7, [r1, 0])
    add(r7, r7, r6)
    strh(r7, [r1, 0])           # im[j] = ai + ti
    sub(r7, r7, r6)
    sub(r7, r7, r6)
    data(2, 0x528F)  # strh r7, [r1, r2]
    data(2, 0x4440)  # add r0, r8
    data(2, 0x4441)  # add r1, r8
    data(2, 0x4548)  # cmp r0, r9
    bcc(L20)
    mov(r7, r11)
    ldr(r0, [r7, 80])
    add(r0, 2)
    str(r0, [r7, 80])
    ldr(r1, [r7, 84])
    ldr(r5, [r7, 76])
    add(r1, r1, r5)
    str(r1, [r7, 84])
    ldr(r1, [r7, 88])
    cmp(r0, r1)
    bne(L19)
    ldr(r0, [r7, 64])
    lsl(r1, r0, 1)
    add(r0, r0, r1)
    add(r0, 1)
    str(r0, [r7, 64])           # B = 3B + 1
    ldr(r0, [r7, 60])
    lsl(r0, r0, 1)
    str(r0, [r7, 60])           # h *= 2
    ldr(r0, [r7, 76])
    lsr(r0, r0, 1)
    str(r0, [r7, 76])
    b(L8)
    label(L25)                  # END
    mov(r7, r11)
    ldr(r1, [r7, 92])
    mov(r8, r1)
    ldr(r1, [r7, 96])
    mov(r9, r1)
    ldr(r1, [r7, 100])
    mov(r10, r1)
    ldr(r1, [r7, 104])
    mov(r11, r1)
    mov(r0, 0)


@micropython.viper
def fd8(buf, base: int, plan, out):
    t = ptr32(_TAB)
    p = ptr32(plan.p)
    t[0] = uint(ptr16(buf)) + uint(base << 1)
    t[1] = p[1] << 1
    t[2] = p[2]
    t[3] = p[3]
    t[4] = p[4]
    t[5] = p[5]
    t[6] = uint(ptr16(plan.rev))
    t[7] = uint(ptr16(plan.tw))
    t[8] = uint(ptr16(plan.re))
    t[9] = uint(ptr16(plan.im))
    t[10] = uint(ptr16(plan.bins))
    t[11] = uint(ptr32(out))
    t[12] = p[0]
    t[13] = 0                   # c
    t[17] = t[0]                # channel 0's first sample
    c = 0
    ch = int(p[2])
    while c < ch:
        load(_TAB)
        _fd8(_TAB)
        bins(_TAB)
        c += 1
