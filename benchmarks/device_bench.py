"""Benchmark of the per-window path: features and network for every available
kernel implementation, on the shipped default weights.

Run from the repo root: `micropython benchmarks/device_bench.py` (or `python benchmarks/device_bench.py`),
on a board: `mpremote run benchmarks/device_bench.py` (with `device/` copied to the board).
Prints one line per pipeline and implementation, one for the signal-quality
check per implementation (`device.safety.quality`; "quality": {impl: {"quality_us",
"alloc_bytes"}} in the JSON) and one for the plausibility check (`device.safety.plausible`;
"plausible": {impl: {"plausible_us", "alloc_bytes"}}),
then one JSON line:
{"channels": 3, "window": 128, "impls": {"viper": {"features_us": .., "network_us": ..,
 "window_us": .., "alloc_bytes": 0}, "python": {...}},
 "pipelines": {"td3": {"n_in": 9, "impls": {...}}, "fd8": {"n_in": 24, "impls": {...}}}}
("impls" is the default time-domain pipeline, `device/trained/weights.py`; fd8 runs on
`device/trained/weights_fd.py`.)
Times are means over REPS windows in microseconds; alloc_bytes is the heap
growth over those windows (MicroPython only; null on CPython). Also "app":
{"step_us": .., "step_python_us": ..} (one `App.step()` that processes a
window: classify + smooth + control + servo/tactile drivers on `BenchHAL`, with
the default and the pure-Python kernels) and "link": {"state_encode_us",
"state_decode_us", "samples_encode_us", "samples_decode_us"} (one T_STATE frame,
one T_SAMPLES frame of 32 x 3 ENC_12 samples). On the mcu-emu boards 1 us is
1000 executed instructions (benchmarks/mcu_bench.py).
"""

import sys

if "." not in sys.path:
    sys.path.append(".")

import gc
import json
from array import array

from device.dsp import kernels
from device.trained import weights, weights_fd
from device.model import load_model
from device.dsp.pipeline import Classifier, step_python
from device.safety import quality as _quality
from device import hand_config

from bench_hal import BenchHAL, ticks_diff, ticks_us  # noqa: F401 (BenchHAL: mcu_bench, mcu_app_profile)

REPS = 200 if sys.platform in ("linux", "darwin", "win32") else 20


class _Noise:
    """Deterministic noise frames (LCG, small ints on 32-bit ports) spanning the
    ADC range, with an amplitude that changes every 512 frames."""

    def __init__(self, ring):
        self.ring = ring
        self.frame = array("i", [0] * ring.channels)
        self.seed = 12345
        self.t = 0

    def push(self, frames):
        ring = self.ring
        frame = self.frame
        span = ring.span
        for _ in range(frames):
            for c in range(ring.channels):
                self.seed = (self.seed * 1103 + 12345) & 0x7FFFF
                frame[c] = ring.adc_min + (self.seed * (span + 1) >> 19) // (1 + (self.t >> 9) % 4)
            ring.push_frame(frame)
            self.t += 1


def _mem():
    try:
        return gc.mem_alloc()
    except AttributeError:
        return None


def bench(impl, model, reps=REPS):
    gc.collect()
    clf = Classifier(model, impl)
    noise = _Noise(clf.ring)
    noise.push(model.window)
    feat, mlp = kernels.get(impl, model.features), kernels.get(impl, "mlp")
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
    m1 = _mem()
    alloc = None if m0 is None else m1 - m0
    tw = 0
    # the pure-Python kernels run in the pure-Python step (CircuitPython's path),
    # the others in `Classifier.step` (its viper twin where the port has viper)
    step = step_python if impl == "python" else Classifier.step
    for _ in range(reps):           # one window per step; frames pushed outside the timing
        m0 = _mem()
        t = ticks_us()
        if step(clf) < 0:
            raise RuntimeError("no window ready")
        tw += ticks_diff(ticks_us(), t)
        if m0 is not None:
            alloc += _mem() - m0
        noise.push(model.hop)
    return {
        "features_us": round(ticks_diff(t1, t0) / reps, 2),
        "network_us": round(ticks_diff(t2, t1) / reps, 2),
        "window_us": round(tw / reps, 2),
        "alloc_bytes": alloc,
    }


def fitted_control(m):
    """`m` with the control a `trainer fit` module carries where the shipped
    one has none: a proportional-speed block (rest 20 counts, every movement
    200 counts, Q4) and an evidence onset (2 windows of full confidence), so
    App.step pays for them."""
    if m.speed is None:
        m.speed = (16 * 20, tuple(16 * 20 if c == 0 else 16 * 200 for c in range(len(m.class_names))))
    if not m.onset_q14:
        m.onset_q14 = 2 * 16384
    return m


def bench_app(impl, reps=REPS):
    """Mean us of one App.step() that processes a window (frames pushed outside),
    with a fit's proportional speed and evidence onset (`fitted_control`)."""
    from device.app import App
    hal = BenchHAL()
    gc.collect()
    app = App(hal, classifier=Classifier(fitted_control(load_model(weights)), impl))
    app.start(app.cfg.SAFE_POSTURE_DD)      # as from a record: the servos live
    hal.feed(app.model.window - app.model.hop)
    tot = 0
    for _ in range(reps):
        hal.feed(app.model.hop)
        t0 = ticks_us()
        if not app.step():
            raise RuntimeError("no window processed")
        tot += ticks_diff(ticks_us(), t0)
    return round(tot / reps, 2)


