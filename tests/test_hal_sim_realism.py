"""Calibrated subjects, the easy subject, everyday changes and the realism
measures (hal_sim.subjects / changes / calibration, benchmarks/emg_stats.py,
benchmarks/measure_3dc.py, benchmarks/sim_realism.py)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from device import config
from hal_sim import changes as chg
from hal_sim import subjects
from hal_sim.calibration import MEASURED
from hal_sim.emg import SimEMG
from hal_sim.scenario import Scenario
from hal_sim.subjects import Subject

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
DATA = os.path.join(ROOT, "..", "shared", "datasets", "3dc")
FS = config.FS_HZ
NAMES = config.CLASS_NAMES

import emg_stats  # noqa: E402


def _ratios(s):
    """Design RMS ratio per active class (mean over channels), noise floor included."""
    floor2 = s.noise_uv ** 2 + s.mains_uv ** 2 / 2
    tot = np.sqrt(s.channel_rms_uv() ** 2 + floor2[None, :])
    return (tot[1:] / tot[0]).mean(axis=1)


def test_calibration_module_is_what_the_measure_script_writes(tmp_path):
    if not os.path.isfile(os.path.join(DATA, "p01_train.npz")):
        pytest.skip("3DC recordings not available")
    out = tmp_path / "calibration.py"
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "measure_3dc.py"), "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    assert out.read_text() == open(os.path.join(ROOT, "hal_sim", "calibration.py")).read()


def test_measure_script_bad_input_is_one_line():
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "measure_3dc.py"), "--data", "/nonexistent"],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and "/nonexistent" in r.stderr and "Traceback" not in r.stderr


def test_default_subjects_span_the_3dc_range():
    lo, hi = np.array(MEASURED["rms_ratio_min"]), np.array(MEASURED["rms_ratio_max"])
    levels = []
    for n in subjects.DEFAULT_SUBJECTS:
        s = Subject.from_seed(n)
        r = _ratios(s)
        assert np.all(r >= lo) and np.all(r <= hi), (n, r)
        assert s.closest_gestures() >= subjects.CAL_MIN_DISTANCE
        levels.append(np.log(r).mean())
        # variation drawn in the measured ranges (x the documented factor)
        assert MEASURED["effort_log_sd"]["min"] <= s.effort_log_sd / subjects.CAL_VARIATION_X \
            <= MEASURED["effort_log_sd"]["max"]
    # some easy, some hard: the subject levels spread like the participants'
    assert np.ptp(levels) > 2 * MEASURED["pattern_level_sd"]


def test_seeds_are_reproducible_and_names_parse():
    a, b = Subject.from_seed(3), Subject.from_seed(3)
    assert np.array_equal(a.patterns, b.patterns) and a.ramp_on_ms == b.ramp_on_ms
    assert not np.allclose(a.patterns, Subject.from_seed(4).patterns)
    easy = subjects.named("easy")
    one = Subject.from_seed(subjects.DEFAULT_SUBJECT)
    assert np.array_equal(easy.patterns, one.patterns)          # the same person ...
    assert easy.fluct_cv < one.fluct_cv and easy.effort_log_sd < one.effort_log_sd  # ... steadier
    assert easy.reaction_ms == 0 and easy.bursts_per_min == 0
    assert subjects.named("7").seed == 7 and subjects.named(7).seed == 7
    assert subjects.named("legacy2").patterns.shape == (len(NAMES), 3)
    for bad in ("foo", "easyx", "-1"):
        with pytest.raises(ValueError, match="subject"):
            subjects.named(bad)


def _burst_subject():
    for n in range(1, 40):
        s = Subject.from_seed(n)
        if s.bursts_per_min > 0:
            return s
    raise AssertionError("no subject with rest bursts")


def test_calibrated_samples_do_not_depend_on_block_size():
    """Reaction delay, overshoot bump, co-contraction, bursts and low-passed
    noise: still a pure function of the timeline."""
    s = chg.Changes(fatigue=0.3, shift_mm=4).apply(_burst_subject())
    steps = [("rest", 0.4), ("grasp", 1.0), ("open", 0.8), ("rest", 0.5), ("wrist_cw", 0.7), ("rest", 0.4)]
    sc = Scenario(steps, fs=FS)
    ref = SimEMG(s, sc, seed=3, prompted=True)
    full = np.concatenate([ref.read(16) for _ in range(sc.samples // 16)])
    rng = np.random.default_rng(0)
    other = SimEMG(s, sc, seed=3, prompted=True)
    parts, n = [], 0
    while n < len(full):
        k = int(min(rng.integers(1, 3000), len(full) - n))
        parts.append(other.read(k))
        n += k
    assert np.array_equal(np.concatenate(parts), full)


def test_prompted_subject_reacts_after_the_prompt():
    s = Subject.from_seed(2)
    sc = Scenario([("rest", 1.0), ("grasp", 1.5)], fs=FS)
    x = SimEMG(s, sc, seed=2, prompted=True).read(sc.samples).astype(float)
    on = sc.starts[1]
    before = x[on - 1000:on].std(axis=0)
    first = x[on:on + int(0.6 * s.reaction_ms * 1e-3 * FS)].std(axis=0)     # still reacting
    late = x[on + 2000:].std(axis=0)
    assert np.all(first < 1.6 * before) and late.mean() > 2 * before.mean()


def _rms_and_mdf(subject, gesture, seed=1):
    sc = Scenario([("rest", 0.3), (gesture, 3.0)], fs=FS)
    x = SimEMG(subject, sc, seed=seed).read(sc.samples).astype(float)
    seg = [emg_stats.Seg(int(sc.starts[1]), int(sc.ends[1] - sc.starts[1]), 2, 0, 0)]
    return x[sc.starts[1] + FS:].std(axis=0), emg_stats.median_frequency(x, FS, seg)


def test_everyday_changes_do_what_they_say():
    s = Subject.from_seed(1)
    assert chg.Changes().apply(s) is s and not chg.Changes().active
    rms0, mdf0 = _rms_and_mdf(s, "grasp")
    # fatigue: spectrum down, amplitude up
    rms_f, mdf_f = _rms_and_mdf(chg.Changes(fatigue=1.0).apply(s), "grasp")
    assert mdf_f < 0.9 * mdf0 and rms_f.mean() > 1.15 * rms0.mean()
    # electrode shift: each channel takes part of its neighbour's pattern
    sh = chg.Changes(shift_mm=10).apply(s)
    assert np.allclose(sh.crosstalk, 0.5 * s.crosstalk + 0.5 * np.roll(s.crosstalk, -1, axis=0))
    # impedance drift: gains move (more after longer), noise falls
    d1, d4 = chg.Changes(drift_hours=1).apply(s), chg.Changes(drift_hours=4).apply(s)
    assert np.all(d1.noise_uv < s.noise_uv)
    assert np.abs(np.log(d4.channel_gain)).mean() > np.abs(np.log(d1.channel_gain)).mean()
    # arm up: more activity at rest
    up = chg.Changes(arm="up").apply(s)
    assert up.channel_rms_uv()[0].mean() > 1.5 * s.channel_rms_uv()[0].mean()
    # another day: another donning, the same every time
    a, b = chg.Changes(day=2).apply(s), chg.Changes(day=2).apply(s)
    assert np.array_equal(a.channel_gain, b.channel_gain) and not np.allclose(a.channel_gain, s.channel_gain)
    assert not np.allclose(chg.Changes(day=3).apply(s).channel_gain, a.channel_gain)
    assert "day 2" in a.name
    for kw, flag in (({"fatigue": 2}, "--fatigue"), ({"arm": "sideways"}, "--arm"), ({"day": 0}, "--day"),
                     ({"shift_mm": 100}, "--shift-mm"), ({"drift_hours": -1}, "--drift-hours")):
        with pytest.raises(ValueError, match=flag):
            chg.Changes(**kw)


def test_cli_names_the_changes_and_rejects_bad_values():
    h = subprocess.run([sys.executable, "-m", "hal_sim", "--help"], capture_output=True, text=True, cwd=ROOT,
                       timeout=60)
    for flag in ("--shift-mm", "--drift-hours", "--fatigue", "--arm", "--day", "--subject"):
        assert flag in h.stdout
    for args, needle in ((["--fatigue", "2"], "--fatigue"), (["--subject", "nobody"], "nobody"),
                         (["--arm", "left"], "--arm")):
        r = subprocess.run([sys.executable, "-m", "hal_sim", "--fast", "--seconds", "1", *args],
                           capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr


def test_median_frequency_of_a_tone_and_noise():
    fs = 1000
    t = np.arange(20 * fs) / fs
    x = np.sin(2 * np.pi * 80 * t)[:, None] + 1e-3 * np.random.default_rng(0).standard_normal((len(t), 1))
    seg = [emg_stats.Seg(0, len(t), 1, 0, 0)]
    assert emg_stats.median_frequency(x, fs, seg) == pytest.approx(80, abs=4)


def test_sim_realism_json_has_the_same_keys_for_real_and_sim(tmp_path):
    import importlib.util
    pytest.importorskip("torch")
    spec = importlib.util.spec_from_file_location("sim_realism", os.path.join(ROOT, "benchmarks", "sim_realism.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "sim_realism.py"), "--json",
                        "--participants", "2", "--subjects", "1", "--sessions", "1", "--jobs", "1"],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(res) == {"real", "sim"}
    assert set(res["sim"]) == set(mod.KEYS)
    assert all(len(v) == 1 for v in res["sim"].values())
    if res["real"]:
        assert set(res["real"]) == set(res["sim"]) and all(len(v) == 1 for v in res["real"].values())
    acc = res["sim"]["raw_accuracy"][0]
    assert 0.7 < acc < 0.995                          # a realistic subject, not a perfect one
    assert res["sim"]["error_first_0_5s"][0] > res["sim"]["error_later"][0]
    rev = res["sim"]["raw_accuracy_reverse"][0]       # trained on the second block, scored on the first
    assert 0.7 < rev < 0.995 and rev != acc
    assert res["sim"]["accuracy_block_swap"][0] == pytest.approx(abs(acc - rev), abs=2e-4)


def test_a_sim_subjects_figure_is_the_median_of_its_sessions():
    """Per key the median over sessions (unmeasurable ones skipped), the rest
    exposure summed; with an odd count a real session's value."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("sim_realism", os.path.join(ROOT, "benchmarks", "sim_realism.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sessions = []
    for i, acc in enumerate((0.80, 0.95, 0.90)):
        r = {k: float(i) for k in mod.KEYS}
        r["raw_accuracy"] = acc
        r["pre_log_dev"] = float("nan") if i == 1 else 0.2 + i
        r["accuracy_block_swap"] = (0.07, 0.01, 0.02)[i]
        r["_rest_onsets"], r["_rest_minutes"] = i, 0.3
        sessions.append(r)
    m = mod.subject_median(sessions)
    assert m["raw_accuracy"] == 0.90 and m["accuracy_block_swap"] == 0.02   # not the means 0.883 / 0.033
    assert m["pre_log_dev"] == pytest.approx(1.2)                         # median of the two measured
    assert m["_rest_onsets"] == 3 and m["_rest_minutes"] == pytest.approx(0.9)
    assert m["error_later"] == 1.0


