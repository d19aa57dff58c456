"""trainer.recording: the project's recording format, the shared layout, strict loading."""

import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from host.recording import (FORMAT, FORMAT_VERSION, Recording, RecordingError, expand_paths,
                               load_recording, load_recordings, save_recording)

DATA_3DC = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "3dc"


def make_recording(n_per=300, seed=0, labels_seq=(0, 1, 2, 0, 1, 2), **kw):
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.array(labels_seq, dtype=np.int8), n_per)
    emg = rng.integers(0, 4096, size=(len(labels), 3)).astype(np.uint16)
    kw.setdefault("class_names", ["rest", "open", "grasp"])
    return Recording(emg, 2000.0, labels, **kw)


def arrays_of(rec):
    return {k: np.array(v) for k, v in rec.to_arrays().items()}


def write_npz(path, arrays):
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return str(path)


def test_round_trip_keeps_every_field(tmp_path):
    rec = make_recording(channel_names=["flexor", "extensor", "thumb"], gain=1000.0,
                         subject="s01", session="day1", extra={"notes": "hello"})
    p = save_recording(tmp_path / "r.npz", rec)
    back = load_recording(p)
    assert back.path == str(tmp_path / "r.npz")
    assert back.emg.dtype == np.uint16 and np.array_equal(back.emg, rec.emg)
    assert back.labels.dtype == np.int8 and np.array_equal(back.labels, rec.labels)
    assert back.sample_counter.dtype == np.uint32
    for name in ("segment_starts", "segment_lengths", "segment_repetition", "sample_counter"):
        assert np.array_equal(getattr(back, name), getattr(rec, name)), name
    for name in ("fs", "adc_bits", "adc_min", "adc_max", "gain", "subject", "session",
                 "channel_names", "class_names"):
        assert getattr(back, name) == getattr(rec, name), name
    assert back.extra == {"notes": "hello"}
    with np.load(p) as z:
        assert str(z["format"]) == FORMAT and int(z["format_version"]) == FORMAT_VERSION


def test_defaults_segments_are_label_runs_and_repetitions_count_occurrences():
    labels = np.array([0] * 5 + [1] * 4 + [-1] * 3 + [0] * 6 + [1] * 2, dtype=np.int8)
    rec = Recording(np.full((len(labels), 2), 2048, dtype=np.uint16), 1000, labels)
    assert rec.segment_starts.tolist() == [0, 5, 12, 18]
    assert rec.segment_lengths.tolist() == [5, 4, 6, 2]
    assert rec.segment_repetition.tolist() == [0, 0, 1, 1]
    assert rec.sample_counter.tolist() == list(range(len(labels)))
    assert (rec.adc_min, rec.adc_max, rec.adc_bits) == (0, 4095, 12)
    assert rec.channel_names == ("ch0", "ch1")


def test_signed_counts_are_stored_as_int16(tmp_path):
    emg = np.array([[-5, 7], [100, -32768], [32767, 0]], dtype=np.int64)
    rec = Recording(emg, 1000, np.zeros(3, dtype=np.int8), adc_min=-32768, adc_max=32767)
    assert rec.emg.dtype == np.int16
    back = load_recording(save_recording(tmp_path / "s.npz", rec))
    assert back.emg.dtype == np.int16 and back.emg.tolist() == emg.tolist()


def test_gaps_in_the_sample_counter_are_visible():
    rec = make_recording(n_per=10, sample_counter=np.r_[np.arange(30), np.arange(40, 70)])
    assert rec.gaps().tolist() == [30]
    wrap = (np.arange(60) + 2 ** 32 - 30) % 2 ** 32
    assert make_recording(n_per=10, sample_counter=wrap).gaps().tolist() == []


def test_save_is_atomic_and_overwrites(tmp_path):
    p = tmp_path / "r.npz"
    save_recording(p, make_recording(seed=1))
    save_recording(p, make_recording(seed=2))
    assert np.array_equal(load_recording(p).emg, make_recording(seed=2).emg)
    assert sorted(os.listdir(tmp_path)) == ["r.npz"]