def bench_link(reps=REPS):
    """Mean us to encode / decode one T_STATE frame and one T_SAMPLES frame
    (32 samples x 3 channels, ENC_12)."""
    from device.link import frames as P
    from device.link import payloads as S
    gc.collect()
    enc = P.Encoder()
    dec = P.Decoder()
    angles = array("i", [900, 450, 900])
    duty = array("i", [0, 20000, 0])
    forces = array("i", [0, 300, 0])
    res = {}
    for kind in ("state", "samples"):
        te = 0
        td = 0
        for k in range(reps):
            t0 = ticks_us()
            off = P.HEADER
            if kind == "state":
                length = S.put_state(enc.buf, off, k, 2, 2, 16000, 0, angles, duty, forces, 0)
                n = enc.finish(P.T_STATE, length)
            else:
                length = S.put_samples_header(enc.buf, off, k * 32, 3, 32, S.ENC_12)
                for j in range(96):
                    S.put_value(enc.buf, off + P.SAMPLE_HEADER, j, (j * 37 + k) & 4095, S.ENC_12)
                n = enc.finish(P.T_SAMPLES, length)
            t1 = ticks_us()
            dec.feed(enc.buf, 0, n)
            t = dec.poll()
            if kind == "samples":
                d = dec.pos + P.SAMPLE_HEADER
                for j in range(96):
                    S.get_value(dec.buf, d, j, S.ENC_12)
            t2 = ticks_us()
            if t != (P.T_STATE if kind == "state" else P.T_SAMPLES):
                raise RuntimeError("link frame not decoded (%r)" % t)
            te += ticks_diff(t1, t0)
            td += ticks_diff(t2, t1)
        res[kind + "_encode_us"] = round(te / reps, 2)
        res[kind + "_decode_us"] = round(td / reps, 2)
    return res


def bench_quality(model, impl, reps=REPS):
    """Per-window cost of the signal-quality check (device.safety.quality, `impl`
    measure kernel) on the bench noise, one hop pushed between windows outside
    the timing (the ring keeps its default size: a board's heap is small):
    us per window, heap growth (bytes)."""
    gc.collect()
    clf = Classifier(model)
    ring = clf.ring
    noise = _Noise(ring)
    noise.push(model.window)
    q = _quality.Quality(model, hand_config, _quality.measure_impls()[impl])
    buf, clipped = ring.buf, clf.clipped
    gc.collect()
    tot = 0
    alloc = 0
    for _ in range(reps):
        s = ring.next_window()
        if s < 0:
            raise RuntimeError("no window ready")
        m0 = _mem()
        t0 = ticks_us()
        q.check(buf, s, clipped)
        tot += ticks_diff(ticks_us(), t0)
        if m0 is not None:
            alloc += _mem() - m0
        noise.push(model.hop)
    return {"quality_us": round(tot / reps, 2),
            "alloc_bytes": None if _mem() is None else alloc}


def bench_plausible(model, impl, reps=REPS):
    """Per-window cost of the plausibility check (device.safety.plausible, `impl`
    scan kernel) on the bench noise, after the window was classified and
    its quality figures measured (outside the timing), judged as a movement
    (class 1: every rule runs): us per window, heap growth (bytes)."""
    from device.safety import plausible as _pl
    from device.safety.plausible_ref import scan_impls
    gc.collect()
    clf = Classifier(model)
    ring = clf.ring
    noise = _Noise(ring)
    noise.push(model.window)
    q = _quality.Quality(model, hand_config)
    pl = _pl.Plausible(model, scan_impls()[impl])
    gc.collect()
    tot = 0
    alloc = 0
    for _ in range(reps):
        if clf.step() < 0:
            raise RuntimeError("no window ready")
        q.check(ring.buf, clf.base, clf.clipped)
        m0 = _mem()
        t0 = ticks_us()
        pl.check(clf, q.stats, 1)
        tot += ticks_diff(ticks_us(), t0)
        if m0 is not None:
            alloc += _mem() - m0
        noise.push(model.hop)
    return {"plausible_us": round(tot / reps, 2),
            "alloc_bytes": None if _mem() is None else alloc}


def _forget(name):
    """Drop the weights module `name` (device.trained) once its Model is built."""
    import device.trained
    sys.modules.pop("device.trained." + name, None)
    if hasattr(device.trained, name):
        delattr(device.trained, name)
    globals().pop(name, None)
    gc.collect()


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
    _forget("weights_fd")               # room for the App and checks below on a 143 KB board
    model = load_model(weights)
    app = {"step_us": bench_app(kernels.DEFAULT), "step_python_us": bench_app("python")}
    print("app   step %8.2f us (%s kernels), %8.2f us (python)" % (app["step_us"], kernels.DEFAULT, app["step_python_us"]))
    link = bench_link()
    print("link  " + "  ".join("%s %.2f us" % (k, link[k]) for k in sorted(link)))
    qb = {}
    for impl in sorted(_quality.measure_impls()):
        qb[impl] = r = bench_quality(model, impl)
        print("quality %-6s check (device.safety.quality, %d ch) %8.2f us  alloc %s bytes"
              % (impl, model.channels, r["quality_us"], r["alloc_bytes"]))
    pb = {}
    from device.safety.plausible_ref import scan_impls
    for impl in sorted(scan_impls()):
        pb[impl] = r = bench_plausible(model, impl)
        print("plausible %-6s check (device.safety.plausible, %d ch) %8.2f us  alloc %s bytes"
              % (impl, model.channels, r["plausible_us"], r["alloc_bytes"]))
    print(json.dumps({"channels": model.channels, "quality": qb, "plausible": pb, "window": model.window,
                      "features": model.features, "platform": sys.platform,
                      "implementation": sys.implementation.name,
                      "impls": pipelines[model.features]["impls"], "pipelines": pipelines,
                      "app": app, "link": link}))


if __name__ == "__main__":
    main()
