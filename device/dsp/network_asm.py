"""Inline-Thumb twin of `device.dsp.network.mlp` (identical outputs; definitions,
units and layout in that module). ARM MicroPython only, armv6m (Thumb-1)
subset; elsewhere importing it raises ImportError, SyntaxError or
AttributeError and `device.dsp.kernels` keeps the viper/Python network.

`mlp(m, feats, out)` is viper: it writes the model's sizes and array addresses
into the scratch table `_TAB` (only for a model other than the last call's, which
`_LAST` keeps alive so its addresses cannot be reused) and runs the two phases on
it: `network_in_asm.inputs` (z16 from feats), then `_mlp` (the layers and the
confidence). A caller with fixed arrays (`device.dsp.pipeline.Classifier`) builds
its own table once with `table(m, feats, out)` and calls `core(tab)`.
`_TAB` words: 0 F, 1 H, 2 K, 3 log2, 4 f1, 5 f2, 6 &w16, 7 &b32, 8 &z16,
9 &TANH_Q12, 10 &EXP_Q14, 11 &LOG2_Q8, 12 &feats, 13 &out, 16 best, 17 l_max.
int16 loads are sign-extended with lsl/asr 16; products and sums are Python's,
inside +/-2**30 by the load-time bounds. Not re-entrant (one table): main loop only.
Labels are L0, L1, ... (what each stands for: the comment on its `label` line), the
names every asm twin uses: compiled from .py, each distinct label is a qstr in RAM.
"""

from array import array

import micropython

from device.dsp.luts import EXP_Q14, LOG2_Q8, TANH_Q12
from device.dsp.network_in_asm import inputs

_TAB = array("i", bytes(4 * 18))


@micropython.asm_thumb
def _mlp(r0):
    push({r0})
    mov(r7, r0)                 # r7: table, all along
    # ---- hidden: h_j = tansig((b1_j + sum_i W1_ji z_i) >> f1); r6: weight pointer
    ldr(r6, [r7, 24])
    ldr(r1, [r7, 0])
    lsl(r2, r1, 2)
    add(r2, r2, r1)
    add(r2, r2, r1)
    add(r6, r6, r2)             # &w[3F]
    mov(r5, 0)                  # j
    label(L13)                  # HID
    ldr(r0, [r7, 28])
    lsl(r1, r5, 2)
    add(r0, r0, r1)
    ldr(r0, [r0, 0])
    mov(r1, 1)
    lsl(r1, r1, 29)
    sub(r0, r0, r1)             # acc = b1_j (stored + BIAS_OFFSET)
    ldr(r2, [r7, 32])
    ldr(r3, [r7, 0])
    lsl(r3, r3, 1)
    add(r3, r3, r2)
    label(L14)                  # MAC1
    ldrh(r1, [r6, 0])
    lsl(r1, r1, 16)
    asr(r1, r1, 16)
    ldrh(r4, [r2, 0])
    lsl(r4, r4, 16)
    asr(r4, r4, 16)
    mul(r1, r4)
    add(r0, r0, r1)
    add(r6, 2)
    add(r2, 2)
    cmp(r2, r3)
    bne(L14)
    ldr(r1, [r7, 16])
    asr(r0, r1)                 # a = acc >> f1
    mov(r4, 0)
    cmp(r0, 0)
    bge(L15)
    neg(r0, r0)
    mov(r4, 1)
    label(L15)                  # POS
    lsr(r1, r0, 7)              # table index
    ldr(r2, [r7, 36])
    mov(r3, 255)
    cmp(r1, r3)
    bls(L16)
    mov(r3, 1)
    lsl(r3, r3, 9)
    add(r2, r2, r3)
    ldrh(r0, [r2, 0])           # TANH_Q12[256]
    b(L17)
    label(L16)                  # INTERP
    lsl(r3, r1, 1)
    add(r2, r2, r3)
    ldrh(r1, [r2, 0])           # y0
    ldrh(r3, [r2, 2])
    sub(r3, r3, r1)
    mov(r2, 127)
    and_(r0, r2)
    mul(r3, r0)
    asr(r3, r3, 7)
    add(r0, r1, r3)
    label(L17)                  # SIGN
    cmp(r4, 0)
    beq(L18)
    neg(r0, r0)
    label(L18)                  # STORE_H
    ldr(r2, [r7, 32])
    ldr(r1, [r7, 0])
    add(r1, r1, r5)
    lsl(r1, r1, 1)
    add(r2, r2, r1)
    strh(r0, [r2, 0])           # z[F + j]
    add(r5, 1)
    ldr(r1, [r7, 4])
    cmp(r5, r1)
    bge(L19)
    b(L13)
    label(L19)                  # HID_DONE
    # ---- outputs: l_k = b2_k + sum_j W2_kj h_j; first largest wins
    mov(r5, 0)                  # o
    label(L20)                  # OUT
    ldr(r0, [r7, 28])
    ldr(r1, [r7, 4])
    add(r1, r1, r5)
    lsl(r1, r1, 2)
    add(r0, r0, r1)
    ldr(r0, [r0, 0])
    mov(r1, 1)
    lsl(r1, r1, 29)
    sub(r0, r0, r1)             # acc = b2_o
    ldr(r2, [r7, 32])
    ldr(r3, [r7, 0])
    lsl(r3, r3, 1)
    add(r2, r2, r3)             # &h[0]
    ldr(r3, [r7, 4])
    lsl(r3, r3, 1)
    add(r3, r3, r2)
    label(L21)                  # MAC2
    ldrh(r1, [r6, 0])
    lsl(r1, r1, 16)
    asr(r1, r1, 16)
    ldrh(r4, [r2, 0])
    lsl(r4, r4, 16)
    asr(r4, r4, 16)
    mul(r1, r4)
    add(r0, r0, r1)
    add(r6, 2)
    add(r2, 2)
    cmp(r2, r3)
    bne(L21)
    ldr(r2, [r7, 52])
    lsl(r1, r5, 2)
    add(r2, r2, r1)
    str(r0, [r2, 0])            # out[o] = l_o
    ldr(r3, [r7, 20])
    add(r3, 8)
    mov(r4, r0)
    asr(r4, r3)
    mov(r1, 1)
    lsl(r1, r1, 29)
    add(r4, r4, r1)
    ldr(r1, [r7, 8])
    add(r1, 1)
    lsl(r1, r1, 2)
    add(r1, r1, r2)
    str(r4, [r1, 0])            # out[K + 1 + o] = (l_o >> (8 + f2)) + BIAS
    cmp(r5, 0)
    beq(L22)
    ldr(r1, [r7, 68])
    cmp(r0, r1)
    ble(L23)
    label(L22)                  # BEST
    str(r0, [r7, 68])
    str(r5, [r7, 64])
    label(L23)                  # NOT_BEST
    add(r5, 1)
    ldr(r1, [r7, 8])
    cmp(r5, r1)
    bge(L24)
    b(L20)
    label(L24)                  # OUT_DONE
    # ---- confidence = (EXP_Q14[0] << 14) // sum over g = q_max - q_k < 256 of EXP_Q14[g]
    ldr(r3, [r7, 20])
    add(r3, 8)
    ldr(r0, [r7, 68])
    asr(r0, r3)
    mov(r1, 1)
    lsl(r1, r1, 29)
    add(r0, r0, r1)             # q_max + BIAS
    ldr(r2, [r7, 52])
    ldr(r1, [r7, 8])
    add(r1, 1)
    lsl(r1, r1, 2)
    add(r2, r2, r1)
    ldr(r3, [r7, 8])
    lsl(r3, r3, 2)
    add(r3, r3, r2)
    mov(r4, 0)
    ldr(r6, [r7, 40])
    mov(r5, 255)
    label(L25)                  # SM
    ldr(r1, [r2, 0])
    sub(r1, r0, r1)
    cmp(r1, r5)
    bgt(L26)
    lsl(r1, r1, 1)
    add(r1, r1, r6)
    ldrh(r1, [r1, 0])
    add(r4, r4, r1)
    label(L26)                  # SM_SKIP
    add(r2, 4)
    cmp(r2, r3)
    bne(L25)
    ldrh(r0, [r6, 0])
    lsl(r0, r0, 14)
    mov(r1, r4)
    bl(L27)
    ldr(r2, [r7, 52])
    ldr(r1, [r7, 8])
    lsl(r1, r1, 2)
    add(r2, r2, r1)
    str(r0, [r2, 0])            # out[K] = confidence
    ldr(r0, [r7, 64])           # return the winner
    pop({r1})
    b(L31)
    # ---- r0 = r0 // r1 for 0 <= r0 < 2**30, r1 > 0 (shift-subtract); uses r4-r6
    label(L27)                  # DIV
    mov(r4, 0)
    mov(r5, 1)
    mov(r6, r1)
    label(L28)                  # DIV_UP
    cmp(r6, r0)
    bcs(L29)
    lsl(r6, r6, 1)
    lsl(r5, r5, 1)
    b(L28)
    label(L29)                  # DIV_DOWN
    cmp(r0, r6)
    bcc(L30)
    sub(r0, r0, r6)
    add(r4, r4, r5)
    label(L30)                  # DIV_NEXT
    lsr(r6, r6, 1)
    lsr(r5, r5, 1)
    bne(L29)
    mov(r0, r4)
    bx(lr)
    label(L31)                  # END


