"""The front-end gain: a setting of the simulated board (hal_sim.emg), fitted
per subject (hal_sim.fitting), carried by recordings and weights (GAIN), and
the board of `python -m hal_sim` set to the weights' gain."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from device import config
from device import model as dmodel
from hal_sim import emg as emg_mod
from hal_sim import fitting
from hal_sim.__main__ import main as hal_sim_main
from hal_sim.emg import SimEMG
from hal_sim.recordings import simulate_recording
from hal_sim.scenario import Scenario
from hal_sim.subjects import named
from host.recording import Recording, load_recording, save_recording
from mpy import run_micropython
from trainer import cli, export

ROOT = Path(__file__).resolve().parent.parent
STRONG, WEAK = 7, 14        # seed 7 reaches the rail at 1000 in hal_sim's default session, 14 does not


def _read(subject, gain, seed=3, seconds=4.0):
    sc = Scenario((("rest", 1.0), ("grasp", seconds - 1.0)), fs=2000)
    return SimEMG(named(subject), sc, seed=seed, gain=gain).read(sc.samples).astype(np.int64)


# --- the simulated board ---
def test_counts_scale_with_the_gain_around_mid_rail():
    lo, hi = _read(WEAK, 500), _read(WEAK, 1000)
    assert hi.min() > 0 and hi.max() < 4095           # nothing clipped: the front end is linear
    assert np.abs((hi - 2048) - 2 * (lo - 2048)).max() <= 2     # rounding only
    assert np.std(hi - 2048) > 1.9 * np.std(lo - 2048)


def test_strong_subject_clips_at_2000_not_at_250():
    hi = fitting.fitting_recording(STRONG, gain=2000).emg
    assert ((hi == 4095) | (hi == 0)).mean() > 0.01
    lo = fitting.fitting_recording(STRONG, gain=250).emg
    assert lo.min() > 0 and lo.max() < 4095


@pytest.mark.parametrize("bad", [300, 0, -1000, 1000.5, True])
def test_gain_outside_the_board_steps_is_refused(bad):
    with pytest.raises(ValueError, match="not one of the board's steps 250, 500, 1000, 2000"):
        SimEMG(named(WEAK), gain=bad)


def test_recording_carries_the_gain_it_was_made_at(tmp_path):
    rec = simulate_recording(1001, subject=WEAK, reps=1, gain=500)
    assert rec.gain == 500
    save_recording(tmp_path / "r.npz", rec)
    assert load_recording(tmp_path / "r.npz").gain == 500
    assert simulate_recording(1001, subject=WEAK, reps=1).gain == emg_mod.GAIN == 1000


# --- fitting ---
def _synthetic(peak_sd, rest_sd, gain=250.0, fs=2000, seed=0):
    """Fitting-like recording: 2 s rest (noise rest_sd counts), 1 s grasp
    (noise peak_sd counts), 2 s rest, at `gain`."""
    rng = np.random.default_rng(seed)
    parts = [rng.normal(0, rest_sd, (2 * fs, 3)), rng.normal(0, peak_sd, (fs, 3)),
             rng.normal(0, rest_sd, (2 * fs, 3))]
    emg = np.clip(np.rint(2048 + np.concatenate(parts)), 0, 4095).astype(np.uint16)
    labels = np.r_[np.zeros(2 * fs), np.full(fs, 2), np.zeros(2 * fs)].astype(np.int8)
    return Recording(emg, fs, labels, segment_starts=[0, 2 * fs, 3 * fs],
                     segment_lengths=[2 * fs, fs, 2 * fs], segment_repetition=[0, 0, 0],
                     adc_bits=12, adc_min=0, adc_max=4095, gain=gain)


def test_rule_takes_the_largest_step_under_the_headroom():
    limit = fitting.HEADROOM_FRAC * 2048
    # p99.9 of N(0, s) is 3.29 s: at 250 the peak is 3.29 x 60 = 197 counts -> x8 (2000) 1579 fits
    fit = fitting.choose_gain(_synthetic(60, 3.0))
    assert fit.gain == 2000 and fit.peak_ok and fit.rest_ok
    assert fit.peak_counts.max() <= limit
    # twice as loud: 2000 would put it at 3160 counts, 1000 fits
    fit = fitting.choose_gain(_synthetic(120, 3.0))
    assert fit.gain == 1000 and fit.peak_counts.max() <= limit < 2 * fit.peak_counts.max()
    assert [g for g, _, _ in fit.steps] == list(emg_mod.GAIN_STEPS)


def test_rule_flags_a_rest_below_the_floor_and_a_peak_above_the_headroom():
    # peak 3.29 x 300 = 987 counts at 1000 keeps the headroom, rest (0.6 counts RMS) misses the floor
    fit = fitting.choose_gain(_synthetic(300, 0.5, gain=1000), steps=(500, 1000))
    assert fit.gain == 1000 and fit.peak_ok and not fit.rest_ok
    assert "below the 4-count floor" in fit.describe()
    # peak 1974 counts at 1000 (unclipped) is above the headroom at every step: the lowest
    fit = fitting.choose_gain(_synthetic(600, 2.0, gain=1000), steps=(1000, 2000))
    assert fit.gain == 1000 and not fit.peak_ok and "even the lowest step" in fit.describe()


def test_rule_refuses_unknown_gain_clipped_or_restless_recordings():
    with pytest.raises(fitting.FittingError, match="gain is unknown"):
        fitting.choose_gain(_synthetic(60, 3.0, gain=0.0))
    with pytest.raises(fitting.FittingError, match="reaches the ADC rail at gain 1000"):
        fitting.choose_gain(_synthetic(900, 3.0, gain=1000))
    rec = _synthetic(60, 3.0)
    rec.labels[:] = 2
    with pytest.raises(fitting.FittingError, match="no rest stretch"):
        fitting.choose_gain(rec)


def test_scaling_the_fitting_recording_predicts_the_board_at_another_step():
    """The rule scales a recording at 250 by step / 250: the same session made
    at 1000 measures what it predicts."""
    at250 = fitting.fitting_recording(WEAK, gain=250)
    at1000 = fitting.fitting_recording(WEAK, gain=1000)
    p250, r250 = fitting.measure(at250)
    p1000, r1000 = fitting.measure(at1000)
    assert np.allclose(4 * p250, p1000, rtol=0.02)
    assert np.allclose(4 * r250, r1000, rtol=0.02)


def test_fitting_uses_the_fitting_session_only():
    rec = fitting.fitting_recording(WEAK)
    assert rec.gain == fitting.FIT_RECORD_GAIN and rec.session == "fitting"
    steps, _ = fitting.fitting_steps()
    assert {g for g, _ in steps} == set(config.CLASS_NAMES)
    assert rec.n_samples == round(sum(s for _, s in steps) * rec.fs)


def test_a_strong_subject_gets_a_lower_gain_than_a_weak_one():
    strong, weak = fitting.fitted_gain(STRONG), fitting.fitted_gain(WEAK)
    assert strong.gain < weak.gain
    assert weak.gain >= 1000
    assert strong.peak_ok and strong.rest_ok and weak.peak_ok and weak.rest_ok


def test_world_board_defaults_to_the_shipped_weights_gain(monkeypatch):
    import device.trained.weights as shipped
    from hal_sim.world import World
    assert World().emg.gain == dmodel.load_model(shipped).gain
    monkeypatch.setattr(shipped, "GAIN", 250, raising=False)
    monkeypatch.setattr(shipped, "GAIN_CHECKSUM", dmodel.checksum_of(lambda n: 250, dmodel.GAIN_FIELDS),
                        raising=False)
    assert World().emg.gain == 250 and World(gain=2000).emg.gain == 2000
    monkeypatch.delattr(shipped, "GAIN")
    monkeypatch.delattr(shipped, "GAIN_CHECKSUM")
    assert World().emg.gain == 1000                  # weights written before the field: the paper's


def _hal_sim_json(argv, capsys):
    status = hal_sim_main(argv + ["--fast", "--json"])
    out, err = capsys.readouterr()
    assert status == 0, err
    return json.loads(out.strip().splitlines()[-1]), err


def test_strong_subject_at_its_fitted_gain_never_holds_on_the_rail(capsys):
    g = fitting.fitted_gain(STRONG).gain
    at_fit, _ = _hal_sim_json(["--subject", str(STRONG), "--gain", str(g)], capsys)
    at_1000, _ = _hal_sim_json(["--subject", str(STRONG), "--gain", "1000"], capsys)
    assert at_1000["hold_windows"] > 50 and at_1000["bad_reason"] == "rail"
    assert at_fit["hold_windows"] == 0 and at_fit["gain"] == g


def test_quality_run_limit_stays_inside_the_window_at_a_low_gain():
    """A channel so quiet (here: a recording at 250 with one channel's
    signal scaled to a fifth, rest about 1 count RMS) that its rest stays
    within device.safety.quality.FLAT_STEP of one level for most of a window: the
    fitted flat-run limit (training max x margin) would pass the window,
    which the weights format refuses (a fit at 500 of session 5's subject 4
    wrote 225 > 128), so the fit clamps it to the window."""
    from trainer import quality as tquality
    rec = simulate_recording(1001, subject=WEAK, reps=1, gain=250)
    mid = 2048
    rec.emg[:, 0] = mid + np.round((rec.emg[:, 0].astype(np.int64) - mid) / 5).astype(rec.emg.dtype)
    fields, report = tquality.fit_limits([rec], [0, 1, 2], 128, 64, rec.fs, 0, 4095)
    runs = [r["QUALITY_RUN_MAX"] for r in report["channels"]]
    assert runs[0]["train"] * runs[0]["margin"] > 128                 # the clamp is needed here
    assert all(0 < v <= 128 for v in fields["QUALITY_RUN_MAX"])
    assert fields["QUALITY_RUN_MAX"][0] == 128


# --- the weights say their gain ---
def _weights_at(tmp_path, gain, name="w_gain.py"):
    """The shipped weights re-exported with GAIN = gain (None: without the
    GAIN block, as written before the field)."""
    import device.trained.weights as shipped
    qm = export.from_module(shipped)
    fields = {k: v for k, v in qm.fields.items() if k not in ("GAIN", "GAIN_CHECKSUM")}
    if gain is not None:
        fields["GAIN"] = gain
        fields["GAIN_CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n], dmodel.GAIN_FIELDS)
    path = tmp_path / name
    export.write_weights_module(path, export.QuantModel(fields, qm.meta))
    return path


def test_weights_gain_field_loads_and_guards(tmp_path):
    old = _weights_at(tmp_path, None, "w_old.py")
    assert "GAIN" not in old.read_text()
    assert dmodel.load_model(export.load_weights_module(old)).gain == dmodel.LEGACY_GAIN == 1000
    path = _weights_at(tmp_path, 500)
    text = path.read_text()
    assert "\nGAIN = 500\n" in text
    assert dmodel.load_model(export.load_weights_module(path)).gain == 500
    assert export.from_module(export.load_weights_module(path)).fields["GAIN"] == 500
    edited = tmp_path / "edited.py"
    edited.write_text(text.replace("\nGAIN = 500\n", "\nGAIN = 1000\n"))
    with pytest.raises(dmodel.WeightsError, match="GAIN_CHECKSUM mismatch"):
        dmodel.load_model(export.load_weights_module(edited))
    half = tmp_path / "half.py"
    half.write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith("GAIN_CHECKSUM")) + "\n")
    with pytest.raises(dmodel.WeightsError, match="has GAIN but no GAIN_CHECKSUM"):
        dmodel.load_model(export.load_weights_module(half))


def test_weights_gain_loads_under_micropython(tmp_path):
    _weights_at(tmp_path, 2000, "w_mpy.py")
    _weights_at(tmp_path, None, "w_mpy_old.py")
    out = run_micropython("from device.model import load_model\nimport w_mpy, w_mpy_old\n"
                          "print(load_model(w_mpy).gain, load_model(w_mpy_old).gain)",
                          extra_path=[tmp_path])
    assert out.split() == ["2000", "1000"]


def _synth_at(seed, gain, reps=3):
    from test_trainer_cli import synth
    rec = synth(seed, reps=reps)
    rec.gain = float(gain)
    return rec


def test_fit_writes_the_recordings_gain(tmp_path, capsys):
    for i in (1, 2):
        save_recording(tmp_path / ("tr%d.npz" % i), _synth_at(i, 500, reps=2))
    out = tmp_path / "w.py"
    status = cli.main(["fit", str(tmp_path / "tr1.npz"), str(tmp_path / "tr2.npz"), "--channels", "0,1,2",
                       "--out", str(out), "--json", "--validation", "none", "--max-epochs", "20", "--quiet"])
    text, _ = capsys.readouterr()
    assert status == 0
    assert json.loads(text.strip().splitlines()[-1])["gain"] == 500
    assert dmodel.load_model(export.load_weights_module(out)).gain == 500


def test_fit_refuses_training_recordings_at_different_gains(tmp_path, capsys):
    save_recording(tmp_path / "a.npz", _synth_at(1, 500, reps=1))
    save_recording(tmp_path / "b.npz", _synth_at(2, 1000, reps=1))
    status = cli.main(["fit", str(tmp_path / "a.npz"), str(tmp_path / "b.npz"), "--out", str(tmp_path / "w.py")])
    _, err = capsys.readouterr()
    assert status == 2
    assert err.count("\n") == 1 and "disagree on the front-end gain" in err and "a.npz" in err
    assert not (tmp_path / "w.py").exists()


# --- python -m hal_sim runs its board at the weights' gain ---
def test_hal_sim_board_follows_the_weights_gain_and_warns_on_override(tmp_path, capsys):
    path = str(_weights_at(tmp_path, 500))
    r, err = _hal_sim_json(["--weights", path, "--seconds", "2"], capsys)
    assert r["gain"] == 500 and r["weights_gain"] == 500 and "warning" not in err
    r, err = _hal_sim_json(["--weights", path, "--seconds", "2", "--gain", "1000"], capsys)
    assert r["gain"] == 1000
    assert [ln for ln in err.splitlines() if "warning" in ln] == [
        "python -m hal_sim: warning: --gain 1000 but the weights were trained at gain 500: "
        "the classifier sees the signal scaled x2"]
    r, err = _hal_sim_json(["--weights", str(_weights_at(tmp_path, None, "w_old.py")), "--seconds", "2"],
                           capsys)                            # written before the field: 1000
    assert r["gain"] == 1000 and r["weights_gain"] == 1000 and "warning" not in err


@pytest.mark.parametrize("argv, msg", [
    (["--gain", "300"], "--gain must be one of 250, 500, 1000, 2000"),
    (["--gain", "big"], "--gain: invalid int value"),
    (["--gain", "500", "--replay", __file__], "--gain sets the simulated board's front end"),
])
def test_hal_sim_bad_gain_is_one_line_exit_2(argv, msg, capsys):
    status = hal_sim_main(argv + ["--fast"])
    out, err = capsys.readouterr()
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and msg in err


def test_defaults_record_at_the_default_subjects_fitted_gain(tmp_path, monkeypatch):
    from trainer import defaults
    seen = {}
    monkeypatch.setattr(defaults.recordings, "main", lambda argv: seen.setdefault("argv", argv))
    monkeypatch.setattr(defaults.fit, "run_fit", lambda *a, **k: {
        "test_accuracy_device": 0, "test_accuracy_float": 0, "test_accuracy_lda": 0, "checksum": "0"})
    defaults.regenerate(tmp_path / "rec", tmp_path, quiet=True)
    argv = seen["argv"]
    want = fitting.fitted_gain(defaults.DEFAULT_SUBJECT).gain
    assert argv[argv.index("--gain") + 1] == str(want)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
