"""`trainer fit` / `trainer eval` end to end on small generated recordings (and on
the shared 3DC data when present)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from device import config
from device import model as dmodel
from mpy import run_micropython
from trainer import bench, cli, export, features
from host.recording import Recording, load_recording, save_recording

ROOT = Path(__file__).resolve().parent.parent
DATA_3DC = ROOT.parent / "shared" / "datasets" / "3dc"
FAST = ["--max-epochs", "60", "--trim-ms", "50", "--quiet"]

# per class: noise std (counts) on channels 0..2 and a smoothing length (changes WL / MAD)
# (close enough that the classes overlap: accuracy well below 100%)
PATTERN = {0: ((40, 40, 40), 1), 1: ((52, 44, 42), 1), 2: ((44, 52, 42), 2),
           3: ((42, 44, 52), 1), 4: ((50, 50, 42), 2)}


def synth(seed, reps=3, seg=1000, fs=2000, channels=5):
    """Recording with `reps` cycles through the five classes; channels >= 3 carry
    the same noise for every class (uninformative)."""
    rng = np.random.default_rng(seed)
    parts, labels, starts, reps_of = [], [], [], []
    for r in range(reps):
        for c in range(5):
            std, smooth = PATTERN[c]
            x = rng.normal(0, 1, size=(seg + smooth, channels))
            x = np.cumsum(x, axis=0)
            x = (x[smooth:] - x[:-smooth]) / np.sqrt(smooth)
            scale = np.r_[std, np.full(channels - 3, 45.0)] * rng.uniform(0.85, 1.15, channels)
            starts.append(len(labels))
            parts.append(np.clip(np.round(2048 + x * scale), 0, 4095))
            labels += [c] * seg
            reps_of.append(r)
    emg = np.concatenate(parts).astype(np.uint16)
    return Recording(emg, fs, np.array(labels, dtype=np.int8), segment_starts=starts,
                     segment_lengths=[seg] * len(starts), segment_repetition=reps_of,
                     class_names=config.CLASS_NAMES, adc_min=0, adc_max=4095, adc_bits=12,
                     subject="synth", session="s%d" % seed)


# MicroPython: stream 3-channel frames (stdin) through the device Classifier
# loaded from weights module %s; print the class of every window
STREAM = """
import sys
from device.model import load_model
from device.dsp.pipeline import Classifier
import %s as w
clf = Classifier(load_model(w))
vals = [int(v) for v in sys.stdin.read().split()]
res = []
for i in range(0, len(vals), 3):
    clf.ring.push_frame(vals[i:i + 3])
    k = clf.step()
    if k >= 0:
        res.append(k)
