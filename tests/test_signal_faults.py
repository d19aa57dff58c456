"""A saturated, lifted or disconnected electrode puts the hand in hold: motion
stops where it is, motors off, and only a clean signal plus rest releases it.
Kernel clip counts under CPython and MicroPython; the app on a fake HAL; the
whole loop in hal_sim with an electrode that saturates mid-grasp."""

import json
import sys
from pathlib import Path

import pytest

STANDINS = Path(__file__).resolve().parent / "standins"
if "handfakes" not in sys.modules:
    import importlib.util
    _spec = importlib.util.spec_from_file_location("handfakes", STANDINS / "handfakes.py")
    sys.modules["handfakes"] = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(sys.modules["handfakes"])

from device import hand_config as hc  # noqa: E402
from device.app import FAULT_SIGNAL, App  # noqa: E402
from handfakes import FakeHAL, ScriptedClassifier  # noqa: E402
from mpy import run_micropython  # noqa: E402

REST, OPEN, GRASP = 0, 1, 2

CLIP_SCRIPT = r"""
import json
from array import array
from device import kernels, weights, weights_fd
from device.model import load_model
from device.pipeline import Classifier

def run(W, impl):
    m = load_model(W)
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

print(json.dumps({"%s/%s" % (W.FEATURES, i): run(W, i) for W in (weights, weights_fd)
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
    else:
        clf.activity[2] = hc.FLAT_MAD_Q4 - 1
    run_windows(app, 1)
    assert app.hold and app.hold_reason == FAULT_SIGNAL
    assert app.bad_channel == (1 if kind == "saturated" else 2)
    frozen = list(app.angles)
    pulses = list(hal.pulse)
    run_windows(app, 30)                              # grasp still decided: no motion
    assert list(app.angles) == frozen and list(hal.pulse) == pulses
    assert list(hal.duty) == [0, 0, 0] and app.hold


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
    clf.activity[1] = hc.FLAT_MAD_Q4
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

    world = Lifted(seed=3, scenario=Scenario.parse("rest:1.0,grasp:4.0"))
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
    assert all(d == [0, 0, 0] for t, h, d in holds if t > world.t_fault_us + 100_000)
    assert app.bad_channel == 0 and app.hold_reason == FAULT_SIGNAL
    # the simulated finger servo itself stays put too
    assert max(horn) - min(horn) < 0.5
