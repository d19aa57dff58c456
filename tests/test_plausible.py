"""The plausibility check (`device/safety/plausible.py`): the viper twin equals the
definition on every MicroPython target (32-bit boards included) heap locked,
and CPython's definition gives the same integers; the weights block loads
(and old modules without it still do), its checksum and bounds are enforced;
the per-class confidence floors gate every window; in hal_sim the shipped
weights hold on shorted leads, bit flips and a noisy stuck ADC before the
hand travels, and keep holding while the fault lasts."""

import json
import subprocess
import sys
import types

import pytest

from mpy import ROOT, mpy_env, run_micropython

CASES = r"""
from array import array
try:
    from micropython import heap_lock, heap_unlock
except ImportError:
    heap_lock = heap_unlock = lambda: None
from device.safety import plausible as P
from device.safety.plausible_ref import scan_impls
IMPLS = scan_impls()
impls = sorted(IMPLS)
seed = 7
def rnd(m):
    global seed
    seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
    return (seed >> 8) % m
res = []
for case in range(120):
    ch = 1 + case % 4
    n = (16, 128, 64)[case % 3]
    h = (8, 64, 64, n)[case % 4]
    span = 4095 if case % 5 else 65535
    per = 3
    nin = ch * per
    nout = 2 + case % 4
    stride = n + 3
    buf = array("H", bytes(2 * (ch * stride + 4)))
    kind = case % 6
    for c in range(ch):
        for i in range(stride):
            k = c * stride + i
            if kind == 0:
                v = rnd(span + 1)
            elif kind == 1:                  # shorted: channel c copies channel 0 +-1
                v = buf[i] + rnd(3) - 1 if c else span // 2 + rnd(200)
            elif kind == 2:                  # bit flips on top of noise
                v = span // 2 + rnd(60) - 30
                if rnd(20) == 0:
                    v ^= 1 << rnd(12)
            elif kind == 3:                  # stuck with noise
                v = 2100 + rnd(7) - 3
            elif kind == 4:                  # full-scale square wave
                v = span if i % 2 else 0
            else:
                v = span // 2 + (i * 37 + c * 11) % 500
            buf[k] = max(0, min(span, v))
    feats = array("i", [rnd(1 << 20) for _ in range(nin)] + [rnd(16 * span) for _ in range(ch)] + [0] * ch)
    z = array("h", [rnd(65535) - 32767 for _ in range(nin)])
    qst = array("i", bytes(4 * 12 * ch))
    for c in range(ch):
        qst[c * 12 + 0] = rnd(h * span // 4 + 1)
        qst[c * 12 + 2] = rnd(400)
    lim = []
    for c in range(ch):
        lim += [rnd(16 * span), rnd(300), rnd(4 * span), rnd(300), rnd(16 * span), rnd(400)]
    lim += [rnd(200) for _ in range(ch * (ch - 1) // 2)]
    lim += [rnd(65535) + 1 for _ in range(nout * nin)]          # MU + offset
    lim += [rnd(32768) if case % 3 else 32767 for _ in range(nout * nin)]   # ISD
    lim += [rnd(nin * 65025 + 1) for _ in range(nout)]
    lim = array("i", lim)
    cls = rnd(nout + 1)
    row = []
    for impl in impls:
        pp = array("i", bytes(4 * P.P_SIZE))
        pp[P.P_CH], pp[P.P_STRIDE], pp[P.P_N], pp[P.P_HOP] = ch, stride, n, h
        pp[P.P_NIN], pp[P.P_PER], pp[P.P_NOUT] = nin, per, nout
        pp[P.P_PAIRS] = ch * P.NPL
        pp[P.P_CLASSES] = ch * P.NPL + ch * (ch - 1) // 2
        pp[P.P_CLS] = cls
        heap_lock()
        try:
            bad = IMPLS[impl](buf, 2, feats, z, qst, lim, pp)
        finally:
            heap_unlock()
        row.append([bad] + list(pp))
    res.append(row[0])
    if not all(r == row[0] for r in row):
        print("DIFF", case, row)
print("impls", " ".join(impls), P.DEFAULT)
import json
print(json.dumps(res))
"""


def _cpython(code):
    env = dict(mpy_env())
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env=env, check=True).stdout