def _rest_levels(subject, seed, prompted=False):
    """log RMS [rest repetition, channel] of the steady part of 8 rest
    repetitions (after the session's settling time), between grasps."""
    from hal_sim.emg import REST_SETTLE_S
    steps = [("rest", REST_SETTLE_S + 1.0)] + [("grasp", 1.0), ("rest", 3.0)] * 8
    sc = Scenario(steps, fs=FS)
    x = SimEMG(subject, sc, seed=seed, prompted=prompted).read(sc.samples).astype(float)
    out = []
    for a, (g, _) in zip(sc.starts[2::2], steps[2::2]):
        seg = x[a + FS:a + 3 * FS]
        out.append(np.log(seg.std(axis=0)))
    return np.array(out)


def test_rest_differs_between_rest_repetitions_like_3dc():
    """Each rest repetition relaxes differently (tone and electrode noise
    scale together): spread of the rest level between repetitions near the
    subject's measured-range value; the easy subject's rest stays put."""
    s = Subject.from_seed(3)
    lev = _rest_levels(s, seed=5)
    spread = np.std(lev.mean(axis=1))
    lv = MEASURED["rest_rep_level_log_sd"]
    assert lv["min"] <= s.rest_level_log_sd <= lv["max"]
    assert 0.4 * s.rest_level_log_sd <= spread <= 2.5 * s.rest_level_log_sd, (spread, s.rest_level_log_sd)
    easy = _rest_levels(Subject.from_seed(3).easy(), seed=5)
    assert np.std(easy.mean(axis=1)) < 0.03


