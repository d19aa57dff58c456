"""Inline-Thumb last phase of `device.dsp.features_fd_asm`'s fd8 (identical
integers to `device.dsp.features_fd.fd8`; ARM MicroPython only, armv6m subset):
`bins(tab)` forms the selected bins of the last stage (X_k = a_k + t_k, k < N/2)
and their powers for channel c (tab byte 52), its MAD and rail count, and moves
tab to the next channel (c + 1, channel address + stride); bytes of `tab` as in
`features_fd_asm`'s doc, which runs the load and the stages first. Labels L21..L24
are the names `features_fd_asm` uses (each distinct label is a qstr in RAM compiled
from .py); register forms missing from the assembler are data(2, ...) with the
instruction in the comment (tests/test_features_fd_asm.py re-encodes them)."""

import micropython


@micropython.asm_thumb
def bins(r0):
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
    # ---- last stage, selected bins only: r8 &bins[8c + q], r9 &out[8c + q], r10 end
    label(L21)                  # LAST
    ldr(r0, [r7, 52])
    lsl(r0, r0, 4)
    ldr(r1, [r7, 40])
    add(r0, r0, r1)
    mov(r8, r0)
    add(r0, 16)
    mov(r10, r0)
    ldr(r1, [r7, 52])
    lsl(r1, r1, 5)
    ldr(r2, [r7, 44])
    add(r1, r1, r2)
    mov(r9, r1)
    label(L22)                  # BIN
    mov(r7, r11)
    mov(r0, r8)
    ldrh(r0, [r0, 0])
    lsl(r0, r0, 1)              # r0: 2k
    ldr(r1, [r7, 28])
    add(r1, r1, r0)
    ldrh(r3, [r1, 0])
    lsl(r3, r3, 16)
    asr(r3, r3, 16)             # c
    ldr(r2, [r7, 48])           # r2: N bytes = N/2 slots
    add(r1, r1, r2)
    ldrh(r4, [r1, 0])
    lsl(r4, r4, 16)
    asr(r4, r4, 16)             # s
    ldr(r1, [r7, 32])
    add(r1, r1, r0)             # &re[k]
    ldr(r5, [r7, 36])
    add(r5, r5, r0)             # &im[k]
    data(2, 0x5E8E)  # ldrsh r6, [r1, r2]
    mul(r6, r3)
    data(2, 0x5EA8)  # ldrsh r0, [r5, r2]
    mul(r0, r4)
    add(r6, r6, r0)
    asr(r6, r6, 13)
    add(r6, 1)
    asr(r6, r6, 1)              # tr
    data(2, 0x5EA8)  # ldrsh r0, [r5, r2]
    mul(r0, r3)
    data(2, 0x5E8B)  # ldrsh r3, [r1, r2]
    mul(r3, r4)
    sub(r0, r0, r3)
    asr(r0, r0, 13)
    add(r0, 1)
    asr(r0, r0, 1)              # ti
    ldrh(r3, [r1, 0])
    lsl(r3, r3, 16)
    asr(r3, r3, 16)
    add(r3, r3, r6)             # x = re[k] + tr
    ldrh(r4, [r5, 0])
    lsl(r4, r4, 16)
    asr(r4, r4, 16)
    add(r4, r4, r0)             # y = im[k] + ti
    mul(r3, r3)
    lsr(r3, r3, 1)
    mul(r4, r4)
    lsr(r4, r4, 1)
    add(r3, r3, r4)             # pw = (x*x >> 1) + (y*y >> 1)
    ldr(r1, [r7, 56])
    lsl(r1, r1, 1)              # 2e
    mov(r2, 1)
    lsl(r2, r2, 30)
    sub(r2, 1)                  # POWER_MAX
    mov(r4, r2)
    lsr(r4, r1)                 # lim = POWER_MAX >> 2e (0 for 2e >= 32)
    cmp(r3, r4)
    bls(L23)
    mov(r3, r2)
    b(L24)
    label(L23)                  # PWOK
    lsl(r3, r1)
    label(L24)                  # PWSTORE
    mov(r0, r9)
    str(r3, [r0, 0])
    add(r0, 4)
    mov(r9, r0)
    mov(r0, r8)
    add(r0, 2)
    mov(r8, r0)
    data(2, 0x4550)  # cmp r0, r10
    bne(L22)
    # ---- MAD (Q4) at out[8 ch + c], rail count at out[9 ch + c]; next channel
    ldr(r0, [r7, 72])
    lsl(r0, r0, 4)
    ldr(r1, [r7, 20])
    lsr(r0, r1)
    ldr(r1, [r7, 8])
    ldr(r2, [r7, 52])
    lsl(r3, r1, 5)
    lsl(r4, r2, 2)
    add(r3, r3, r4)
    ldr(r4, [r7, 44])
    add(r3, r3, r4)
    str(r0, [r3, 0])
    ldr(r0, [r7, 108])
    lsl(r4, r1, 2)
    add(r3, r3, r4)
    str(r0, [r3, 0])
    add(r2, 1)
    str(r2, [r7, 52])
    ldr(r0, [r7, 68])
    ldr(r3, [r7, 4])
    add(r0, r0, r3)
    str(r0, [r7, 68])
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