@pytest.mark.mcu
def test_viper_plausibility_equals_the_definition_heap_locked(mcu):
    out = run_micropython(CASES.replace("import json\nprint(json.dumps(res))",
                                        "print(len(res), sum(r[0] >= 0 for r in res))")).strip().splitlines()
    assert not [ln for ln in out if ln.startswith("DIFF")], out[:3]
    assert out[-2].split()[1:] == ["python", "viper", "viper"]      # viper is the default
    n, bad = map(int, out[-1].split())
    assert n == 120 and 20 < bad < 120         # both verdicts occur


def test_micropython_and_cpython_definitions_agree_with_every_reason():
    mp = json.loads(run_micropython(CASES).strip().splitlines()[-1])
    cp = json.loads(_cpython(CASES).strip().splitlines()[-1])
    assert mp == cp
    from device.safety import plausible as P
    reasons = {r[1 + P.P_REASON] for r in cp}
    assert {P.REASON_CEILING, P.REASON_SPIKE, P.REASON_MAINS_ON, P.REASON_SHORTED, P.REASON_MISFIT} <= reasons


# --- the weights block ---

#: the default subject's td3 weights as `python -m trainer.defaults` writes them with the
#: PLAUS block (device/trained/weights.py ships without it: see docs/plausibility.md, "On the board")
PLAUS_WEIGHTS = ROOT / "tests" / "standins" / "weights_plausible.py"


def plaus_module():
    from trainer import export
    return export.load_weights_module(PLAUS_WEIGHTS)


def plaus_model():
    from device import model as dm
    return dm.load_model(plaus_module())


def test_fitted_weights_carry_the_block_and_old_modules_still_load():
    from device import model as dm
    import device.trained.weights as W
    m = plaus_model()
    assert m.plausible is not None and len(m.conf_floor_q14) == m.n_out
    assert min(m.conf_floor_q14[1:]) > 0          # no movement class needs zero confidence
    # a module without the block (written before it): no check, no floors
    old = types.SimpleNamespace(__name__="old_weights", **{k: getattr(W, k) for k in dir(W)
                                                            if k.isupper() and not k.startswith("PLAUS")})
    m = dm.load_model(old)
    assert m.plausible is None and m.conf_floor_q14 == ()


def _part(name, fn):
    def change(f):
        from device import model_plausible as dmp
        q = dict(dmp.unpack(f["PLAUS"], f["CHANNELS"], f["N_IN"], f["N_OUT"]))
        q[name] = fn(tuple(q[name]))
        f["PLAUS"] = dmp.pack(q, f["CHANNELS"], f["N_IN"], f["N_OUT"])
    return change


@pytest.mark.parametrize("change, msg", [
    (lambda f: f.update(PLAUS_CHECKSUM=f["PLAUS_CHECKSUM"] ^ 1), "PLAUS_CHECKSUM mismatch"),
    (lambda f: f.pop("PLAUS_CHECKSUM"), "has PLAUS but no PLAUS_CHECKSUM"),
    (_part("PLAUS_ISD", lambda v: (40000,) + v[1:]), "PLAUS_ISD value 40000 outside"),
    (lambda f: f.update(PLAUS=f["PLAUS"][:-1]), "PLAUS has 120 values, 121 expected"),
    (_part("PLAUS_CONF_FLOOR_Q14", lambda v: (0, 20000, 0, 0, 0)), "outside 0..16384"),
])
def test_a_bad_block_is_refused(change, msg):
    from device import model as dm
    from device import model_plausible as dmp
    W = plaus_module()
    f = {k: getattr(W, k) for k in dir(W) if k.isupper()}
    change(f)
    if "PLAUS_CHECKSUM" in f and msg != "PLAUS_CHECKSUM mismatch":
        f["PLAUS_CHECKSUM"] = dm.checksum_of(lambda n: f[n], dmp.PLAUS_FIELDS)
    m = type("W", (), f)
    m.__name__ = "bad"
    with pytest.raises(dm.WeightsError, match=msg):
        dm.load_model(m)


