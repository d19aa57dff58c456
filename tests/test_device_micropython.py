"""The device modules under the real MicroPython interpreter: same integers as
CPython, no heap allocation per window, clear errors on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from device import config
from mpy import ROOT, kernel_impls, micropython_exe, mpy_env, run_micropython
from trainer import export as E
from trainer import features as F

# Drives the classifier over deterministic signals: LCG noise at rising
# amplitudes, full-scale square waves, rail-to-rail noise. Prints one JSON line.
SCRIPT = r"""
import gc, json
from array import array
from device.dsp import kernels
from device.model import load_model
from device.dsp.pipeline import Classifier
import {weights} as W

m = load_model(W)
span = m.adc_max - m.adc_min


def run(impl):      # rows streamed out one by one: a board's (and the i386 port's) heap is small
    clf = Classifier(m, impl)
    frame = array('i', [0] * m.channels)
    seed = 12345
    for t in range(m.window * 24):
        phase = t // (m.window * 4)
        for c in range(m.channels):
            seed = (seed * 1103 + 12345) & 0x7FFFF      # 19-bit LCG: small ints on 32-bit ports
            if phase == 4:      # full-scale square wave, period 2 samples
                v = span if (t + c) % 2 else 0
            elif phase == 5:    # rail-to-rail random
                v = span if (seed >> 9) & 1 else 0
            else:
                amp = (span >> (6 - phase)) >> (c + 1)
                v = span // 2 + (seed >> 2) % (2 * amp + 1) - amp
            frame[c] = m.adc_min + v
        clf.ring.push_frame(frame)
        k = clf.step()
        if k >= 0:
            print("ROW", impl, json.dumps([k, clf.confidence] + list(clf.feats) + list(clf.out)))


for impl in sorted(kernels.IMPLS):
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


def run_cpython(code, extra_path=()):
    env = dict(mpy_env(extra_path))
    env["PYTHONPATH"] = env["MICROPYPATH"].replace(".frozen", "")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.fixture(scope="module")
def hudgins_weights(tmp_path_factory):
    d = tmp_path_factory.mktemp("w")
    rng = np.random.default_rng(11)
    meta = dict(n_channels=3, fs=2000, window=128, hop=64, adc_min=0, adc_max=4095,
                feature_set="hudgins4", feature_params=F.default_params("hudgins4", 0, 4095, 128),
                transform="log2", class_names=config.CLASS_NAMES)
    qm = E.quantize(rng.normal(0, 1, (10, 12)), rng.normal(0, 1, 10), rng.normal(0, 2, (5, 10)),
                    rng.normal(0, 1, 5), rng.uniform(1000, 4000, 12), rng.uniform(200, 600, 12), meta)
    E.write_weights_module(d / "hudgins_w.py", qm)
    # and a 16-bit signed, 4-channel, 100-sample td3 model (the shapes of real recordings)
    meta16 = dict(meta, n_channels=4, window=100, hop=50, adc_min=-32768, adc_max=32767,
                  feature_set="td3", feature_params=F.default_params("td3", -32768, 32767, 100))
    qm16 = E.quantize(rng.normal(0, 1, (10, 12)), rng.normal(0, 1, 10), rng.normal(0, 2, (5, 10)),
                      rng.normal(0, 1, 5), rng.uniform(1000, 4000, 12), rng.uniform(200, 600, 12), meta16)
    E.write_weights_module(d / "wide_w.py", qm16)
    return d


@pytest.mark.mcu
@pytest.mark.parametrize("weights", ["device.trained.weights", "device.trained.weights_fd", "hudgins_w", "wide_w"])
def test_micropython_and_cpython_give_identical_integers(weights, hudgins_weights):
    code = SCRIPT.format(weights=weights)
    mp = _rows(run_micropython(code, extra_path=[hudgins_weights]))
    cp = _rows(run_cpython(code, extra_path=[hudgins_weights]))
    assert "viper" in mp, "the unix port has the native emitter: the fast path must load"
    assert set(cp) == {"python"}
    assert len(cp["python"]) >= 20
    for impl, rows in mp.items():
        assert rows == cp["python"], impl
    # the saturated phases really were classified (not skipped)
    assert len({tuple(r[2:5]) for r in cp["python"]}) > 10