_LAST = None        # the model whose sizes and addresses _TAB holds (kept alive here)


@micropython.viper
def _fill(t, m):
    # words 0..11 of table `t` from model `m` (its sizes and array addresses)
    p = ptr32(t)
    d = ptr32(m.dims)
    i = 0
    while i < 6:
        p[i] = d[i]
        i += 1
    p[6] = uint(ptr16(m.w16))
    p[7] = uint(ptr32(m.b32))
    p[8] = uint(ptr16(m.z16))
    p[9] = uint(ptr16(TANH_Q12))
    p[10] = uint(ptr16(EXP_Q14))
    p[11] = uint(ptr16(LOG2_Q8))


@micropython.viper
def _bind(t, feats, out):
    p = ptr32(t)
    p[12] = uint(ptr32(feats))
    p[13] = uint(ptr32(out))


@micropython.viper
def mlp(m, feats, out) -> int:
    global _LAST
    if m is not _LAST:          # a model's arrays are fixed once it is built
        _fill(_TAB, m)
        _LAST = m
    t = ptr32(_TAB)
    t[12] = uint(ptr32(feats))
    t[13] = uint(ptr32(out))
    inputs(_TAB)
    return int(_mlp(_TAB))


def table(m, feats, out):
    """A table of its own for `core`: `core(table(m, feats, out))` is
    `mlp(m, feats, out)` without the per-call lookups (the caller keeps `m`,
    `feats` and `out` alive as long as the table: it holds their addresses).
    Allocates the table (72 bytes) once."""
    t = array("i", bytes(4 * 18))
    _fill(t, m)
    _bind(t, feats, out)
    return t


@micropython.viper
def core(t) -> int:
    # core(table) -> class index (see `table`): the inputs, then the layers
    inputs(t)
    return int(_mlp(t))
