"""The inline-Thumb fd8 (`device/dsp/features_fd_asm.py`) equals the definition
(`device.dsp.features_fd.fd8`) integer for integer on every window length and ADC
width, on full-scale square waves (saturated bin powers), rails, noise and
quiet windows, with the heap locked, on both emulated boards (.py and .mpy);
where asm_thumb is missing the module does not import. Also: every raw
instruction a `device/**/*_asm.py` module emits as data() is the one its comment names."""

import re
import subprocess
import sys

import pytest

from mpy import ROOT, kernel_impls, mpy_env, run_micropython


# Prints per case: n span kind python==viper python==asm|None sum(features) max(features)
CASES = r"""
from array import array
from device.dsp import features_fd as D
try:
    from micropython import heap_lock, heap_unlock
except ImportError:         # CPython: the reference run
    heap_lock = heap_unlock = lambda: None
try:
    from device.dsp import features_fd_viper as V
except (ImportError, SyntaxError):
    V = None
try:
    from device.dsp import features_fd_asm as A
except (ImportError, SyntaxError, AttributeError):
    A = None
print("asm", A is not None)
if A is not None:
    from device.dsp import kernels
    print("default", kernels.DEFAULT, kernels.get(kernels.DEFAULT, "fd8") is A.fd8)


def fill(buf, n, stride, ch, span, kind, seed):
    for c in range(ch):
        for t in range(n):
            seed = (seed * 1103 + 12345) & 0x7FFFF
            if kind == 0:       # rail-to-rail noise, rails included
                k = seed % 7
                x = 0 if k == 0 else span if k == 1 else (seed >> 2) % (span + 1)
            elif kind == 1:     # full-scale Nyquist square wave
                x = span if (t + c) % 2 else 0
            elif kind == 2:     # full-scale square wave at N/8 samples per half period
                x = span if (t // max(1, n // 8) + c) % 2 else 0
            elif kind == 3:     # quiet: +-20 counts around mid-scale (no block scaling)
                x = span // 2 + seed % 41 - 20
            elif kind == 4:     # a single full-scale step
                x = span if t >= n // 2 else 0
            else:               # constant at the top rail
                x = span
            buf[1 + c * stride + t] = x
    return seed


def case(n, span, ch, kind):
    stride = n + 3
    buf = array("H", bytes(2 * (ch * stride + 2)))
    fill(buf, n, stride, ch, span, kind, n * 31 + span + kind)
    pre = D.fd_pre(span)
    bins = tuple((3 * c + q * 7 + kind) % (n // 2) for c in range(ch) for q in range(8))
    plan = D.FFTPlan(n, ch, (pre,) + bins, stride, span)
    want = array("i", bytes(4 * 10 * ch))
    got_v = array("i", bytes(4 * 10 * ch))
    got_a = array("i", bytes(4 * 10 * ch))
    heap_lock()
    try:
        D.fd8(buf, 1, plan, want)
        if V is not None:
            V.fd8(buf, 1, plan, got_v)
        if A is not None:
            A.fd8(buf, 1, plan, got_a)
    finally:
        heap_unlock()
    print(n, span, kind, V is None or got_v == want, (got_a == want) if A is not None else None,
          sum(want[:8 * ch]) % 1000003, max(want[:8 * ch]))


for n in (8, 16, 32, 64, 128, 256, 1024):
    for span in (4095, 65535):
        for kind in range(6):
            case(n, span, 3 if n <= 256 else 1, kind)
"""


def _cpython(code):
    env = dict(mpy_env())
    env["PYTHONPATH"] = env["MICROPYPATH"].replace(".frozen", "")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip().splitlines()


_reference = []


@pytest.mark.mcu
def test_asm_fd8_equals_definition_heap_locked(mcu):
    if not _reference:
        _reference.extend(_cpython(CASES))
    lines = run_micropython(CASES).strip().splitlines()
    asm = "asm" in kernel_impls(mcu)
    assert lines[0] == "asm %s" % asm
    if asm:             # the inline-Thumb fd8 is what a Classifier uses on ARM
        assert lines.pop(1) == "default asm True"
    assert len(lines) == len(_reference) == 1 + 7 * 2 * 6
    saturated = 0
    for got, ref in zip(lines[1:], _reference[1:]):
        g, r = got.split(), ref.split()
        assert g[3] == "True", got                      # viper == definition
        assert g[4] == ("True" if asm else "None"), got  # inline Thumb == definition
        assert g[:3] + g[5:] == r[:3] + r[5:], (got, ref)  # the definition: same integers as CPython
        saturated += int(r[6]) == (1 << 30) - 1
    assert saturated >= 4         # the full-scale cases do reach the saturated bin power


# encodings of the register forms the module writes as data(2, ...)
def _encode(m):
    g = re.fullmatch(r"(ldrsh|ldrh|strh) r(\d), \[r(\d), r(\d)\]", m)
    if g:
        op = {"ldrsh": 0b0101111, "ldrh": 0b0101101, "strh": 0b0101001}[g[1]]
        return op << 9 | int(g[4]) << 6 | int(g[3]) << 3 | int(g[2])
    g = re.fullmatch(r"(add|cmp) r(\d+), r(\d+)", m)      # format 5, one register r8-r12
    assert g, m
    d, s = int(g[2]), int(g[3])
    assert (d >= 8 or s >= 8) and d <= 12 and s <= 12, m
    return {"add": 0b01000100, "cmp": 0b01000101}[g[1]] << 8 | (d >> 3) << 7 | s << 3 | (d & 7)


def test_raw_instructions_match_their_comments():
    found = {p.relative_to(ROOT).as_posix(): re.findall(r"data\(2, 0x([0-9A-F]{4})\)  # (.*)", p.read_text())
             for p in sorted((ROOT / "device").rglob("*_asm.py"))}
    found = {k: v for k, v in found.items() if v}
    assert {"device/dsp/features_fd_asm.py", "device/dsp/features_fd_load_asm.py",
            "device/dsp/features_fd_bins_asm.py", "device/safety/quality_sums_asm.py"} <= set(found)
    for name, words in found.items():
        for word, mnemonic in words:
            assert int(word, 16) == _encode(mnemonic.strip()), (name, mnemonic)

