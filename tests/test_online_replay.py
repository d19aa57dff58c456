"""benchmarks/online_replay.py on a synthetic folder of train/test pairs (no 3DC
needed): the JSON shape, test files never fitted on, the three controls, and the
LDA-through-the-network path of trainer fit."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from trainer import export, lda
from trainer.recording import Recording, save_recording

ROOT = Path(__file__).resolve().parent.parent
CLASSES = ("rest", "open", "grasp", "wrist_flexion", "wrist_extension")
# per-class amplitude (counts) of each of 3 channels
AMP = np.array([[20, 20, 20], [300, 40, 60], [60, 300, 80], [60, 80, 300], [250, 250, 40]])


def _bench():
    spec = importlib.util.spec_from_file_location("online_replay", ROOT / "benchmarks" / "online_replay.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _recording(seed, reps=3, seconds=1.5, fs=1000):
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    emg, labels, starts, lengths, rep = [], [], [], [], []
    pos = 0
    for r in range(reps):
        for c in range(len(CLASSES)):
            ramp = np.minimum(1.0, np.arange(n) / (0.15 * fs))[:, None]
            level = AMP[0] + (AMP[c] - AMP[0]) * ramp * rng.uniform(0.8, 1.2)
            emg.append(np.round(rng.standard_normal((n, 3)) * level).astype(np.int16))
            labels.append(np.full(n, c, dtype=np.int8))
            starts.append(pos), lengths.append(n), rep.append(r)
            pos += n
    return Recording(np.concatenate(emg), fs, np.concatenate(labels), starts, lengths, rep,
                     channel_names=["a", "b", "c"], class_names=list(CLASSES),
                     adc_min=-32768, adc_max=32767, adc_bits=16)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("pairs")
    save_recording(d / "s01_train.npz", _recording(1))
    save_recording(d / "s01_test.npz", _recording(2, reps=2))
    return d


def test_replay_benchmark_json_shape_and_controls(folder, capsys, monkeypatch):
    b = _bench()
    monkeypatch.setattr(b, "CACHE", folder / "cache")
    seen = []
    real = b.load_recordings

    def spy(paths):
        seen.extend(str(p) for p in paths)
        return real(paths)
    monkeypatch.setattr(b, "load_recordings", spy)
    out = {}
    for control in b.CONTROLS:
        assert b.main(["--data", str(folder), "--channels", "0,1,2", "--control", control, "--json"]) == 0
        out[control] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    j = out["calibrated"]
    assert set(j) >= {"pooled", "participants", "channels", "minutes_rest"}
    assert j["channels"] == [0, 1, 2] and j["participants"][0]["name"] == "s01"
    keys = ("rest_onsets_per_min", "rest_travel_deg_per_min", "wrong_first", "within_300ms",
            "within_500ms", "median_time_to_correct_ms", "steady_correct", "window_accuracy",
            "false_starts_per_min", "wrong_starts")
    for k in keys:
        assert k in j["pooled"] and k in j["participants"][0]
    assert j["minutes_rest"] == pytest.approx(2 * 1.5 / 60)
    # the benchmark scores only the test file (the train file: the fit and the rest lead, load_recording)
    assert all(p.endswith("_test.npz") for p in seen)
    # an easy synthetic user: the calibrated hand does what the labels say
    assert j["pooled"]["window_accuracy"] > 0.9 and j["pooled"]["steady_correct"] > 0.9
    # the same network under every control: identical raw window accuracy
    acc = {c: out[c]["pooled"]["window_accuracy"] for c in out}
    assert acc["raw"] == acc["defaults"] == acc["calibrated"]
    assert j["participants"][0]["calibration"]["model"] in ("net", "lda")
    # the board's durations by default (64 / 32 samples at this folder's 1000 Hz)
    for k in ("window_ms", "hop_ms", "never_correct_segments", "speed_error", "rest_onsets",
              "rest_onsets_ci_per_min"):
        assert k in j["pooled"], k
    assert (j["window_ms"], j["hop_ms"]) == (64.0, 32.0) == (j["pooled"]["window_ms"], j["pooled"]["hop_ms"])
    assert j["participants"][0]["window"] == 64 and j["participants"][0]["hop"] == 32
    # proportional speed on: the fit wrote a speed block and the speed was scored
    assert j["pooled"]["proportional"] and j["pooled"]["speed_segments"] > 0
    assert 0 <= j["pooled"]["speed_error"] < 1.0
    lv = j["participants"][0]["calibration"]["speed_levels_q4"]
    assert lv[0] < min(lv[1][1:])


def test_recording_timescale_keeps_the_config_window(folder, capsys, monkeypatch):
    b = _bench()
    monkeypatch.setattr(b, "CACHE", folder / "cache")
    assert b.window_hop(1000.0, "board") == (64, 32) and b.window_hop(2000.0, "board") == (128, 64)
    assert b.window_hop(1000.0, "recording") == (128, 64)
    assert b.main(["--data", str(folder), "--channels", "0,1,2", "--timescale", "recording", "--json"]) == 0
    out = capsys.readouterr().out
    j = json.loads(out.strip().splitlines()[-1])
    assert (j["window_ms"], j["hop_ms"]) == (128.0, 64.0) and "128-sample windows" in out


def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys):
    b = _bench()
    with pytest.raises(SystemExit) as e:
        b.main(["--data", str(tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no *_train.npz" in err[0]
    with pytest.raises(SystemExit) as e:
        b.main(["--data", str(tmp_path), "--participants", "x-"])
    assert e.value.code == 2


def test_lda_through_the_integer_network_keeps_its_decisions():
    rng = np.random.default_rng(3)
    k, f = 5, 9
    means = rng.normal(0, 2, (k, f))
    y = rng.integers(0, k, 6000)
    z = np.clip(means[y] + rng.normal(0, 1, (6000, f)), -7.9, 7.9)
    m = lda.LDA().fit(z, y, k)
    w1, b1, w2, b2 = lda.as_network(m, z)
    assert w1.shape == (k, f) and w2.shape == (k, k)
    # float: argmax identical (tanh is monotonic)
    h = np.tanh(z @ w1.T + b1) @ w2.T + b2
    np.testing.assert_array_equal(np.argmax(h, axis=1), m.predict(z))
    # integer device arithmetic on features whose log2 transform gives these z
    meta = dict(n_channels=3, fs=1000, window=128, hop=64, adc_min=0, adc_max=4095,
                feature_set="td3", feature_params=(0, 40, 40), transform="linear",
                class_names=CLASSES, u_max=np.full(f, 20000))
    u = np.round(10000 + 1000 * z).astype(np.int64)
    qm = export.quantize(w1, b1, w2, b2, np.full(f, 10000.0), np.full(f, 1000.0), meta)
    pred, _ = qm.predict(u)
    assert np.mean(pred == m.predict(z)) >= 0.995


def test_training_trim_can_keep_onsets_and_drop_ends():
    from trainer import windows
    rec = _recording(4, reps=1, seconds=1.0)
    both = windows.cut(rec, 128, 64, trim_ms=250.0)
    ends = windows.cut(rec, 128, 64, trim_ms=0.0, trim_end_ms=250.0)
    full = windows.cut(rec, 128, 64)
    assert len(both) < len(ends) < len(full)
    assert ends.starts[0] == 0 and both.starts[0] >= 250
    first = ends.starts[ends.segment == 0]
    assert first.min() == 0 and first.max() + 128 <= 1000 - 250 < first.max() + 128 + 64


def test_a_rest_lead_arms_the_hand_before_a_segment_that_starts_contracting(folder, monkeypatch):
    # The motion authority moves nothing after a start until one rest window: a
    # segment replayed from a bare fresh start mid-contraction never moves the
    # hand, whatever the decisions say. With the user's training rest fed first
    # (the default), it moves, and the scored windows keep the same times.
    from device import hand_config
    from device.model import load_model
    from trainer.recording import load_recordings
    b = _bench()
    monkeypatch.setattr(b, "CACHE", folder / "cache")
    wpath, _ = b.fit_cached(str(folder / "s01_train.npz"), "0,1,2", True, "", 64, 32)
    model = load_model(export.load_weights_module(wpath))
    rec = load_recordings([folder / "s01_test.npz"])[0]
    grasp = CLASSES.index("grasp")
    s0 = next(s for s in rec.segment_starts if rec.labels[s] == grasp) + 300   # 0.3 s in: contracting
    seg = rec.emg[s0:s0 + 1000]
    lead = b.rest_lead(load_recordings([folder / "s01_train.npz"])[0], [0, 1, 2], model.hop, b.LEAD_MS)
    assert lead is not None and len(lead) == 480 and len(lead) % model.hop == 0
    t0, raw0, dec0, trav0 = b.replay(model, hand_config, seg, 1000, None)[:4]
    t1, raw1, dec1, trav1 = b.replay(model, hand_config, seg, 1000, lead)[:4]
    assert t0 == t1 and t0[0] == 64.0
    assert grasp in dec0 and grasp in dec1          # the decisions are made either way
    assert sum(trav0) == 0.0 < sum(trav1)          # only the armed hand moves
