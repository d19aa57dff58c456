"""The per-window path at its limits on every MicroPython target (32-bit boards
included): weights at the validator's bounds, worst-case signals, heap locked,
counters started just below their wrap. Viper and Python give the same
integers as CPython; nothing allocates; the validator refuses one step beyond."""

import json
import subprocess
import sys
import types

import pytest

from device import config, model as dmodel
from device.dsp import network
from device.dsp.features_fd import fd_pre
from device.dsp.features_td import var_shift
import mpy
from mpy import ROOT, kernel_impls, mpy_env, run_micropython

LIM = config.SMALL_INT          # 2**30
Z = config.Z_CLAMP


def render(fields):
    """A weights module (text) with `fields` and its checksum."""
    ns = types.SimpleNamespace(**fields)
    body = "".join("%s = %r\n" % (name, getattr(ns, name)) for name, _ in dmodel.FIELDS)
    return '"""test weights at the validator limits"""\n' + body + "CHECKSUM = %d\n" % dmodel.checksum(ns)


def _fill(budget, unit, n):
    """n int16 weights (alternating sign) with sum(|w|) * unit as close to `budget` as allowed."""
    out = []
    left = budget // unit
    for i in range(n):
        w = min(32767, left)
        left -= w
        out.append(w if i % 2 == 0 else -w)
    return tuple(out)