def test_prepared_gesture_changes_the_rest_before_the_movement():
    """Between a prompt and the movement the rest takes the gesture's
    pre-state (the same each time): at once when the gesture was shown ahead
    (recordings), after PRE_DELAY_MS otherwise; the easy subject has none."""
    from hal_sim.emg import PRE_DELAY_MS
    s = Subject.from_seed(2)
    g = int(np.argmax(np.abs(s.pre_log).sum(axis=1)))
    sc = Scenario([("rest", 9.0), (config.CLASS_NAMES[g], 1.5)], fs=FS)
    on = sc.starts[1]
    n = int(0.8 * s.reaction_ms * 1e-3 * FS * np.exp(-2 * 0.25))       # inside the reaction time
    ratios = []
    for seed in range(20, 32):
        x = SimEMG(s, sc, seed=seed, prompted=True, preview=True).read(sc.samples).astype(float)
        ratios.append(np.log(x[on:on + n].std(axis=0) / x[on - 2 * FS:on].std(axis=0)))
    got = np.mean(ratios, axis=0)
    d = int(PRE_DELAY_MS * 1e-3 * FS)
    for seed in (20, 21):          # not shown ahead: the same samples until the prompt is perceived, then not
        a = SimEMG(s, sc, seed=seed, prompted=True).read(sc.samples)
        b = SimEMG(s, sc, seed=seed, prompted=True, preview=True).read(sc.samples)
        assert np.array_equal(a[:on], b[:on]) and not np.array_equal(a[on:on + d], b[on:on + d])
        assert np.array_equal(a[on:on + d], SimEMG(s.replace(pre_log=None), sc, seed=seed,
                                                   prompted=True).read(sc.samples)[on:on + d])
    # tone and noise both scale; mains and wander do not, so the change is a little smaller
    assert np.all(np.sign(got[np.abs(s.pre_log[g]) > 0.15]) == np.sign(s.pre_log[g][np.abs(s.pre_log[g]) > 0.15]))
    assert np.corrcoef(got, s.pre_log[g])[0, 1] > 0.8, (got, s.pre_log[g])
    assert np.all(np.abs(got - s.pre_log[g]) < 0.25)
    assert s.easy().pre_log is None


