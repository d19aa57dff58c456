"""A saturated, lifted or disconnected electrode puts the hand in hold: motion
stops where it is, motors off, and only a clean signal plus rest releases it.
Kernel clip counts under CPython and MicroPython; the app on a fake HAL; the
whole loop in hal_sim with an electrode that saturates mid-grasp."""

import json
import math
from array import array
import sys
from pathlib import Path

import pytest

STANDINS = Path(__file__).resolve().parent / "standins"

from device import hand_config as hc  # noqa: E402
from device.app import FAULT_SIGNAL, App  # noqa: E402
from handfakes import FakeHAL, ScriptedClassifier  # noqa: E402
import mpy  # noqa: E402
from mpy import kernel_impls, run_micropython  # noqa: E402

REST, OPEN, GRASP = 0, 1, 2

CLIP_SCRIPT = r"""
import gc, json, sys
from array import array
import device
from device.dsp import kernels
from device.model import load_model
from device.dsp.pipeline import Classifier


def load(name):
    # the Model only: the weights module is dropped (a 143 KB board compiling every
    # kernel family after both modules has no room to keep them)
    __import__("device.trained." + name)
    pkg = sys.modules["device.trained"]
    m = load_model(getattr(pkg, name))
    sys.modules.pop("device.trained." + name, None)
    delattr(pkg, name)
    return m


MODELS = [load("weights"), load("weights_fd")]
gc.collect()


def run(m, impl):
    clf = Classifier(m, impl)
    f = array('i', [0] * 3)
    got = []
    for t in range(128 * 3):
        # channel 0 at the top rail for 20 of every 128 samples, channel 2 at the bottom for 5
        f[0] = 4095 if t % 128 < 20 else 2048 + (t % 7) * 30
        f[1] = 1000 + (t * 37) % 500
        f[2] = 0 if t % 128 < 5 else 2100
        clf.ring.push_frame(f)
        if clf.step() >= 0:
            got.append(list(clf.clipped))
    return got

print(json.dumps({"%s/%s" % (m.features, i): run(m, i) for m in MODELS
                  for i in sorted(kernels.IMPLS)}))
"""


def _clip_counts(out):
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.mcu
def test_kernels_count_clipped_samples_identically_everywhere(mcu):
    import subprocess
    from mpy import ROOT, kernel_impls, mpy_env
    mp = _clip_counts(run_micropython(CLIP_SCRIPT))
    env = dict(mpy_env())
    env["PYTHONPATH"] = str(ROOT)
    cp = _clip_counts(subprocess.run([sys.executable, "-c", CLIP_SCRIPT], capture_output=True,
                                     text=True, cwd=ROOT, env=env, check=True).stdout)
    assert set(mp) == {"%s/%s" % (f, i) for f in ("td3", "fd8") for i in kernel_impls(mcu)}
    # windows start every 64 samples: the first covers samples 0..127 (20 at the rail on
    # channel 0, 5 on channel 2), the next 64..191 (20 and 5 again from 128..)
    for key, rows in list(mp.items()) + [("cpython " + k, v) for k, v in cp.items()]:
        assert rows[0] == [20, 0, 5], key
        assert all(r == [20, 0, 5] for r in rows), key


def make(script, clip_at=None):
    hal = FakeHAL()
    clf = ScriptedClassifier(bytes(script), 16000)
    app = App(hal, classifier=clf)
    app.start()
    return app, hal, clf


def run_windows(app, n):
    end = app.windows + n
    while app.windows < end:
        app.step()


@pytest.mark.parametrize("kind", ["saturated", "flat"])
def test_bad_electrode_mid_grasp_holds_the_hand_where_it_is(kind):
    app, hal, clf = make([REST] * 3 + [GRASP] * 200)
    run_windows(app, 10)                              # closing
    assert not app.hold and app.action != hc.ACTION_STOP
    if kind == "saturated":
        clf.clipped[1] = (app.model.window * hc.CLIP_MAX_PCT + 99) // 100
        run_windows(app, 1)
    else:
        hal.amp = 0                                   # every channel flat at mid-scale
        run_windows(app, 3)
    assert app.hold and app.hold_reason == FAULT_SIGNAL
    assert app.bad_channel == (1 if kind == "saturated" else 0)
    frozen = list(app.angles)
    pulses = list(hal.pulse)
    run_windows(app, 30)                              # grasp still decided: no motion
    assert list(app.angles) == frozen and list(hal.pulse) == pulses
    assert app.hold