def limit_fields(features, channels, window, adc_min, adc_max, transform="log2", nh=10, no=5):
    """Weights that sit exactly at every bound `device.model` checks."""
    span = adc_max - adc_min
    per = config.FEATURES_PER_CHANNEL[features]
    ni = per * channels
    if features == "fd8":
        fp = (fd_pre(span),) + tuple((3 * c + q * 7) % (window // 2) for c in range(channels) for q in range(8))
    else:
        fp = (var_shift(window, span), 40, 40)
    u_max = dmodel.LOG2Q8_MAX if transform == "log2" else LIM - 1
    pre, off, mul = [], [], []
    for i in range(ni):
        p = 0 if transform == "log2" else 15
        t_max = min(u_max >> p, 32767)
        o = (-32767, 32767, t_max // 2, 0)[i % 4]
        m = min(32767, (LIM - 1) // max(abs(o), abs(t_max - o)))
        pre.append(p)
        off.append(o)
        mul.append(m if i % 3 else -m)
    b1 = tuple((LIM // 2 - 1) if j % 2 else -(LIM // 2) for j in range(nh))
    w1 = ()
    for j in range(nh):
        w1 += _fill(LIM - 1 - abs(b1[j]), Z, ni)
    b2 = tuple((LIM // 4) if k % 2 else -(LIM // 4) for k in range(no))
    w2 = ()
    for k in range(no):
        w2 += _fill(LIM // 2 - 1 - abs(b2[k]), config.Z_ONE, nh)
    return dict(FORMAT="myohand-weights", FORMAT_VERSION=dmodel.FORMAT_VERSION,
                # no per-user control calibration (hand_config decides)
                VOTE_N=0, ONSET_K=0, CONF_MIN_Q14=(), REST_GATE_Q4=(), CHANNELS=channels, FS=2000, WINDOW=window,
                HOP=window // 2, ADC_MIN=adc_min, ADC_MAX=adc_max, ELECTRODES=tuple(range(channels)),
                FEATURES=features, FEATURES_VERSION=1, FEATURE_PARAMS=fp, TRANSFORM=transform,
                CLASS_NAMES=("rest", "open", "grasp", "wrist_cw", "wrist_ccw")[:no],
                N_IN=ni, N_HIDDEN=nh, N_OUT=no, F1=12, F2=13, PRE=tuple(pre), OFF=tuple(off),
                MUL=tuple(mul), W1=w1, B1=b1, W2=w2, B2=b2)


MODELS = {
    "lim_td3": limit_fields("td3", 3, 128, 0, 4095),
    "lim_hud": limit_fields("hudgins4", 3, 128, 0, 4095, transform="linear"),
    "lim_fd8": limit_fields("fd8", 3, 128, 0, 4095),
    "lim_td3_16": limit_fields("td3", 2, 1024, -32768, 32767, transform="linear"),
    "lim_fd8_16": limit_fields("fd8", 2, 256, -32768, 32767, transform="linear"),
}


@pytest.fixture(scope="module")
def limit_weights(tmp_path_factory):
    d = tmp_path_factory.mktemp("limits")
    for name, fields in MODELS.items():
        (d / (name + ".py")).write_text(render(fields))
    return d


def test_limit_weights_load_and_one_step_beyond_is_refused():
    for name, fields in MODELS.items():
        m = dmodel.load_model(types.SimpleNamespace(__name__=name, **fields, CHECKSUM=dmodel.checksum(
            types.SimpleNamespace(**fields))))
        assert m.n_in == fields["N_IN"]

    def refused(fields, word):
        ns = types.SimpleNamespace(**fields)
        ns.CHECKSUM = dmodel.checksum(ns)
        with pytest.raises(dmodel.WeightsError, match=word):
            dmodel.load_model(ns)

    f = MODELS["lim_td3"]
    b1 = list(f["B1"])
    b1[0] = -(LIM // 2) - 1                   # -2**29 - 1: offset-binary word would be negative
    refused(dict(f, B1=tuple(b1)), r"B1 value -536870913 outside")
    b1 = list(f["B1"])
    b1[1] = LIM // 2                          # 2**29
    refused(dict(f, B1=tuple(b1)), r"B1 value 536870912 outside")
    for i in range(4):                        # each (OFF, MUL) pair one step beyond 2**30
        mul = list(f["MUL"])
        mul[i] += 1 if mul[i] > 0 else -1
        if abs(mul[i]) <= 32767:
            refused(dict(f, MUL=tuple(mul)), "input %d: \\(t - OFF\\) \\* MUL can reach" % i)
    w1 = list(f["W1"])
    w1[0] += 1
    refused(dict(f, W1=tuple(w1)), "hidden unit 0 can reach")
    # the bound the validator uses for log2 inputs is the real maximum of log2q8
    assert network.log2q8(LIM - 1) == dmodel.LOG2Q8_MAX
    assert max(network.log2q8(v) for v in (0, 1, LIM - 2, LIM - 1, 1 << 29)) == dmodel.LOG2Q8_MAX


# Worst-case signals through every kernel with the heap locked the whole time;
# prints one JSON line: impl -> per window [class, confidence, features..., outputs...]
WORST = r"""
import json, micropython
from array import array
from device.dsp import kernels
from device.model import load_model
from device.dsp.pipeline import Classifier
import {weights} as W

m = load_model(W)
span = m.adc_max - m.adc_min
n = m.window


def run(impl):     # a function: module-level names would grow the globals dict (heap)
    clf = Classifier(m, impl)
    frame = array('i', [0] * m.channels)
    nf = len(clf.feats)
    no = len(clf.out)
    width = 2 + nf + no
    log = array('i', bytes(4 * width * 20))
    w = 0
    seed = 7
    micropython.heap_lock()
    try:
        for t in range(n * 9):
            ph = t // n
            for c in range(m.channels):
                seed = (seed * 1103 + 12345) & 0x7FFFF     # 19-bit LCG: small ints on 32-bit ports
                if ph == 0:     # full-scale square wave, period 2
                    v = span if (t + c) & 1 else 0
                elif ph == 1:   # rail to rail at random
                    v = span if (seed >> 9) & 1 else 0
                elif ph == 2:   # full-scale square wave, period 16 (power in one bin)
                    v = span if (t >> 3) & 1 else 0
                elif ph == 3:   # one full-scale spike per window
                    v = span if t % n == c else 0
                elif ph == 4:   # flat at the bottom rail
                    v = 0
                elif ph == 5:   # flat at the top rail
                    v = span
                elif ph == 6:   # triangle over the full range
                    v = (t % n) * span // (n - 1)
                elif ph == 7:   # half-scale square wave, period 4
                    v = (span >> 1) + ((span >> 1) if (t >> 1) & 1 else -(span >> 1))
                else:           # uniform noise over the full range
                    v = (seed >> 2) % (span + 1)
                frame[c] = m.adc_min + v
            clf.ring.push_frame(frame)
            k = clf.step()
            if k >= 0:
                log[w] = k
                log[w + 1] = clf.confidence
                for i in range(nf):
                    log[w + 2 + i] = clf.feats[i]
                for i in range(no):
                    log[w + 2 + nf + i] = clf.out[i]
                w += width
    finally:
        micropython.heap_unlock()
    for i in range(0, w, width):            # streamed out row by row (a board's heap is small)
        print("ROW", impl, json.dumps(list(log[i:i + width])))


import gc
for impl in sorted(kernels.IMPLS):
    if impl in {impls}:
        gc.collect()
        run(impl)
"""


def _rows(out):
    res = {}
    for ln in out.splitlines():
        if ln.startswith("ROW "):
            _, impl, row = ln.split(" ", 2)
            res.setdefault(impl, []).append(json.loads(row))
    return res


# CPython stand-in for `micropython`: heap_lock/unlock do nothing, anything
# else (viper, native) is missing as on a port without it (ImportError).
_STUB = """import sys
class _NoMicropython:
    heap_lock = heap_unlock = staticmethod(lambda: 0)
    def __getattr__(self, name):
        raise ImportError("no micropython." + name + " on CPython")
sys.modules['micropython'] = _NoMicropython()
"""


def run_cpython(code, extra_path=()):
    env = dict(mpy_env(extra_path))
    env["PYTHONPATH"] = env["MICROPYPATH"].replace(".frozen", "")
    code = _STUB + code
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


_reference = {}


LONG = "lim_td3_16"      # 1024-sample window: a 16 KB ring


@pytest.mark.mcu
@pytest.mark.parametrize("weights", sorted(set(MODELS) - {LONG}))
def test_worst_case_signals_at_the_weight_limits(weights, limit_weights, mcu):
    _worst_case(weights, limit_weights, mcu)


# Not from .py on the boards: after compiling device/ from source the boards'
# heap has no free 16 KB block for the long window's ring (MemoryError even
# with one kernel set per boot); precompiled (as shipped) it runs on both.
@pytest.mark.mcu(targets=mpy.UNIX + mpy.MPY_BOARDS)
def test_worst_case_signals_at_the_weight_limits_long_window(limit_weights, mcu):
    _worst_case(LONG, limit_weights, mcu)


def _worst_case(weights, limit_weights, mcu):
    code = WORST.format(weights=weights, impls=repr(sorted(kernel_impls(mcu))))
    if weights not in _reference:
        _reference[weights] = _rows(run_cpython(code, [limit_weights]))["python"]
    want = _reference[weights]
    got = _rows(run_micropython(code, extra_path=[limit_weights]))
    assert set(got) == kernel_impls(mcu)
    assert len(want) >= 16
    for impl, rows in got.items():
        for i, (g, w) in enumerate(zip(rows, want)):
            assert g == w, (impl, "window %d" % i)
        assert len(rows) == len(want)
    feats = [x for r in want for x in r[2:]]
    assert max(feats) < LIM and min(feats) > -LIM
    if weights.startswith("lim_fd8"):         # the full-scale square waves saturate bin powers
        assert max(r[2] for r in want) == (1 << 30) - 1 or max(max(r[2:2 + 8]) for r in want) == (1 << 30) - 1


# Ring, classifier and app counters started just below their wrap at 2**30,
# heap locked: windows keep coming on time across the wrap.
WRAP = r"""
import micropython
from array import array
from device.trained import weights
from device.model import load_model
from device.dsp.pipeline import Classifier
m = load_model(weights)
clf = Classifier(m)
r = clf.ring
K = (1 << 30) - 3 * m.hop - 5          # frames already written, just below the wrap
r.start_at(K)
frame = array('i', [2048, 2000, 2100])
got = array('i', bytes(4 * 16))


def run():
    g = 0
    micropython.heap_lock()
    try:
        for t in range(8 * m.hop):
            frame[0] = 2048 + (t * 37) % 400
            r.push_frame(frame)
            if clf.step() >= 0:
                got[g] = t
                g += 1
    finally:
        micropython.heap_unlock()
    return g


g = run()
print("WRAP", r.written, r.overruns, list(got[:g]))
"""


@pytest.mark.mcu
def test_ring_counters_across_the_wrap_under_heap_lock():
    out = run_micropython(WRAP)
    line = [x for x in out.splitlines() if x.startswith("WRAP")][0].split(" ", 3)
    n = 8 * 64
    assert int(line[1]) == ((1 << 30) - 3 * 64 - 5 + n) & 0x3FFFFFFF and line[2] == "0"
    # first window after `window` frames, then one every hop
    assert json.loads(line[3]) == list(range(127, n, 64))


# Every window length (not only multiples of the viper unrolling) and both ADC
# widths: the viper (and, on ARM, inline-Thumb) time-domain kernels equal their
# pure-Python definitions, with the heap locked.
KERNELS = r"""
import micropython
from array import array
from device.dsp import features_td as T, features_td_viper as V
try:
    from device.dsp import features_td_asm as A
except (ImportError, SyntaxError, AttributeError):
    A = None

def check(n, span, ch):
    stride = n + 3
    buf = array('H', bytes(2 * (ch * stride + 2)))
    seed = n * 31 + span
    for i in range(len(buf)):
        seed = (seed * 1103 + 12345) & 0x7FFFF
        k = seed % 7
        buf[i] = 0 if k == 0 else span if k == 1 else (seed >> 2) % (span + 1)
    p = array('i', [n, stride, ch, T.var_shift(n, span), 5, 5, span])
    res = []
    for f, g, per in ((T.td3, V.td3, 5), (T.hudgins4, V.hudgins4, 6)):
        a = array('i', bytes(4 * per * ch))
        b = array('i', bytes(4 * per * ch))
        micropython.heap_lock()
        try:
            f(buf, 1, p, a)
            g(buf, 1, p, b)
        finally:
            micropython.heap_unlock()
        res.append(a == b)
        res.append(sum(a) % 1000003)
    if A is not None:
        a = array('i', bytes(4 * 5 * ch))
        b = array('i', bytes(4 * 5 * ch))
        micropython.heap_lock()
        try:
            T.td3(buf, 1, p, a)
            A.td3(buf, 1, p, b)
        finally:
            micropython.heap_unlock()
        res.append(a == b)
    return res

for n in (2, 3, 4, 5, 6, 7, 9, 100, 129, 255, 1024):
    for span in (4095, 65535):
        print(n, span, *check(n, span, 2))
"""


@pytest.mark.mcu
def test_viper_time_domain_kernels_equal_python_for_every_window_length(mcu):
    lines = [x.split() for x in run_micropython(KERNELS).strip().splitlines()]
    asm = "asm" in kernel_impls(mcu)
    assert len(lines) == 22
    for cols in lines:
        assert len(cols) == (7 if asm else 6), cols
        n, span, eq_td3, sum_td3, eq_hud, sum_hud = cols[:6]
        assert eq_td3 == "True" and eq_hud == "True", cols
        if asm:
            assert cols[6] == "True", cols      # inline Thumb td3 == Python td3
    # and the same integers on every target (x86-64 is the reference)
    if mcu != "unix-x64":
        ref = run_micropython(KERNELS, target="unix-x64").strip().splitlines()
        assert [c[:6] for c in lines] == [x.split() for x in ref]


# The inline-Thumb network equals the Python definition integer for integer on
# features from 0 to 2**30 - 1 (clamped inputs, saturated log2), heap locked;
# where asm_thumb is missing the module does not import.
NETWORK = r"""
import micropython
from array import array
from device.dsp import network
from device.trained import weights, weights_fd
from device.model import load_model
try:
    from device.dsp import network_asm as A
except (ImportError, SyntaxError, AttributeError):
    A = None
print("asm", A is not None)
for W in (weights, weights_fd):
    m = load_model(W)
    if A is None:
        break
    nf = m.n_in
    seed = 3
    same = 0
    feats = array('i', bytes(4 * (nf + 6)))
    o1 = array('i', bytes(4 * (2 * m.n_out + 1)))
    o2 = array('i', bytes(4 * (2 * m.n_out + 1)))
    classes = set()
    for rep in range(60):
        for i in range(nf):
            seed = (seed * 1103 + 12345) & 0x7FFFF
            feats[i] = (seed << (rep % 12)) & 0x3FFFFFFF if rep < 50 else (0x3FFFFFFF if (rep + i) % 2 else 0)
        c1 = network.mlp(m, feats, o1)
        micropython.heap_lock()
        try:
            c2 = A.mlp(m, feats, o2)
        finally:
            micropython.heap_unlock()
        classes.add(c1)
        same += c1 == c2 and o1[:m.n_out + 1] == o2[:m.n_out + 1]
    print(m.features, same, len(classes))
"""


@pytest.mark.mcu
def test_asm_network_equals_python(mcu):
    lines = run_micropython(NETWORK).strip().splitlines()
    asm = "asm" in kernel_impls(mcu)
    assert lines[0] == "asm %s" % asm
    if asm:
        td, fd = lines[1].split(), lines[2].split()
        assert td[:2] == ["td3", "60"] and fd[:2] == ["fd8", "60"], lines
        assert int(td[2]) > 1 and int(fd[2]) > 1      # more than one class won: not a constant output
