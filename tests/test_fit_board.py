"""`trainer fit --board NAME` (trainer/board_fit.py): the board's channels and
rate (resampling, with a warning), refusals in one line, the boards a module
runs on, `--out` needs `--force`, and a short report."""

import os
import re
from pathlib import Path

import numpy as np
import pytest

from device import config
from host.recording import Recording, load_recording, save_recording
from trainer import board_fit, cli

ROOT = Path(__file__).resolve().parent.parent
QUICK = ["--validation", "none", "--max-epochs", "5", "--no-calibration", "--model", "net", "--quiet"]


def _rec(fs=2000, n_ch=3, seconds=8, adc=(0, 4095), seed=0):
    """Two repetitions of rest/open/grasp with class-dependent amplitude."""
    rng = np.random.default_rng(seed)
    n = int(fs * seconds)
    seg = n // 6
    labels = np.repeat(np.array([0, 1, 2, 0, 1, 2]), seg)
    n = len(labels)
    amp = np.array([20, 200, 400])[labels][:, None] * (1 + np.arange(n_ch))[None, :] / n_ch
    mid = (adc[0] + adc[1] + 1) // 2
    x = np.clip(mid + rng.normal(0, 1, (n, n_ch)) * amp, adc[0], adc[1]).astype(
        np.int16 if adc[0] < 0 else np.uint16)
    return Recording(x, fs, labels.astype(np.int8), class_names=config.CLASS_NAMES[:3],
                     channel_names=["ch%02d" % (i + 1) for i in range(n_ch)], adc_min=adc[0], adc_max=adc[1])


@pytest.fixture(scope="module")
def recs(tmp_path_factory):
    d = tmp_path_factory.mktemp("recs")
    save_recording(d / "r2k.npz", _rec())
    save_recording(d / "r10ch.npz", _rec(fs=1000, n_ch=10))
    save_recording(d / "signed.npz", _rec(fs=1000, adc=(-32768, 32767)))
    return d


def _fit(capsys, *argv):
    status = cli.main(["fit", *map(str, argv)])
    out, err = capsys.readouterr()
    return status, out, err