def test_tactile_feedback_keeps_running_in_a_signal_hold_with_an_object_gripped():
    app, hal, clf = make([REST] * 3 + [GRASP] * 400)
    hal.contact_dd[:] = array("i", [300, 300, 300])     # an object in the fingers
    run_windows(app, 150)
    assert max(hal.duty) > 0 and not app.hold        # gripping: vibration on
    clf.clipped[0] = app.model.window                # electrode saturates
    run_windows(app, 1)
    assert app.hold and app.hold_reason == FAULT_SIGNAL
    run_windows(app, 10)
    assert max(hal.duty) > 0                         # FSR feedback still running
    app.fault()                                      # any other fault cuts it
    run_windows(app, 1)
    assert list(hal.duty) == [0, 0, 0]


@pytest.mark.parametrize("other", ["stall", "overrun", "link"])
def test_a_non_signal_fault_during_a_signal_hold_turns_the_motors_off(other):
    """The issue-10 paths (deadline trip, window loss, link fault) take over a
    signal hold, whose coin motors were still running for the gripped object."""
    from device.app import FAULT_OVERRUN, FAULT_STALL
    from device.link.board_loop import FAULT_LINK
    app, hal, clf = make([REST] * 3 + [GRASP] * 400)
    hal.contact_dd[:] = array("i", [300, 300, 300])
    run_windows(app, 150)
    clf.clipped[0] = app.model.window
    run_windows(app, 3)
    assert app.hold_reason == FAULT_SIGNAL and max(hal.duty) > 0
    if other == "stall":
        app.guard.tick(app.guard.limit)                 # the loop stalled: IRQ cuts the motors
        want = FAULT_STALL
    elif other == "overrun":
        app.clf.ring.lost += 4                          # 4 windows lost at once
        want = FAULT_OVERRUN
    else:
        app.fault(FAULT_LINK)
        want = FAULT_LINK
    run_windows(app, 5)
    assert app.hold and app.hold_reason == want and list(hal.duty) == [0, 0, 0]


def test_hold_is_left_only_with_a_clean_signal_and_rest():
    app, hal, clf = make([REST] * 3 + [GRASP] * 10 + [REST] * 400)
    run_windows(app, 8)
    clf.clipped[0] = app.model.window            # electrode off: stuck at a rail
    run_windows(app, 1)
    assert app.hold
    run_windows(app, 3 * hc.HOLD_EXIT_REST_WINDOWS)    # rest decided, but still clipped
    assert app.hold
    clf.clipped[0] = 0                             # electrode back on
    run_windows(app, hc.HOLD_EXIT_REST_WINDOWS - 1)
    assert app.hold
    run_windows(app, 2)
    assert not app.hold


def test_just_below_the_thresholds_is_not_a_fault():
    app, hal, clf = make([REST] * 3 + [GRASP] * 50)
    clf.clipped[0] = (app.model.window * hc.CLIP_MAX_PCT + 99) // 100 - 1
    hal.amp = 1                                       # +/-1 count: above the flat rule
    hal.lowpass = False                               # (raw: low-passed, +/-1 would be flatter)
    run_windows(app, 30)
    assert not app.hold and app.faults == 0