def test_a_hold_eases_off_and_its_pattern_wanders_like_3dc():
    """Late minus early part of 5-s holds (emg_stats' definition): effort
    eases off by about the subject's drawn mean, each channel wanders; the
    easy subject's holds stay level."""
    from emg_stats import DRIFT_EARLY_S, DRIFT_LATE_S
    def drifts(subject):
        steps = [("rest", 1.0)] + [("grasp", 5.0), ("rest", 1.0), ("open", 5.0), ("rest", 1.0)] * 6
        sc = Scenario(steps, fs=FS)
        x = SimEMG(subject, sc, seed=4).read(sc.samples).astype(float)
        out = []
        for a, (g, dur) in zip(sc.starts, steps):
            if g == "rest":
                continue
            t, r = emg_stats.window_rms(x[a:a + int(dur * FS)], FS)
            e = np.log(r[(t >= DRIFT_EARLY_S[0]) & (t < DRIFT_EARLY_S[1])]).mean(axis=0)
            late = np.log(r[(t >= DRIFT_LATE_S) & (t + 0.128 <= dur - 0.2)]).mean(axis=0)
            out.append(late - e)
        return np.array(out)
    s = Subject.from_seed(2)
    d = drifts(s)
    m = MEASURED["hold_drift_level_log_mean"]
    assert m["min"] - 0.1 <= d.mean() <= m["max"] + 0.1, d.mean()
    assert d.mean() < -0.1 and np.std(d - d.mean(axis=1, keepdims=True)) > 0.02
    easy = drifts(s.easy())
    assert abs(easy.mean()) < 0.08 and s.easy().drift_level_mean_per_s == 0
