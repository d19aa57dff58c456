"""Per-user control calibration: device.hand.gate (rest gate, per-class confidence),
its numpy mirror in trainer.calibrate, the weights-module fields and their
validation, the online scores, and the calibrated App under heap_lock."""

import numpy as np
import pytest

import device.trained.weights as default_weights
from device import hand_config as hc
from device.hand.control import Smoother
from device import model as dmodel
from device.hand.gate import Gate, control_of
from device.model import WeightsError, load_model
from mpy import run_micropython
from trainer import calibrate, online


def test_gate_and_numpy_mirror_agree_integer_for_integer():
    rng = np.random.default_rng(5)
    n, ch, k = 4000, 3, 5
    raw = rng.integers(0, k, n)
    conf = rng.integers(3000, 16385, n)
    act = rng.integers(0, 2000, (n, ch))
    for conf_q14, rest_q4 in (((0, 8192, 9000, 12000, 16384), (300, 800, 1500)),
                              ((8192,) * k, None), ((0,) * k, (0, 0, 0))):
        g = Gate(k, 0, conf_q14, rest_q4)
        dev = [g.step(int(c), int(q), [int(v) for v in a]) for c, q, a in zip(raw, conf, act)]
        np.testing.assert_array_equal(dev, calibrate.gate_numpy(raw, conf, act, 0, conf_q14, rest_q4))
    # the gate really gates: every channel below its level -> rest
    g = Gate(k, 0, (0,) * k, (100, 100, 100))
    assert g.step(3, 16384, [99, 99, 99]) == 0 and not g.active
    assert g.step(3, 16384, [99, 100, 0]) == 3 and g.active
    g = Gate(k, 0, (0, 0, 9000, 0, 0))
    assert g.step(2, 8999, [0, 0, 0]) == 0 and g.step(2, 9000, [0, 0, 0]) == 2
    # onset_only: a running movement keeps its own low-confidence windows
    g = Gate(k, 0, (0, 0, 9000, 9000, 0), None, True)
    assert g.step(2, 100, [0, 0, 0], 2) == 2 and g.step(2, 100, [0, 0, 0], 0) == 0
    assert g.step(3, 100, [0, 0, 0], 2) == 0 and g.step(3, 9000, [0, 0, 0], 2) == 3