def test_saturating_electrode_in_the_simulator_stops_the_grasp():
    """hal_sim end to end, the real pipeline and weights: the flexor electrode
    saturates at the top rail 0.6 s into a grasp; the fingers stop there."""
    from hal_sim.hal import SimHAL
    from hal_sim.scenario import Scenario
    from hal_sim.world import World

    class Lifted(World):
        t_fault_us = None

        def advance(self, n):
            x = super().advance(n)
            if self.t_fault_us is not None and self.t_us >= self.t_fault_us:
                x = x.copy()
                x[:, 0] = 4095
            return x

    world = Lifted(seed=3, scenario=Scenario.parse("rest:1.0,grasp:4.0"), subject="easy")
    world.t_fault_us = 1_600_000
    hal = SimHAL(world)
    app = App(hal)
    app.start()
    angles, holds = [], []
    while world.t_us < 5_000_000:
        if app.step():
            angles.append((world.t_us, app.angles[1], float(world.angles[1])))
            holds.append((world.t_us, app.hold, list(app.duty)))
    before = [a for t, a, _ in angles if t < world.t_fault_us]
    after = [a for t, a, _ in angles if t > world.t_fault_us + 100_000]
    horn = [h for t, _, h in angles if t > world.t_fault_us + 300_000]   # after the servo settles
    assert before[-1] > before[0]                          # the grasp was closing
    assert all(h for t, h, _ in holds if t > world.t_fault_us + 100_000)
    assert len(set(after)) == 1                            # stopped where it was
    assert app.bad_channel == 0 and app.hold_reason == FAULT_SIGNAL
    # the simulated finger servo itself stays put too
    assert max(horn) - min(horn) < 0.5


# Mains as integer tables made here in double precision (a board's float is
# single precision: sin() there would give different test signals, not a
# different check). 50 Hz repeats every 40 samples at 2000 Hz, 60 Hz every 100.
_SIN = {hz: [int(1000 * math.sin(2 * math.pi * hz * t / 2000)) for t in range(n)]
        for hz, n in ((50, 40), (60, 100))}

QUALITY_SCRIPT = r"""
import json
from array import array
from device import hand_config
from device.trained import weights
from device.model import load_model
from device.safety import quality as Q
from device.ringbuf import RingBuffer

m = load_model(weights)
assert m.fs == 2000
SIN50 = @SIN50@
SIN60 = @SIN60@
FAULTS = ("none", "liftoff", "flat", "mains50", "mains60", "offset", "dropout", "rail", "ramp")

def run(kind, heap_check, impl):
    ring = RingBuffer(m.channels, m.window, m.hop, m.adc_min, m.adc_max)
    q = Q.Quality(m, hand_config, Q.measure_impls()[impl])
    clipped = array("i", [0] * m.channels)
    f = array("i", [0] * m.channels)
    seed = 7
    for t in range(64 * 40):
        for c in range(m.channels):
            seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
            v = 2048 + ((seed >> 8) % 61) - 30             # EMG-like noise, +/-30 counts
            if c == 1 and t >= 64 * 20:
                n = (seed >> 4) % 3 - 1
                if kind == "liftoff": v = 2048 + n
                elif kind == "flat": v = 2048
                elif kind == "mains50": v = 2048 + SIN50[t % 40] + n
                elif kind == "mains60": v = 2048 + SIN60[t % 100] + n
                elif kind == "offset": v += 1500
                elif kind == "dropout" and (t // 200) % 2 == 0: v = 2048 + n
                elif kind == "rail": v = 4095
                elif kind == "ramp": v += min(4 * (t - 64 * 20), 1900)  # 8000 counts/s, below the rail
            f[c] = v
        ring.push_frame(f)
        s = ring.next_window()
        if s >= 0:
            for c in range(m.channels):
                r = 0
                for i in range(s + c * ring.stride, s + c * ring.stride + m.window):
                    if ring.buf[i] == 0 or ring.buf[i] == ring.span:
                        r += 1
                clipped[c] = r
            if heap_check:
                import micropython
                micropython.heap_lock()
                bad = q.check(ring.buf, s, clipped)
                micropython.heap_unlock()
            else:
                bad = q.check(ring.buf, s, clipped)
            print("Q", json.dumps([impl, kind, bad, q.reason, list(q.stats)]))   # streamed out

import sys
heap = sys.implementation.name == "micropython"
for impl in sorted(Q.measure_impls()):
    for k in FAULTS:
        run(k, heap, impl)
""".replace("@SIN50@", repr(_SIN[50])).replace("@SIN60@", repr(_SIN[60]))


def _quality_runs(out):
    res = {}
    for ln in out.splitlines():
        if ln.startswith("Q "):
            impl, kind, bad, reason, stats = json.loads(ln[2:])
            got, st = res.setdefault(impl, {}).setdefault(kind, ([], []))
            got.append([bad, reason])
            st.append(stats)
    return res