print(' '.join(str(k) for k in res))
"""


def run_cli(argv, capsys):
    status = cli.main(argv)
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    train, test = d / "train.npz", d / "test.npz"
    save_recording(train, synth(1))
    save_recording(test, synth(2, reps=2))
    return d, train, test


@pytest.fixture(scope="module")
def fitted(data):
    d, train, test = data
    out = d / "w.py"
    plot = d / "cm.png"
    import io
    from contextlib import redirect_stderr, redirect_stdout
    buf = io.StringIO()
    with redirect_stdout(buf), redirect_stderr(io.StringIO()):
        status = cli.main(["fit", str(train), "--test", str(test), "--channels", "0,1,2",
                           "--out", str(out), "--json", "--plot", str(plot)] + FAST)
    assert status == 0
    text = buf.getvalue()
    return out, plot, text, json.loads(text.strip().splitlines()[-1])


def test_fit_prints_report_and_json_last(fitted):
    out, plot, text, r = fitted
    for key in ("test_accuracy_float", "test_accuracy_device", "test_accuracy_lda", "agreement",
                "channels", "epochs", "fit_seconds", "test_balanced_accuracy_device",
                "test_recall_device", "n_train", "n_test"):
        assert key in r, key
    assert r["channels"] == [0, 1, 2]
    assert 0.7 < r["test_accuracy_device"] < 1 and r["test_accuracy_lda"] > 0.7
    assert abs(r["test_accuracy_float"] - r["test_accuracy_device"]) <= 0.02
    assert r["agreement"] >= 0.97
    assert r["n_test"] == 2 * 5 * ((1000 - 128) // 64 + 1)       # every test window
    assert set(r["test_recall_device"]) == set(config.CLASS_NAMES)
    assert "confusion (device net" in text and "recall" in text
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = dmodel.load_model(export.load_weights_module(out))
    assert (m.channels, m.fs, m.window, m.hop, m.electrodes) == (3, 2000, 128, 64, (0, 1, 2))
    assert m.class_names == tuple(config.CLASS_NAMES)
    assert r["checksum"] == "0x%08x" % m.checksum


def test_two_fits_write_identical_modules(data, fitted, tmp_path):
    d, train, test = data
    again = tmp_path / "again.py"
    proc = subprocess.run([sys.executable, "-m", "trainer.cli", "fit", str(train), "--test", str(test),
                           "--channels", "0,1,2", "--out", str(again)] + FAST,
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert again.read_bytes() == fitted[0].read_bytes()


def test_eval_matches_fit(data, fitted, capsys):
    d, train, test = data
    status, out, _ = run_cli(["eval", str(fitted[0]), str(test), "--json"], capsys)
    assert status == 0
    r = json.loads(out.strip().splitlines()[-1])
    assert r["test_accuracy_device"] == fitted[3]["test_accuracy_device"]
    assert r["test_confusion_device"] == fitted[3]["test_confusion_device"]
    assert r["n_test"] == fitted[3]["n_test"]


def test_module_on_micropython_predicts_like_the_emulation(data, fitted):
    """Stream test frames through the device Classifier under real MicroPython."""
    out = fitted[0]
    rec = synth(2, reps=1)
    frames = rec.emg[:2500, [0, 1, 2]].astype(int)
    got = run_micropython(STREAM % out.stem, stdin=" ".join(map(str, frames.ravel().tolist())),
                          extra_path=[out.parent]).split()
    qm = export.from_module(export.load_weights_module(out))
    starts = np.arange(0, len(frames) - 128 + 1, 64)
    f = features.extract(frames, starts, 128, "td3", 0, 4095, qm.fields["FEATURE_PARAMS"])
    want, _ = qm.predict(f)
    assert [int(k) for k in got] == want.tolist()


def test_fit_without_test_scores_the_held_out_repetition(data, tmp_path, capsys):
    d, train, _ = data
    status, out, _ = run_cli(["fit", str(train), "--channels", "0,1,2", "--out",
                              str(tmp_path / "w.py"), "--json", "--validation", "last"] + FAST, capsys)
    assert status == 0
    r = json.loads(out.strip().splitlines()[-1])
    assert r["test_accuracy_device"] is None and r["evaluated_on"] == "validation"
    assert r["validation"].startswith("last repetition")
    assert r["n_evaluated"] == 5 * ((1000 - 128) // 64 + 1)    # every window of repetition 2
    assert 0.6 < r["validation_accuracy_device"] < 1
    assert abs(r["validation_accuracy_float"] - r["validation_accuracy_device"]) <= 0.03
    status, out, _ = run_cli(["fit", str(train), "--channels", "0,1,2", "--out",
                              str(tmp_path / "w.py"), "--force", "--json", "--validation", "none"] + FAST, capsys)
    r = json.loads(out.strip().splitlines()[-1])
    assert status == 0 and r["evaluated_on"] == "train" and r["epochs"] == 60


def test_auto_channels_picks_the_informative_ones(data, tmp_path, capsys):
    d, train, test = data
    status, out, _ = run_cli(["fit", str(train), "--test", str(test), "--channels", "auto:3",
                              "--out", str(tmp_path / "w.py"), "--json"] + FAST, capsys)
    assert status == 0
    r = json.loads(out.strip().splitlines()[-1])
    assert r["channels"] == [0, 1, 2]
    sel = r["channel_selection"]
    assert [s["channel"] for s in sel["steps"]] and "LDA" in sel["method"]
    assert len(sel["steps"]) == 3


def test_bad_inputs_exit_2_with_a_clear_message(data, tmp_path, capsys):
    d, train, test = data
    w = str(tmp_path / "w.py")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(train.read_bytes()[:5000])
    status, _, err = run_cli(["fit", str(cut), "--out", w] + FAST, capsys)
    assert status == 2 and str(cut) in err and "truncated" in err
    other = tmp_path / "fs1000.npz"
    r = synth(3)
    r.fs = 1000.0
    save_recording(other, r)
    status, _, err = run_cli(["fit", str(train), "--test", str(other), "--out", w] + FAST, capsys)
    assert status == 2 and "fs" in err and str(other) in err
    status, _, err = run_cli(["fit", str(train), "--channels", "0,9", "--out", w] + FAST, capsys)
    assert status == 2 and "index 9 outside 0..4" in err
    status, _, err = run_cli(["fit", str(train), "--channels", "auto:0", "--out", w] + FAST, capsys)
    assert status == 2 and "auto:0" in err
    assert not Path(w).exists()


def test_eval_refuses_data_for_another_configuration(data, fitted, tmp_path, capsys):
    r = synth(4, reps=1)
    r.fs = 1000.0
    p = tmp_path / "slow.npz"
    save_recording(p, r)
    status, _, err = run_cli(["eval", str(fitted[0]), str(p)], capsys)
    assert status == 2 and "1000 Hz" in err and "2000 Hz" in err
    bad = tmp_path / "bad.py"
    bad.write_text(fitted[0].read_text().replace("HOP = 64", "HOP = 32"))
    status, _, err = run_cli(["eval", str(bad), str(data[2])], capsys)
    assert status == 2 and "checksum" in err


def test_bench_skips_cleanly_without_data(tmp_path, capsys):
    assert bench.main(["--data", str(tmp_path / "none")]) == 0
    assert "skipped" in capsys.readouterr().out


@pytest.mark.skipif(not (DATA_3DC / "p03_test.npz").is_file(), reason="3DC data absent")
def test_3dc_done_when_command(tmp_path, capsys):
    out = tmp_path / "w.py"
    status, text, _ = run_cli(["fit", str(DATA_3DC / "p03_train.npz"), "--test",
                               str(DATA_3DC / "p03_test.npz"), "--channels", "0,3,7",
                               "--out", str(out), "--json", "--quiet"], capsys)
    assert status == 0
    r = json.loads(text.strip().splitlines()[-1])
    assert r["channels"] == [0, 3, 7] and r["fs"] == 1000.0
    assert r["n_test"] > 1400
    assert r["test_accuracy_device"] > 0.8 and r["test_accuracy_lda"] > 0.8
    assert abs(r["test_accuracy_float"] - r["test_accuracy_device"]) < 0.01
    m = dmodel.load_model(export.load_weights_module(out))
    assert (m.channels, m.fs, m.adc_min, m.adc_max, m.electrodes) == (3, 1000, -32768, 32767, (0, 3, 7))
    # the device under MicroPython agrees with the emulation on real signals
    rec = load_recording(DATA_3DC / "p03_test.npz")
    frames = rec.emg[:3000, [0, 3, 7]].astype(int)
    got = run_micropython(STREAM % "w", stdin=" ".join(map(str, frames.ravel().tolist())),
                          extra_path=[tmp_path]).split()
    qm = export.from_module(export.load_weights_module(out))
    f = features.extract(frames, np.arange(0, 3000 - 128 + 1, 64), 128, "td3", -32768, 32767,
                         qm.fields["FEATURE_PARAMS"])
    assert [int(k) for k in got] == qm.predict(f)[0].tolist()