HEAP_SCRIPT = r"""
import gc, micropython, sys
from array import array
from device.model import load_model
import device.trained
from device.trained import weights, weights_fd
# the Models only: a 143 KB board compiling every kernel family after both weights
# modules has no room to keep them (a board drops its weights module after loading)
MODELS = (load_model(weights), load_model(weights_fd))
for n in ("weights", "weights_fd"):
    sys.modules.pop("device.trained." + n, None)
    delattr(device.trained, n)
del weights, weights_fd
gc.collect()
from device.dsp import kernels
from device.dsp.pipeline import Classifier


def run(m, impl):
    clf = Classifier(m, impl)
    frame = array('i', [0] * m.channels)
    seed = 1
    done = 0
    micropython.heap_lock()
    try:
        while done < 40:
            for c in range(m.channels):
                seed = (seed * 1103 + 12345) & 0x7FFFF     # 19-bit LCG: small ints on 32-bit ports
                frame[c] = (seed >> 2) % 4096
            clf.ring.push_frame(frame)
            if clf.step() >= 0:
                done += 1
    finally:
        micropython.heap_unlock()
    print(m.features, impl, done, clf.windows, clf.confidence > 0)


for m in MODELS:
    for impl in sorted(kernels.IMPLS):
        run(m, impl)
"""


@pytest.mark.mcu
def test_no_heap_allocation_per_window(mcu):
    out = run_micropython(HEAP_SCRIPT).strip().splitlines()
    # every pipeline and kernel ran 40 windows with the heap locked
    assert out == ["%s %s 40 40 True" % (f, i) for f in ("td3", "fd8") for i in sorted(kernel_impls(mcu))]


@pytest.mark.mcu
def test_bad_frames_raise_clear_errors_under_micropython():
    out = run_micropython(r"""
from device.ringbuf import RingBuffer
r = RingBuffer(3, 128, 64, 0, 4095)
for frame in ((1, 2, 4096), (1, 2), (-1, 0, 0)):
    try:
        r.push_frame(frame)
        print("accepted", frame)
    except ValueError as e:
        print("ValueError:", e)
""")
    lines = out.strip().splitlines()
    assert lines[0] == "ValueError: channel 2: ADC count 4096 outside 0..4095"
    assert lines[1] == "ValueError: frame has 2 counts for 3 channels"
    assert lines[2] == "ValueError: channel 0: ADC count -1 outside 0..4095"


@pytest.mark.mcu
def test_weights_for_another_feature_set_refused_under_micropython(hudgins_weights):
    out = run_micropython(r"""
from device.model import load_model, WeightsError
import hudgins_w
try:
    load_model(hudgins_w, expect={"FEATURES": "td3"})
except WeightsError as e:
    print(e)
""", extra_path=[hudgins_weights])
    assert "trained for FEATURES='hudgins4' but this device runs FEATURES='td3'" in out


def test_bench_prints_json_with_zero_allocation():
    proc = subprocess.run([micropython_exe(), "benchmarks/device_bench.py"], capture_output=True, text=True,
                          cwd=ROOT, env=mpy_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["channels"] == 3 and res["window"] == 128
    assert set(res["impls"]) == {"viper", "python"}
    assert set(res["pipelines"]) == {"td3", "fd8"}
    for name, pipe in res["pipelines"].items():
        for impl, r in pipe["impls"].items():
            assert r["alloc_bytes"] == 0, (name, impl)
            assert r["window_us"] > 0 and r["features_us"] > 0 and r["network_us"] > 0