@pytest.mark.mcu
def test_quality_decisions_are_identical_under_cpython_and_micropython_and_catch_each_fault():
    """Shipped weights' limits; channel 1 goes bad at sample 1280 (the 20th hop):
    the first window whose newest hop holds it is window 19 (0-based), so the
    check must fire at window 19 or 20 (mains: by 21). MicroPython runs `check` under heap_lock."""
    import subprocess
    from mpy import ROOT, mpy_env
    from device.safety import quality as dq
    mp = _quality_runs(run_micropython(QUALITY_SCRIPT))
    env = dict(mpy_env())
    env["PYTHONPATH"] = str(ROOT)
    cp = _quality_runs(subprocess.run([sys.executable, "-c", QUALITY_SCRIPT], capture_output=True,
                                      text=True, cwd=ROOT, env=env, check=True).stdout)
    arm = "asm" in kernel_impls(mpy._current)          # inline-Thumb figures on the ARM boards
    assert sorted(mp) == ["asm", "python", "viper"][0 if arm else 1:] and sorted(cp) == ["python"]
    assert all(mp[impl] == cp["python"] for impl in mp)   # every figure, every window
    # the ramp exercises both slopes (hop and whole window) on channel 1, identically everywhere
    ramp = cp["python"]["ramp"][1]
    assert max(w[dq.NSTAT + dq.S_WTREND] for w in ramp) > 100
    assert max(w[dq.NSTAT + dq.S_TREND] for w in ramp) > 100
    cp = {k: v[0] for k, v in cp["python"].items()}
    assert all(b == -1 for b, _ in cp["none"])                  # clean signal: never a fault
    want = {"liftoff": (dq.REASON_CONTACT, dq.REASON_DROPOUT), "flat": (dq.REASON_CONTACT, dq.REASON_DROPOUT),
            "mains50": (dq.REASON_MAINS, dq.REASON_STEP),
            "mains60": (dq.REASON_MAINS, dq.REASON_STEP),
            "offset": (dq.REASON_STEP, dq.REASON_DRIFT),
            "dropout": (dq.REASON_CONTACT, dq.REASON_DROPOUT), "rail": (dq.REASON_RAIL,),
            "ramp": (dq.REASON_STEP, dq.REASON_DRIFT)}
    for kind, rows in cp.items():
        if kind == "none":
            continue
        assert all(b == -1 for b, _ in rows[:19]), kind         # nothing before the fault
        first = next(i for i, (b, _) in enumerate(rows) if b >= 0)
        # mains needs two windows of a steady phasor: up to one more window (see README)
        assert first in ((19, 20, 21) if kind.startswith("mains") else (19, 20)), (kind, first)
        assert rows[first][0] == 1 and rows[first][1] in want[kind], (kind, rows[first])


def test_weights_quality_fields_are_validated():
    from device import model as dmodel
    import device.trained.weights as W

    class Mod:
        pass
    m = Mod()
    for k in dir(W):
        if k.isupper():
            setattr(m, k, getattr(W, k))
    m.__name__ = "edited"
    assert dmodel.load_model(m).quality is not None
    m.QUALITY_RUN_MAX = (999,) + W.QUALITY_RUN_MAX[1:]
    with pytest.raises(dmodel.WeightsError, match="QUALITY_CHECKSUM"):
        dmodel.load_model(m)
    m.QUALITY_CHECKSUM = dmodel.checksum_of(lambda n: getattr(m, n),
                                            dmodel.quality_fields(hasattr(m, "QUALITY_RUN_REF")))
    with pytest.raises(dmodel.WeightsError, match="QUALITY_RUN_MAX value 999 outside"):
        dmodel.load_model(m)
    del m.QUALITY_CHECKSUM
    with pytest.raises(dmodel.WeightsError, match="no QUALITY_CHECKSUM"):
        dmodel.load_model(m)
    m.QUALITY_RUN_MAX = W.QUALITY_RUN_MAX
    m.QUALITY_CHECKSUM = W.QUALITY_CHECKSUM
    f = {"CHANNELS": 3, "WINDOW": 128, "HOP": 64, "ADC_MIN": 0, "ADC_MAX": 4095}
    assert len(dmodel.load_quality(m, "edited", f)) == 3 * len(dmodel.QUALITY_FIELDS)
    f["HOP"], f["ADC_MAX"] = 128, 40000          # 2 * 128**2 * 40000 >= 2**30: the trend sum
    with pytest.raises(dmodel.WeightsError, match="hop's trend sum would pass 2"):
        dmodel.load_quality(m, "edited", f)
    # the window trend runs on x >> window_shift: inside 2**30 up to 16-bit spans and N = 1024
    from device.safety import quality as dq
    assert dq.window_shift(128, 4095) == 0 and dq.window_shift(128, 65535) == 1
    for n in (2, 128, 256, 1024):
        for span in (1, 4095, 32767, 65535):
            k = dq.window_shift(n, span)
            assert 2 * n * n * (span >> k) < 2 ** 30 and (k == 0 or 2 * n * n * (span >> (k - 1)) >= 2 ** 30)