def test_folders_expand_to_sorted_npz_files(tmp_path):
    for name in ("b.npz", "a.npz", "notes.txt"):
        if name.endswith(".npz"):
            save_recording(tmp_path / name, make_recording())
        else:
            (tmp_path / name).write_text("x")
    assert [os.path.basename(p) for p in expand_paths([tmp_path])] == ["a.npz", "b.npz"]
    assert [r.name for r in load_recordings(str(tmp_path))] == ["a.npz", "b.npz"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no .npz"):
        load_recordings([tmp_path / "empty"])
    with pytest.raises(RecordingError, match="no such file"):
        load_recordings([tmp_path / "missing.npz"])


def shared_layout(n=200, seed=0):
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.array([0, 1, 0, 1], dtype=np.int8), n // 4)
    return {
        "emg": rng.integers(-900, 900, size=(n, 4)).astype(np.int16),
        "labels": labels, "repetition": np.repeat(np.array([0, 0, 1, 1], dtype=np.int8), n // 4),
        "segment_starts": np.arange(0, n, n // 4, dtype=np.int32),
        "segment_lengths": np.full(4, n // 4, dtype=np.int32),
        "segment_repetition": np.array([0, 0, 1, 1], dtype=np.int8),
        "fs": np.array(1000.0, dtype=np.float32), "subject": np.array("P1"),
        "session": np.array("train"), "channel_names": np.array(["a", "b", "c", "d"]),
        "class_names": np.array(["rest", "open"]), "units": np.array("raw"),
    }


def test_shared_layout_loads_with_int16_range(tmp_path):
    rec = load_recording(write_npz(tmp_path / "p.npz", shared_layout()))
    assert (rec.adc_min, rec.adc_max) == (-32768, 32767)
    assert rec.fs == 1000.0 and rec.class_names == ("rest", "open")
    assert rec.segment_repetition.tolist() == [0, 0, 1, 1]
    assert rec.subject == "P1" and rec.session == "train"
    assert str(rec.extra["units"]) == "raw"


@pytest.mark.skipif(not (DATA_3DC / "p03_train.npz").is_file(), reason="3DC data absent")
def test_real_3dc_file_loads():
    rec = load_recording(DATA_3DC / "p03_train.npz")
    assert rec.n_channels == 10 and rec.fs == 1000.0
    assert (rec.adc_min, rec.adc_max) == (-32768, 32767)
    assert len(rec.segment_starts) == 20
    assert sorted(set(rec.segment_repetition.tolist())) == [0, 1, 2, 3]
    assert rec.class_names[0] == "rest" and len(rec.class_names) == 5
    assert rec.gaps().size == 0


def _corrupt(key, value):
    def f(a):
        a[key] = value
    return f


def _drop(key):
    def f(a):
        del a[key]
    return f


BAD_OWN = [
    ("missing key", _drop("sample_counter"), "missing key.*sample_counter"),
    ("unexpected key", _corrupt("extra_thing", np.array(1)), "unexpected key.*extra_thing"),
    ("float emg", _corrupt("emg", np.zeros((1800, 3), dtype=np.float32)), "int16 or uint16"),
    ("1-D emg", _corrupt("emg", np.zeros(1800, dtype=np.uint16)), "2-D"),
    ("short labels", _corrupt("labels", np.zeros(10, dtype=np.int8)), "labels.*shape"),
    ("int32 labels", _corrupt("labels", np.zeros(1800, dtype=np.int32)), "labels.*int8"),
    ("label out of range", _corrupt("labels", np.full(1800, 3, dtype=np.int8)), "label 3 at sample 0"),
    ("overlap", _corrupt("segment_starts", np.array([0, 250, 600, 900, 1200, 1500])), "overlap"),
    ("out of bounds", _corrupt("segment_lengths", np.array([300] * 5 + [301])), "outside the recording"),
    ("zero length", _corrupt("segment_lengths", np.array([300] * 5 + [0])), "length 0"),
    ("segment count", _corrupt("segment_repetition", np.zeros(4, dtype=np.int64)), "segment_repetition"),
    ("format", _corrupt("format", np.array("other-format")), "format 'other-format'"),
    ("version", _corrupt("format_version", np.array(2)), "format_version 2"),
    ("channel names", _corrupt("channel_names", np.array(["a", "b"])), "channel_names"),
    ("counter dtype", _corrupt("sample_counter", np.arange(1800, dtype=np.int64)), "sample_counter.*uint32"),
    ("counts above range", _corrupt("adc_max", np.array(1000)), "outside the ADC range"),
    ("fs", _corrupt("fs", np.array(-5.0)), "fs must be"),
    ("fs shape", _corrupt("fs", np.array([2000.0, 2000.0])), "'fs' must be a numeric scalar"),
    ("subject type", _corrupt("subject", np.array(3)), "'subject' must be a string"),
]


@pytest.mark.parametrize("name,mutate,message", BAD_OWN, ids=[b[0] for b in BAD_OWN])
def test_bad_own_format_is_refused_naming_file_and_problem(tmp_path, name, mutate, message):
    a = arrays_of(make_recording())
    mutate(a)
    p = write_npz(tmp_path / "bad.npz", a)
    with pytest.raises(RecordingError, match=message) as e:
        load_recording(p)
    assert str(p) in str(e.value)


BAD_SHARED = [
    ("missing segments", _drop("segment_lengths"), "missing key.*segment_lengths"),
    ("repetition mismatch", _corrupt("segment_repetition", np.array([0, 1, 1, 1], dtype=np.int8)),
     "segment 1: segment_repetition 1 but repetition"),
    ("int32 emg", _corrupt("emg", np.zeros((200, 4), dtype=np.int32)), "int16 or uint16"),
    ("unsorted segments", _corrupt("segment_starts", np.array([50, 0, 100, 150], dtype=np.int32)),
     "recording order"),
    ("class names", _corrupt("class_names", np.array(["rest"])), "label 1 .* outside 0..0"),
]


@pytest.mark.parametrize("name,mutate,message", BAD_SHARED, ids=[b[0] for b in BAD_SHARED])
def test_bad_shared_layout_is_refused(tmp_path, name, mutate, message):
    a = shared_layout()
    if name == "unsorted segments":
        del a["repetition"]
    mutate(a)
    p = write_npz(tmp_path / "bad.npz", a)
    with pytest.raises(RecordingError, match=message) as e:
        load_recording(p)
    assert str(p) in str(e.value)


def test_truncated_and_garbage_files_are_refused(tmp_path):
    good = save_recording(tmp_path / "good.npz", make_recording())
    data = Path(good).read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 100):
        p = tmp_path / ("cut%d.npz" % cut)
        p.write_bytes(data[:cut])
        with pytest.raises(RecordingError, match="unreadable|truncated") as e:
            load_recording(p)
        assert str(p) in str(e.value)
    g = tmp_path / "garbage.npz"
    g.write_bytes(b"not a zip file at all" * 10)
    with pytest.raises(RecordingError, match=str(g)):
        load_recording(g)
    # a member whose compressed bytes were damaged (CRC/zlib error on read)
    z = tmp_path / "crc.npz"
    raw = bytearray(data)
    with zipfile.ZipFile(good) as zf:
        info = zf.getinfo("emg.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 40
    for i in range(start, start + 64):
        raw[i] ^= 0xFF
    z.write_bytes(bytes(raw))
    with pytest.raises(RecordingError, match=str(z)):
        load_recording(z)


def test_constructor_refuses_inconsistent_data():
    with pytest.raises(RecordingError, match="labels must have shape"):
        Recording(np.zeros((10, 2), dtype=np.uint16), 1000, np.zeros(9, dtype=np.int8))
    with pytest.raises(RecordingError, match="outside the ADC range 0..4095"):
        Recording(np.full((10, 2), 5000), 1000, np.zeros(10, dtype=np.int8))
    with pytest.raises(RecordingError, match="both segment_starts and segment_lengths"):
        Recording(np.zeros((10, 2), dtype=np.uint16), 1000, np.zeros(10, dtype=np.int8),
                  segment_starts=[0])
    with pytest.raises(RecordingError, match="wider than 4 bits"):
        Recording(np.zeros((10, 2), dtype=np.uint16), 1000, np.zeros(10, dtype=np.int8),
                  adc_bits=4, adc_min=0, adc_max=4095)
