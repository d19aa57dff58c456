"""hal_sim recordings (simulated sessions in the trainer's format) and replay."""

import os

import numpy as np
import pytest

from device import config
from hal_sim import recordings
from hal_sim.replay import ReplayEMG, ReplayError, open_replay
from hal_sim.session import load_weights
from host.recording import Recording, load_recording, save_recording

SHARED_3DC = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "datasets", "3dc")


@pytest.fixture(scope="module")
def rec():
    return recordings.simulate_recording(2001, reps=1, hold_s=1.0, rest_s=0.5)


@pytest.fixture(scope="module")
def model():
    return load_weights()


def test_simulated_recording_is_labelled_by_the_prompts(rec):
    steps, reps = recordings.session_steps(2001, reps=1, hold_s=1.0, rest_s=0.5)
    assert rec.fs == config.FS_HZ and rec.n_channels == 3
    assert rec.adc_min == 0 and rec.adc_max == 4095 and rec.adc_bits == 12 and rec.gain == 1000
    assert len(rec.segment_starts) == len(steps)
    for (name, sec), s, n in zip(steps, rec.segment_starts, rec.segment_lengths):
        assert n == round(sec * rec.fs)
        assert set(np.unique(rec.labels[s:s + n])) == {rec.class_names.index(name)}
    # every active gesture once per repetition, in a seeded order
    active = [n for n, _ in steps if n != "rest"]
    assert sorted(active) == sorted(config.CLASS_NAMES[1:])
    assert recordings.session_steps(2002, reps=3)[0] != recordings.session_steps(2001, reps=3)[0]
    # contraction segments carry more EMG than rest
    x = rec.emg.astype(float)
    rms = {}
    for s, n in zip(rec.segment_starts, rec.segment_lengths):      # second half: settled
        rms.setdefault(int(rec.labels[s]), []).append(x[s + n // 2:s + n].std(axis=0).max())
    assert min(min(rms[g]) for g in range(1, 5)) > 5 * max(rms[0])


def test_recordings_cli_writes_loadable_sets(tmp_path):
    assert recordings.main(["--out", str(tmp_path), "--train-sessions", "1", "--test-sessions", "1",
                            "--reps", "1", "--hold", "0.5", "--rest", "0.3"]) == 0
    train = sorted((tmp_path / "train").iterdir())
    test = sorted((tmp_path / "test").iterdir())
    assert len(train) == 1 and len(test) == 1
    a, b = load_recording(train[0]), load_recording(test[0])
    assert a.session != b.session and a.subject == b.subject
    assert not np.array_equal(a.emg[:1000], b.emg[:1000])


def test_replay_gives_back_the_recorded_counts(rec, model, tmp_path):
    p = tmp_path / "r.npz"
    save_recording(p, rec)
    src = open_replay(str(p), model)
    x = np.concatenate([src.read(64) for _ in range(rec.n_samples // 64)])
    assert np.array_equal(x, rec.emg[:len(x)].astype(np.int32))
    assert src.gesture_at(int(rec.segment_starts[1]) + 5) == int(rec.labels[rec.segment_starts[1] + 5])
    assert [g for _, g in src.transitions] == [int(rec.labels[s]) for s in rec.segment_starts]
    with pytest.raises(ReplayError, match="past the end"):
        src.read(10 ** 6)
    with pytest.raises(ReplayError, match="set_gesture"):
        src.set_gesture("grasp")


def _rec(emg, fs=2000.0, **kw):
    n = len(emg)
    return Recording(emg, fs, np.zeros(n, dtype=np.int8), **kw)


def test_replay_refuses_mismatches_by_name(model):
    x = np.full((1000, 3), 2048, dtype=np.uint16)
    with pytest.raises(ReplayError, match="1000 Hz but the weights need 2000 Hz"):
        ReplayEMG(_rec(x, fs=1000.0), model.class_names, fs=model.fs)
    four = np.full((1000, 4), 2048, dtype=np.uint16)
    with pytest.raises(ReplayError, match="4 channels but the weights need 3"):
        ReplayEMG(_rec(four), model.class_names, n_channels=3)
    ok = ReplayEMG(_rec(four, channel_names=["a", "b", "c", "d"]), model.class_names,
                   channels=["d", "1", "a"], n_channels=3)
    assert ok.channel_names == ("d", "b", "a")
    with pytest.raises(ReplayError, match="no channel 'z'"):
        ReplayEMG(_rec(four), model.class_names, channels=["z"])
    signed = np.zeros((1000, 3), dtype=np.int16)
    signed[5, 1] = -300
    with pytest.raises(ReplayError, match="--replay-offset 2048"):
        ReplayEMG(_rec(signed), model.class_names, adc_min=0, adc_max=4095)
    shifted = ReplayEMG(_rec(signed), model.class_names, offset=2048, adc_min=0, adc_max=4095)
    assert shifted.read(10)[5, 1] == 2048 - 300


def test_replay_maps_classes_by_name(model):
    x = np.full((400, 3), 2048, dtype=np.uint16)
    lab = np.array([0] * 100 + [1] * 100 + [2] * 200, dtype=np.int8)
    r = Recording(x, 2000.0, lab, class_names=["rest", "wrist_flexion", "grasp"])
    src = ReplayEMG(r, model.class_names)
    assert src.gesture_at(50) == 0
    assert src.gesture_at(150) == -1                       # not a class of the model
    assert src.gesture_at(300) == model.class_names.index("grasp")
    assert src.unmapped == ["wrist_flexion"]


def test_shared_3dc_file_is_refused_clearly(model):
    p = os.path.join(SHARED_3DC, "p01_train.npz")
    if not os.path.exists(p):
        pytest.skip("shared 3DC data not present")
    with pytest.raises(ReplayError, match="1000 Hz but the weights need 2000 Hz"):
        open_replay(p, model)                         # electrodes from the weights, then the rate
    with pytest.raises(ReplayError, match="2 channels but the weights need 3"):
        open_replay(p, model, channels=["0", "4"])