def test_a_drift_on_the_resting_flexor_holds_within_two_windows_by_its_shape():
    """The 4000 counts/s ramp: in the first hop it fills, the hop mean has moved
    less than the user's drift limit; the shape rules (the hop mean's step
    against its own activity, the within-hop slope) see it at once. Which of
    the two names it depends on the user's limits, so either reason counts."""
    import benchmarks.signal_faults as bench
    from hal_sim import session
    from device.safety import quality as dq
    model = session.load_weights(None)
    for seed in (11, 12):
        r = bench.run_fault(model, "drift", 0, "rest", seed)
        assert r["windows_to_hold"] <= 2 and r["reason"] in ("drift", "step") \
            and r["bad_channel"] == 0, r
    # without the step and trend limits only the level rule is left: much later
    q = list(model.quality)
    for c in range(model.channels):
        q[c * dq.NLIM + dq.L_TREND] = 2 * (model.adc_max - model.adc_min)
        q[c * dq.NLIM + dq.L_WTREND] = 2 * (model.adc_max - model.adc_min)
        q[c * dq.NLIM + dq.L_STEP_Q4] = 2 ** 29
    model.quality = tuple(q)
    r = bench.run_fault(model, "drift", 0, "rest", 11)
    assert r["windows_to_hold"] > 2 and r["reason"] == "drift", r


def test_a_drift_starting_late_in_a_window_holds_within_two_windows_by_the_window_slope():
    """The same ramp on the quiet channel 2, starting 8 samples before a window
    ends: the newest hop of window 2 is all ramp, yet its slope and the hop
    mean's step stay under that channel's limits (a hop's noise slope is large);
    the slope over the whole window (S_WTREND, noise slope ~ N**-1.5) sees it.
    Without the window-slope limit the hold comes later in one of the two
    sessions (which one depends on the noise and the user's limits). (The
    baseline-step rule is switched off on that channel: with some users'
    limits, e.g. the shipped weights', it catches this ramp first, as a step.)"""
    import benchmarks.signal_faults as bench
    from hal_sim import session
    from device.safety import quality as dq
    model = session.load_weights(None)
    q = list(model.quality)
    q[2 * dq.NLIM + dq.L_STEP_Q4] = 2 ** 29
    model.quality = tuple(q)
    for seed in (11, 12):
        r = bench.run_fault(model, "drift", 2, "rest", seed)
        assert r["windows_to_hold"] <= 2 and r["reason"] == "drift" and r["bad_channel"] == 2, r
    q = list(model.quality)
    q[2 * dq.NLIM + dq.L_WTREND] = 2 * (model.adc_max - model.adc_min)
    model.quality = tuple(q)
    late = [bench.run_fault(model, "drift", 2, "rest", seed) for seed in (11, 12)]
    assert max(r["windows_to_hold"] for r in late) > 2, late    # the hop rules alone miss one of them