def test_confidence_floor_gates_the_running_decision_too():
    """Old gate: a running OPEN at confidence 0.2 kept moving (open needed zero
    confidence); with floors it is rest on every window below its floor."""
    from device.hand.gate import Gate
    g = Gate(5, 0, (8192, 0, 0, 8192, 8192), None, True, (0, 8000, 6000, 6000, 6000))
    assert g.step(1, 3000, None, current=1) == 0
    assert g.step(1, 9000, None, current=1) == 1
    assert g.step(0, 100, None) == 0
    with pytest.raises(ValueError):
        Gate(5, 0, (0,) * 5, None, False, (0, 0, 0))


# --- in hal_sim, the shipped weights ---

@pytest.mark.parametrize("kind", ["short", "bitflip5", "stuck-noisy"])
def test_signal_changes_hold_before_the_hand_travels(kind):
    """Closing (the fault starts just after the twin's first finger movement):
    a hold within 2 windows, no commanded travel beyond the twin's path, and
    the hold lasts to the fault's end (a stuck level is not adopted). The
    same weights without the check (main's device): shorted leads and bit
    flips never held (90 and 26 degrees of unintended travel)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import signal_faults as B
    model = plaus_model()
    twin = B.onset(model, "closing", 11, 18)
    r = B.run_fault(model, kind, 0, "closing", 11, 18, twin)
    assert r["moving_at_onset"]
    assert r["windows_to_hold"] is not None and r["windows_to_hold"] <= 2, r
    assert r["unintended_travel_deg"] == 0.0, r
    world = B._world(model, "closing", 11, 18)
    from hal_sim import signal_faults as sf
    sf.apply(world, ["%s:ch0@%gs+%gs" % (kind, twin[0], B.FAULT_S)], seed=11)
    rows = B._run(model, world, twin[0] + B.FAULT_S)
    a = int(round(twin[0] * world.fs)) + 3 * model.hop
    assert all(hold for t, hold, *_ in rows if t > a), kind


def test_simulator_signal_change_knobs_do_what_they_say():
    import numpy as np
    from hal_sim import signal_faults as sf
    from hal_sim.scenario import Scenario
    from hal_sim.world import World

    def run(spec):
        w = World(seed=5, scenario=Scenario.parse("rest:1.0,grasp:2.0", fs=2000), fs=2000)
        if spec:
            sf.apply(w, [spec], seed=5)
        return np.concatenate([w.advance(64) for _ in range(50)]).astype(np.int64)

    base = run(None)
    on = slice(1000, 3000)                               # 0.5 s .. 1.5 s
    x = run("swap:ch0@0.5s+1.0s")
    assert np.array_equal(x[on, 0], base[on, 1]) and np.array_equal(x[on, 1], base[on, 0])
    assert np.array_equal(x[:1000], base[:1000])
    x = run("short:ch1@0.5s+1.0s")
    assert np.abs(x[on, 1] - base[on, 2]).max() <= 1 and np.array_equal(x[on, 2], base[on, 2])
    x = run("stuck-noisy:ch2@0.5s+1.0s")
    assert np.abs(x[on, 2] - sf.STUCK_COUNTS).max() <= sf.STUCK_NOISE
    x = run("gain2:ch0@0.5s+1.0s")
    assert np.abs((x[on] - 2048) - 2 * (base[on] - 2048)).max() <= 1
    x = run("bitflip5:ch0@0.5s+1.0s")
    share = float(np.mean(x[on, 0] != base[on, 0]))
    assert 0.03 < share < 0.06                           # 5 % flipped (a flip can be clipped back)
    x = run("cocontract3:ch0@0.5s+1.0s")                 # rest until 1.0 s, then grasp (no change)
    assert np.abs((x[1000:2000] - 2048) - 3 * (base[1000:2000] - 2048)).max() <= 1
    assert np.array_equal(x[2100:3000], base[2100:3000])
    x = run("rotate:ch0@0.5s+1.0s")                      # channel 0 one third of the way to site 3
    want = np.round((2 * base[on, 0] + base[on, 1]) / 3.0)
    assert np.abs(x[on, 0] - want).max() <= 1
    x = run("mains-rise:ch0@0.5s+1.0s")
    d = x[on, 0] - base[on, 0]
    assert np.abs(d[:200]).max() < 25 and 90 <= np.abs(d[-200:]).max() <= sf.MAINS_RISE_COUNTS + 1