def test_resample_keeps_the_signal_below_and_removes_it_above_the_new_nyquist():
    fs, n = 2000, 20000
    t = np.arange(n) / fs
    x = 2048 + 500 * np.sin(2 * np.pi * 80 * t) + 500 * np.sin(2 * np.pi * 700 * t)
    labels = (np.arange(n) >= n // 2).astype(np.int8)
    rec = Recording(np.round(x)[:, None].astype(np.uint16), fs, labels, class_names=("rest", "open"))
    q = board_fit.resample(rec, 1000)
    assert q.fs == 1000 and len(q.labels) == n // 2
    y = q.emg[:, 0].astype(float) - 2048
    spec = np.abs(np.fft.rfft(y[1000:9000] * np.hanning(8000)))
    f = np.fft.rfftfreq(8000, 1 / 1000)
    at = lambda hz: spec[np.argmin(np.abs(f - hz))]                          # noqa: E731
    assert 0.9 < at(80) / (np.abs(np.fft.rfft(500 * np.sin(2 * np.pi * 80 * np.arange(8000) / 1000)
                                               * np.hanning(8000)))).max() < 1.1
    assert at(300) < 0.02 * at(80)       # 700 Hz would alias to 300 Hz: filtered out
    # labels and segments follow the samples
    assert q.labels[: n // 4].max() == 0 and q.labels[n // 4 + 1:].min() == 1
    assert list(q.segment_starts) == [0, n // 4] and list(q.segment_lengths) == [n // 4, n // 4]


def test_fit_board_resamples_with_a_warning_and_says_where_it_runs(recs, tmp_path, capsys):
    out = tmp_path / "w.py"
    status, o, e = _fit(capsys, recs / "r2k.npz", "--board", "esp32", "--out", out, *QUICK)
    assert status == 0, e
    assert re.search(r"warning: .*r2k\.npz was recorded at 2000 Hz; resampled to 1000 Hz for --board esp32", e)
    assert "FS = 1000" in out.read_text()
    assert "fitted for esp32; runs on: esp32, esp32c3, feather-m4, sim" in o


def test_fit_without_board_names_the_boards(recs, tmp_path, capsys):
    status, o, e = _fit(capsys, recs / "r2k.npz", "--out", tmp_path / "w.py", *QUICK)
    assert status == 0, e
    line = [ln for ln in o.splitlines() if ln.startswith("runs on: ")][0]
    assert line.startswith("runs on: pico, pico2, pico2-riscv, sim (not esp32, esp32c3, feather-m4: "
                           "trained at 2000 Hz, the board samples at 1000 Hz")


@pytest.mark.parametrize("rec,extra,expect", [
    ("r10ch.npz", [], "--board pico reads 3 EMG channels, the fit would use all 10 channels"),
    ("r10ch.npz", ["--channels", "0,3"], "2 channels (--channels 0,3)"),
    ("signed.npz", ["--channels", "0,1,2"], "ADC counts 0..4095"),
])
def test_fit_board_refuses_what_the_board_cannot_run(recs, tmp_path, capsys, rec, extra, expect):
    out = tmp_path / "w.py"
    status, o, e = _fit(capsys, recs / rec, "--board", "pico", "--out", out, *extra, *QUICK)
    lines = [ln for ln in e.splitlines() if ln.strip()]
    assert status == 2 and len(lines) == 1 and expect in lines[0], e
    assert "Traceback" not in e and not out.exists()


def test_fit_board_hint_names_channels_to_pick(recs, tmp_path, capsys):
    status, o, e = _fit(capsys, recs / "r10ch.npz", "--board", "esp32", "--out", tmp_path / "w.py", *QUICK)
    assert status == 2 and "--channels auto:3" in e and "ch01" in e


def test_fit_board_with_three_of_ten_channels_fits(recs, tmp_path, capsys):
    out = tmp_path / "w.py"
    status, o, e = _fit(capsys, recs / "r10ch.npz", "--board", "sim", "--channels", "0,3,7", "--out", out,
                        *QUICK)
    assert status == 0, e
    assert "runs on: esp32, esp32c3, feather-m4, sim" in o and "warning" not in e


def test_fit_out_needs_force_to_overwrite(recs, tmp_path, capsys):
    out = tmp_path / "w.py"
    out.write_text("# mine\n")
    status, o, e = _fit(capsys, recs / "r2k.npz", "--out", out, *QUICK)
    assert status == 2 and "--force" in e and out.read_text() == "# mine\n"
    status, o, e = _fit(capsys, recs / "r2k.npz", "--out", out, "--force", *QUICK)
    assert status == 0 and "FORMAT = 'myohand-weights'" in out.read_text()


def test_fit_report_is_short(recs, tmp_path, capsys):
    status, o, e = _fit(capsys, recs / "r2k.npz", "--out", tmp_path / "w.py", *QUICK)
    assert status == 0
    lines = (o + e).splitlines()
    assert len(lines) <= 30, len(lines)
    assert max(len(ln) for ln in lines) <= 200


def test_calibration_text_is_one_short_line():
    from trainer.evaluate import calibration_text
    sc = {"rest_onsets_per_min": 1.0, "wrong_first": 0.1, "wrong_starts_per_movement": 0.2,
          "within_500ms": 0.5, "steady_correct": 0.9}
    c = {"vote_n": 9, "onset_k": 4, "conf_q14": [8192, 9830, 11469, 11469, 11469], "gate_mult": 3.0,
         "rest_gate_q4": [400, 410, 420], "model": "lda", "model_cv_cost": {"net": 16.1, "lda": 13.99},
         "cv": sc, "cv_cost": 13.99, "cv_defaults": sc, "cv_defaults_cost": 20.0, "cv_raw": sc,
         "cv_raw_cost": 60.0}
    t = calibration_text(c)
    assert len(t) <= 200 and "\n" not in t
    assert "VOTE_N 9" in t and "0.50-0.70" in t and "cv cost 13.99" in t and "defaults 20.00" in t


def test_board_fit_keeps_recordings_at_the_board_rate(recs, tmp_path):
    tr, te = board_fit.prepare([str(recs / "r2k.npz")], [], "pico", "all", str(tmp_path))
    assert tr == [str(recs / "r2k.npz")] and te == [] and not os.listdir(tmp_path)
    tr, te = board_fit.prepare([str(recs / "r2k.npz")], [str(recs / "r2k.npz")], "feather-m4", "all",
                               str(tmp_path))
    assert load_recording(tr[0]).fs == 1000 and load_recording(te[0]).fs == 1000