def test_window_slope_is_the_least_squares_slope_and_a_ramp_needs_both_slopes_agreeing():
    """S_WTREND = the window's least-squares slope in counts per window (numpy
    polyfit, truncated toward 0); a window slope against the newest hop's
    slope (a bump, not a ramp) never names a drift by that rule."""
    import numpy as np
    from array import array
    from device import hand_config
    from device.safety import quality as dq
    from device.model import load_model
    import device.trained.weights as W
    m = load_model(W)
    n, h = m.window, m.hop
    rng = np.random.default_rng(3)
    for slope in (0.0, 0.7, -2.0, 5.5):
        x = np.clip(2048 + slope * np.arange(n) + rng.normal(0, 20, (m.channels, n)), 0, 4095).astype(int)
        buf = array("H", x.astype(np.uint16).ravel().tolist())
        q = dq.Quality(m, hand_config)
        q.check(buf, 0, array("i", [0] * m.channels))
        for c in range(m.channels):
            want = int(np.polyfit(np.arange(n), x[c], 1)[0] * n)
            assert q.stats[c * dq.NSTAT + dq.S_WTREND] == want, (slope, c)
    # rising over the window, falling over the newest hop, steeply: no drift by slope
    lim = list(m.quality)
    for c in range(m.channels):
        for L in (dq.L_STEP_Q4, dq.L_DRIFT_Q4, dq.L_TREND):
            lim[c * dq.NLIM + L] = 16 * 4095 if L != dq.L_TREND else 2 * 4095
        lim[c * dq.NLIM + dq.L_RUN_MAX] = n + 1         # a clean line is a flat run: not under test
        lim[c * dq.NLIM + dq.L_DIFF_MIN] = 0
        lim[c * dq.NLIM + dq.L_MAINS_Q8] = 0
        lim[c * dq.NLIM + dq.L_WTREND] = 10
        lim[c * dq.NLIM + dq.L_WTREND_R_Q4] = 0
    m.quality = tuple(lim)
    j = np.arange(n)
    bump = np.where(j < n - h // 2, 2 * j, 2 * (n - h // 2) - 6 * (j - (n - h // 2))) + 1500
    up = 1500 + 2 * j
    for shape, fires in ((bump, False), (up, True)):
        x = np.tile(shape, (m.channels, 1)).astype(np.uint16)
        buf = array("H", x.ravel().tolist())
        q = dq.Quality(m, hand_config)
        q.check(buf, 0, array("i", [0] * m.channels))
        assert (q.stats[dq.S_TREND] < 0) == (not fires) and q.stats[dq.S_WTREND] > 10
        assert q.reason == (dq.REASON_DRIFT if fires else dq.REASON_OK), (fires, q.reason, list(q.stats))


@pytest.mark.parametrize("kind", ["liftoff", "flat", "liftoff-mains50", "offset1500", "dropout", "rail"])
def test_injected_fault_at_rest_holds_within_two_windows(kind):
    """hal_sim, shipped weights, fault on the extensor electrode at rest."""
    import benchmarks.signal_faults as bench
    from hal_sim import session
    r = bench.run_fault(session.load_weights(None), kind, 1, "rest", 11)
    assert r["windows_to_hold"] is not None and r["windows_to_hold"] <= 2, r
    assert r["bad_channel"] == 1 and r["travel_after_onset_deg"] < 5.0, r


def test_state_frame_carries_the_signal_reason_and_channel():
    from host import protocol as P
    from device.safety import quality as dq
    b = bytearray(100)
    n = P.put_state(b, 2, 9, 0, 0, 100, 1, [0, 0, 0], [0, 0, 0], [0, 0, 0], 1, 7, dq.REASON_MAINS, 2)
    assert n == 38                      # v2: ... faults u16, lost u32, reason u8, channel s8
    d = P.parse_state(b, 2, n)
    assert (d["signal_reason"], d["bad_channel"], d["faults"], d["lost"], d["hold"]) == (
        dq.REASON_MAINS, 2, 1, 7, 1)
    n = P.put_state(b, 0, 9, 0, 0, 100, 0, [0], [0], [0], 0)
    d = P.parse_state(b, 0, n)
    assert (d["signal_reason"], d["bad_channel"]) == (dq.REASON_OK, -1)


def test_hal_sim_names_an_injected_fault_in_its_json():
    import subprocess
    from mpy import ROOT
    out = subprocess.run([sys.executable, "-m", "hal_sim", "--fast", "--json", "--script", "rest:2.5",
                          "--fault", "liftoff-mains60:ch2@1.0s+1.0s"], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    res = json.loads(out.strip().splitlines()[-1])
    (f,) = res["faults"]
    assert (f["fault"], f["channel"], f["start_s"], f["seconds"]) == ("liftoff-mains60", 2, 1.0, 1.0)
    assert f["windows_to_hold"] is not None and f["windows_to_hold"] <= 2
    # lifting off steps the baseline and lets mains in: either rule may name it first
    assert res["bad_channel"] == 2 and res["bad_reason"] in ("mains", "step"), res
    bad = subprocess.run([sys.executable, "-m", "hal_sim", "--fast", "--fault", "liftoff:ch9@1s+1s"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "channel 9" in bad.stderr and "Traceback" not in bad.stderr


DATA_3DC = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "3dc"


def test_trainer_limits_never_trip_on_their_own_training_windows():
    """By construction (max/min over all training windows, margin >= 1), the
    fitted limits pass every training window; each figure gets one limit per channel."""
    import glob
    import numpy as np
    from hal_sim import recordings
    from trainer import quality as tq
    from trainer.recording import load_recording
    from device.safety import quality as dq
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        recordings.main(["--out", tmp, "--subject-seed", "2", "--train-sessions", "2",
                         "--test-sessions", "0", "--reps", "2"])
        recs = [load_recording(p) for p in sorted(glob.glob(tmp + "/train/*.npz"))]
    r = recs[0]
    fields, rep = tq.fit_limits(recs, [0, 1, 2], 128, 64, r.fs, r.adc_min, r.adc_max)
    assert sorted(fields) == sorted(dq.LIMIT_FIELDS + ("QUALITY_RUN_REF",))
    assert all(len(fields[n]) == 3 for n in dq.LIMIT_FIELDS) and fields["QUALITY_RUN_REF"] == dq.RUN_REF_FIRST
    lim = tq.flat(fields)
    for rec in recs:
        for s, n, _ in tq.segments(rec):
            _, _, bad, why = tq.segment_stats(rec.emg[s:s + n], 128, 64, rec.fs, rec.adc_min,
                                              rec.adc_max, limits=lim)
            assert np.all(bad == -1), [dq.REASON_NAMES[w] for w in why[bad >= 0]]
    assert all(ch["QUALITY_STEP_Q4"]["margin"] >= tq.SAFETY for ch in rep["channels"])


@pytest.mark.skipif(not DATA_3DC.is_dir(), reason="3DC data not present")
def test_3dc_participant_1_test_streams_raise_no_false_hold():
    import numpy as np
    from trainer import quality as tq
    from trainer.recording import load_recording
    tr = load_recording(DATA_3DC / "p01_train.npz")
    te = load_recording(DATA_3DC / "p01_test.npz")
    fields, _ = tq.fit_limits([tr], [0, 3, 7], 128, 64, tr.fs, tr.adc_min, tr.adc_max)
    bad_windows = 0
    for s, n, _ in tq.segments(te):
        _, _, bad, _ = tq.segment_stats(te.emg[s:s + n][:, [0, 3, 7]], 128, 64, te.fs, te.adc_min,
                                        te.adc_max, limits=tq.flat(fields))
        bad_windows += int(np.sum(bad >= 0))
    assert bad_windows == 0


@pytest.mark.parametrize("kind", ["liftoff-mains60", "offset600", "motion", "dropout"])
@pytest.mark.parametrize("phase", ["closing", "holding"])
def test_injected_fault_on_the_busiest_electrode_while_gripping_holds_within_two_windows(kind, phase):
    """The flexor (channel 0) carries the grasp's EMG: the hardest channel to judge."""
    import benchmarks.signal_faults as bench
    from hal_sim import session
    r = bench.run_fault(session.load_weights(None), kind, 0, phase, 12)
    assert r["windows_to_hold"] is not None and r["windows_to_hold"] <= 2, r
    # closing starts just after the twin's first finger movement: the hand moves on until
    # the hold, never beyond the twin's path by more than one slew step
    assert r["bad_channel"] == 0 and r["slew_share"] <= 1.0 and not r["object_dropped"], r
    assert phase != "closing" or r["moving_at_onset"], r
