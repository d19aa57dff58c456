"""Benchmark of the per-window path: features and network for every available
kernel implementation, on the shipped default weights.

Run from the repo root: `micropython device/bench.py` (or `python device/bench.py`),
on a board: `mpremote run device/bench.py` (with `device/` copied to the board).
Prints one line per pipeline and implementation, one for the signal-quality
check per implementation (`device.quality`; "quality": {impl: {"quality_us",
"alloc_bytes"}} in the JSON),
then one JSON line:
{"channels": 3, "window": 128, "impls": {"viper": {"features_us": .., "network_us": ..,
 "window_us": .., "alloc_bytes": 0}, "python": {...}},
 "pipelines": {"td3": {"n_in": 9, "impls": {...}}, "fd8": {"n_in": 24, "impls": {...}}}}
("impls" is the default time-domain pipeline, `device/weights.py`; fd8 runs on
`device/weights_fd.py`.)
Times are means over REPS windows in microseconds; alloc_bytes is the heap
growth over those windows (MicroPython only; null on CPython).
"""

import sys

if "." not in sys.path:
    sys.path.append(".")

import gc
import json
from array import array

from device import kernels, weights, weights_fd
from device.model import load_model
from device.pipeline import Classifier
from device import quality as _quality
from device import hand_config

try:
    from time import ticks_diff, ticks_us
except ImportError:     # CPython
    from time import perf_counter_ns

    def ticks_us():
        return perf_counter_ns() // 1000

    def ticks_diff(a, b):
        return a - b

REPS = 200 if sys.platform in ("linux", "darwin", "win32") else 20


def _fill(clf, frames):
    """Push `frames` frames of deterministic noise (LCG) spanning the ADC range."""
    ring = clf.ring
    frame = array("i", [0] * ring.channels)
    seed = 12345
    span = ring.span
    for t in range(frames):
        for c in range(ring.channels):
            seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
            frame[c] = ring.adc_min + (seed >> 8) % (span + 1) // (1 + (t >> 9) % 4)
        ring.push_frame(frame)


def _mem():
    try:
        return gc.mem_alloc()
    except AttributeError:
        return None


def bench(impl, model, reps=REPS):
    clf = Classifier(model, impl, capacity=model.window + reps * model.hop)
    _fill(clf, model.window + (reps - 1) * model.hop)
    k = kernels.IMPLS[impl]
    feat, mlp = k[model.features], k["mlp"]
    buf, p, feats, out = clf.ring.buf, clf.params, clf.feats, clf.out
    gc.collect()
    m0 = _mem()
    t0 = ticks_us()
    for _ in range(reps):
        feat(buf, 0, p, feats)
    t1 = ticks_us()
    for _ in range(reps):
        mlp(model, feats, out)
    t2 = ticks_us()
    n = 0
    while clf.step() >= 0:
        n += 1
    t3 = ticks_us()
    m1 = _mem()
    if n != reps:
        raise RuntimeError("expected %d windows, classified %d" % (reps, n))
    return {
        "features_us": round(ticks_diff(t1, t0) / reps, 2),
        "network_us": round(ticks_diff(t2, t1) / reps, 2),
        "window_us": round(ticks_diff(t3, t2) / reps, 2),
        "alloc_bytes": None if m0 is None else m1 - m0,
    }


def bench_quality(model, impl, reps=REPS):
    """Per-window cost of the signal-quality check (device.quality, `impl`
    measure kernel) on the same noise: us per window, heap growth (bytes)."""
    clf = Classifier(model, capacity=model.window + reps * model.hop)
    _fill(clf, model.window + (reps - 1) * model.hop)
    q = _quality.Quality(model, hand_config, _quality.IMPLS[impl])
    buf, clipped = clf.ring.buf, clf.clipped
    hop = model.hop
    gc.collect()
    m0 = _mem()
    t0 = ticks_us()
    for i in range(reps):
        q.check(buf, i * hop, clipped)
    t1 = ticks_us()
    m1 = _mem()
    return {"quality_us": round(ticks_diff(t1, t0) / reps, 2),
            "alloc_bytes": None if m0 is None else m1 - m0}


def main():
    pipelines = {}
    for mod in (weights, weights_fd):
        model = load_model(mod)
        res = {}
        for impl in kernels.IMPLS:
            res[impl] = r = bench(impl, model)
            print("%-5s %-6s features %8.2f us  network %8.2f us  window %8.2f us  alloc %s bytes"
                  % (model.features, impl, r["features_us"], r["network_us"], r["window_us"],
                     r["alloc_bytes"]))
        pipelines[model.features] = {"n_in": model.n_in, "impls": res}
    model = load_model(weights)
    qb = {}
    for impl in _quality.IMPLS:
        qb[impl] = r = bench_quality(model, impl)
        print("quality %-6s check (device.quality, %d ch) %8.2f us  alloc %s bytes"
              % (impl, model.channels, r["quality_us"], r["alloc_bytes"]))
    print(json.dumps({"channels": model.channels, "quality": qb, "window": model.window,
                      "features": model.features, "platform": sys.platform,
                      "implementation": sys.implementation.name,
                      "impls": pipelines[model.features]["impls"], "pipelines": pipelines}))


main()