def test_calibration_replay_equals_the_device_gate_and_smoother():
    rng = np.random.default_rng(8)
    n, k = 3000, 5
    raw = np.repeat(rng.integers(0, k, n // 10), 10)
    raw = np.where(rng.random(n) < 0.2, rng.integers(0, k, n), raw)
    conf = rng.integers(4000, 16385, n)
    act = rng.integers(0, 1500, (n, 3))
    level = (400, 600, 800)
    thr = (0, 9000, 11000, 13000, 8000)
    for onset_only in (False, True):
        for vote_n, onset_k in ((1, 1), (5, 2), (7, 3)):
            g = Gate(k, 0, thr, level, onset_only)
            sm = Smoother(k, 0, vote_n, onset_k, 0)
            want = []
            for c, q, a in zip(raw.tolist(), conf.tolist(), act.tolist()):
                want.append(sm.step(g.step(c, q, a, sm.out), q))
            ok = conf >= np.asarray(thr)[raw]
            on = (act >= np.asarray(level)).any(axis=1)
            _, got = calibrate.control(raw, ok, on, k, 0, vote_n, onset_k, onset_only)
            assert got == want
            assert len(set(want)) > 2


def test_gate_refuses_bad_settings():
    with pytest.raises(ValueError, match="3 confidence thresholds for 5 classes"):
        Gate(5, 0, (0, 0, 0))
    with pytest.raises(ValueError, match="outside 0..16384"):
        Gate(2, 0, (0, 20000))
    with pytest.raises(ValueError, match="rest gate threshold"):
        Gate(2, 0, (0, 0), (-1,))


class _M:
    class_names = ("rest", "open", "grasp")


def test_control_of_uses_the_module_and_falls_back_to_hand_config():
    m = _M()
    assert control_of(m, hc) == (hc.VOTE_N, hc.ONSET_K, (hc.CONF_MIN_Q14,) * 3, None, False)
    m.vote_n, m.onset_k, m.conf_min_q14, m.rest_gate_q4 = 7, 3, (0, 1, 2), (5, 6)
    assert control_of(m, hc) == (7, 3, (0, 1, 2), (5, 6), True)


def _fields(**changes):
    f = {name: getattr(default_weights, name) for name, _ in dmodel.FIELDS}
    f.update(changes)
    f["CHECKSUM"] = dmodel.checksum_of(lambda n: f[n])
    return type("W", (), dict(f, __name__="w"))


@pytest.mark.parametrize("change,match", [
    (dict(VOTE_N=40, ONSET_K=2), "VOTE_N 40 outside"),
    (dict(VOTE_N=5, ONSET_K=0), "ONSET_K 0 must be"),
    (dict(VOTE_N=3, ONSET_K=4), "ONSET_K 4 must be"),
    (dict(CONF_MIN_Q14=(1, 2)), "CONF_MIN_Q14 has 2 values for 5 classes"),
    (dict(CONF_MIN_Q14=(0, 0, 0, 0, 16385)), "CONF_MIN_Q14 value 16385"),
    (dict(REST_GATE_Q4=(1, 2)), "REST_GATE_Q4 has 2 values for 3 channels"),
    (dict(REST_GATE_Q4=(1, 2, 16 * 4095 + 1)), "REST_GATE_Q4 value 65521"),
])
def test_bad_control_fields_are_refused_with_a_named_reason(change, match):
    with pytest.raises(WeightsError, match=match):
        load_model(_fields(**change))


def test_version_1_modules_are_refused_with_a_refit_message():
    with pytest.raises(WeightsError, match="FORMAT_VERSION 1 is an older weights module.*trainer fit"):
        load_model(_fields(FORMAT_VERSION=1))


def test_module_calibration_reaches_the_model():
    m = load_model(_fields(VOTE_N=7, ONSET_K=3, CONF_MIN_Q14=(0, 1, 2, 3, 4), REST_GATE_Q4=(9, 8, 7)))
    assert (m.vote_n, m.onset_k, m.conf_min_q14, m.rest_gate_q4) == (7, 3, (0, 1, 2, 3, 4), (9, 8, 7))


def test_online_scores_of_hand_made_segments():
    t = [128 + 64 * i for i in range(10)]
    segs = [
        online.Segment(0, 700, t, [0] * 10, [0, 1, 1, 0, 0, 2, 0, 0, 0, 0]),   # 2 onsets in rest
        online.Segment(1, 700, t, [1] * 10, [0, 2, 1, 1, 1, 1, 1, 1, 1, 1]),   # wrong first, 256 ms
        online.Segment(2, 700, t, [2] * 5 + [0] * 5, [0] * 7 + [2] * 3),        # 576 ms
        online.Segment(3, 700, t, [0] * 10, [0] * 10),                          # never
    ]
    s = online.score(segs, 0)
    assert s["rest_onsets"] == 2 and s["minutes_rest"] == pytest.approx(0.7 / 60)
    assert s["wrong_first_segments"] == 1 and s["wrong_first"] == pytest.approx(1 / 3)
    assert s["within_300ms"] == pytest.approx(1 / 3) and s["within_500ms"] == pytest.approx(1 / 3)
    assert s["median_time_to_correct_ms"] == 576.0 and s["never_correct_segments"] == 1
    # steady: windows ending >= 500 ms (512..704): 4 per active segment; right 4 + 3 + 0
    assert s["steady_correct"] == pytest.approx(7 / 12)
    assert s["window_accuracy"] == pytest.approx(25 / 40)


def test_timing_is_scored_from_the_users_emg_onset_not_the_prompt():
    # 64 ms windows every 32 ms; rest level 10 (Q4). The user reacts late: the
    # activity stays at rest for 10 windows, then rises to a held 110.
    t = [64 + 32 * i for i in range(40)]
    rest = online.Segment(0, 1312, t, [0] * 40, [0] * 40, level_q4=[10] * 40)
    level = [10] * 10 + [60] + [110] * 29            # window 10 (ends 384 ms) crosses 10 + 0.1 * 100
    dec = [0] * 16 + [2] * 24                          # first right at window 16: ends 576 ms
    late = online.Segment(2, 1312, t, [2] * 40, dec, level_q4=level)
    assert online.mark_onsets([rest, late], 0, 64.0) == 10.0
    assert late.onset_ms == 384.0 - 64.0               # the crossing window's start
    s = online.score([rest, late], 0)
    assert s["median_time_to_correct_ms"] == 576.0 - 320.0 and s["within_300ms"] == 1.0
    assert s["median_time_to_correct_from_cue_ms"] == 576.0 and s["within_500ms_from_cue"] == 0.0
    assert s["median_emg_onset_ms"] == 320.0
    # steady state from 500 ms after the onset (windows 24..39), from the prompt: windows 14..39
    assert s["steady_correct"] == 1.0 and s["steady_correct_from_cue"] == pytest.approx(24 / 26)
    # already contracting at the start, or no levels at all: timed from the start
    early = online.Segment(2, 1312, t, [2] * 40, dec, level_q4=[110] * 40)
    bare = online.Segment(2, 1312, t, [2] * 40, dec)
    online.mark_onsets([rest, early, bare], 0, 64.0)
    assert early.onset_ms == 0.0 and bare.onset_ms == 0.0
    assert online.score([early], 0)["median_time_to_correct_ms"] == 576.0
    # a correct decision before the marked onset counts as no delay, never a negative one
    keen = online.Segment(2, 1312, t, [2] * 40, [0] * 8 + [2] * 32, level_q4=level)
    online.mark_onsets([rest, keen], 0, 64.0)
    assert online.score([keen], 0)["median_time_to_correct_ms"] == 0.0


def test_calibration_streams_time_each_run_from_its_emg_onset():
    # one group of two runs: rest, then a grasp whose activity rises 320 ms in;
    # the classifier is right from the rise on, so the onset-timed delay is one window
    n_r, n_g = 30, 40
    labels = np.array([0] * n_r + [2] * n_g)
    act_g = [[10, 10, 10]] * 10 + [[200, 200, 200]] * (n_g - 10)
    act = np.array([[10, 10, 10]] * n_r + act_g)
    raw = np.array([0] * n_r + [0] * 10 + [2] * (n_g - 10))
    conf = np.full(len(labels), 16000)
    rid = np.array([0] * n_r + [1] * n_g)
    end = np.concatenate([64 + 32 * np.arange(n_r), 64 + 32 * np.arange(n_g)])
    group = np.zeros(len(labels), dtype=np.int64)
    kw = dict(gain=1.0, rest_act=act, continues=None)
    timed = calibrate.Streams(labels, raw, conf, act, group, rid, end, 1000.0, 5, 0, window=64, **kw)
    cued = calibrate.Streams(labels, raw, conf, act, group, rid, end, 1000.0, 5, 0, **kw)
    a, b = timed.score([0] * 5, 0.0, 1, 1), cued.score([0] * 5, 0.0, 1, 1)
    assert a["median_emg_onset_ms"] == 320.0
    assert a["median_time_to_correct_ms"] == b["median_time_to_correct_ms"] - a["median_emg_onset_ms"]
    assert b["median_emg_onset_ms"] == 0.0 and a["within_300ms"] == 1.0 and b["within_300ms"] == 0.0


def test_poisson_interval_matches_the_exact_garwood_values():
    lo, hi = online.poisson_ci(0)
    assert lo == 0 and hi == pytest.approx(3.689, abs=1e-3)
    lo, hi = online.poisson_ci(9)
    assert lo == pytest.approx(4.115, abs=1e-3) and hi == pytest.approx(17.085, abs=1e-3)


def test_search_picks_a_gate_that_silences_rest_bursts():
    # out-of-fold streams: rest runs where the classifier says "open" during quiet
    # low-activity stretches, active runs with high activity and right answers
    rng = np.random.default_rng(1)
    labels, raw, act, rid, end, group = [], [], [], [], [], []
    r = 0
    for g in range(4):
        for lab in (0, 1, 2):
            n = 70
            y = np.full(n, lab)
            x = y.copy()
            if lab == 0:                       # a 12-window burst no vote can hide
                x[20 + 5 * g:32 + 5 * g] = 1
            a = rng.integers(90, 110, (n, 2)) if lab == 0 else rng.integers(900, 1100, (n, 2))
            labels.append(y), raw.append(x), act.append(a)
            rid.append(np.full(n, r)), end.append(128 + 64 * np.arange(n)), group.append(np.full(n, g))
            r += 1
    cat = np.concatenate
    st = calibrate.Streams(cat(labels), cat(raw), np.full(len(cat(raw)), 16000), cat(act),
                           cat(group), cat(rid), cat(end), 1000.0, 3, 0)
    res = calibrate.search(st, (1, 1, 0))
    assert res["gate_mult"] > 0 and res["cv"]["rest_onsets"] == 0
    assert res["cv_raw"]["rest_onsets"] > 0 and res["cv_cost"] < res["cv_raw_cost"]
    assert calibrate.final_gate(st, res["gate_mult"])[0] >= 100



def test_search_keeps_the_higher_gate_within_one_movements_timing():
    # subject 18's shipped fit: no gate won by 0.005 cost points of 12.86 (one training
    # movement inside 300 ms at one gain) and the hand opened a held grasp at rest
    # (benchmarks/faults.py); a gate whose cost is within GATE_TOL is kept, one beyond it is not
    extra = {0.0: 0.0, 1.5: 0.004, 2.0: 0.006, 3.0: calibrate.GATE_TOL - 0.001,
             4.0: calibrate.GATE_TOL + 0.01, 6.0: 1.0}

    class Scorer:
        def score(self, conf, mult, n, kk, onset_only=True, oq=0):
            return {"cost_over_gains": 12.86 + extra[mult] + 0.1 * (n != 9) + 1e-4 * sum(conf) / 16384}

    res = calibrate._search(Scorer(), 3, 0, (1, 1, 0))
    assert calibrate.GATE_TOL > 0.005
    assert res["gate_mult"] == 3.0 and res["vote_n"] == 9

HEAP = r"""
import micropython
from device.hand.gate import Gate
g = Gate(5, 0, (0, 8192, 9000, 12000, 16384), (300, 800, 1500), True)
act = [[0, 0, 0], [400, 0, 0], [0, 0, 1600], [299, 799, 1499]]
out = bytearray(64)
def run():
    micropython.heap_lock()
    try:
        for i in range(64):
            out[i] = g.step(i % 5, 8000 + 100 * i, act[i % 4], (i // 3) % 5)
    finally:
        micropython.heap_unlock()
run()
print(' '.join(str(v) for v in out))
"""


def test_gate_allocates_nothing_and_agrees_under_micropython():
    got = [int(v) for v in run_micropython(HEAP).split()]
    g = Gate(5, 0, (0, 8192, 9000, 12000, 16384), (300, 800, 1500), True)
    act = [[0, 0, 0], [400, 0, 0], [0, 0, 1600], [299, 799, 1499]]
    want = [g.step(i % 5, 8000 + 100 * i, act[i % 4], (i // 3) % 5) for i in range(64)]
    assert got == want and any(v != 0 for v in want) and want.count(0) > 10
