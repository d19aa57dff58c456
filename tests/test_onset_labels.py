"""trainer.onset_labels: movement windows before the user's EMG onset are
fitted as rest; the rest of every label stays."""

import os
import tempfile

import numpy as np

from host.recording import Recording, save_recording
from trainer import fit, fit_model, onset_labels, windows

FS = 1000
WINDOW, HOP = 128, 64
REST, GRASP = 0, 1


def recording(delay_ms, noise=40, held=2000, seed=0, start_high=False):
    """A rest segment (2 s) then a grasp segment (3 s) whose EMG starts
    `delay_ms` after its prompt (or, start_high, already contracted)."""
    rng = np.random.default_rng(seed)
    n_rest, n_mov = 2 * FS, 3 * FS
    emg = rng.normal(0, noise, size=(n_rest + n_mov, 2))
    amp = np.full(n_mov, float(held))
    if not start_high:
        amp[:delay_ms * FS // 1000] = noise
    emg[n_rest:] = rng.normal(0, 1, size=(n_mov, 2)) * amp[:, None]
    labels = np.r_[np.full(n_rest, REST), np.full(n_mov, GRASP)]
    return Recording(np.clip(emg, -32768, 32767).astype(np.int16), FS, labels,
                     class_names=["rest", "grasp"], adc_min=-32768, adc_max=32767)


def relabel(rec):
    win = windows.cut(rec, WINDOW, HOP)
    return win, onset_labels.from_emg_onset([rec], win, [0, 1], WINDOW, REST)


def test_windows_before_the_emg_onset_are_rest():
    rec = recording(delay_ms=600)
    win, y = relabel(rec)
    mov = win.labels == GRASP
    end_ms = 1000.0 * (win.starts + WINDOW - 2 * FS) / FS
    called_rest = mov & (y == REST)
    # every movement window that holds only the user's rest EMG (ends before 600 ms) ...
    assert np.all(y[mov & (end_ms <= 600)] == REST)
    # ... and none that reaches well into the contraction
    assert np.all(y[mov & (end_ms > 600 + WINDOW)] == GRASP)
    assert called_rest.sum() >= 600 // HOP - 1
    assert np.all(y[~mov] == REST)                 # rest stays rest


def test_a_segment_that_starts_contracted_keeps_its_labels():
    win, y = relabel(recording(delay_ms=600, start_high=True))
    assert np.array_equal(y, win.labels)


def test_no_rest_windows_keeps_every_label():
    rec = recording(delay_ms=600)
    win = windows.cut(rec, WINDOW, HOP)
    only_mov = windows.Windows(win.starts[win.labels == GRASP], win.labels[win.labels == GRASP],
                               win.segment[win.labels == GRASP], win.repetition[win.labels == GRASP],
                               win.recording[win.labels == GRASP], WINDOW, HOP)
    y = onset_labels.from_emg_onset([rec], only_mov, [0, 1], WINDOW, REST)
    assert np.array_equal(y, only_mov.labels)


def test_trainer_fit_fits_its_model_to_the_onset_labels_and_keeps_the_prompts_elsewhere(monkeypatch):
    # run_fit's TrainSet carries the onset labels as y_model; the model steps read
    # fit_y, the scores y (the prompt's). Recorded here at fit_model.build.
    seen = []
    real = fit_model.build

    def spy(ts, *a, **kw):
        seen.append(ts)
        return real(ts, *a, **kw)
    monkeypatch.setattr(fit_model, "build", spy)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "r.npz")
        save_recording(path, recording(delay_ms=600))
        fit.run_fit([path], channels="all", window=WINDOW, hop=HOP, calibrate=False, validation="none",
                    max_epochs=5, model_kind="net")
        ts = seen[-1]
        assert ts.y_model is not None
        changed = ts.fit_y != ts.y
        assert changed.any() and np.all(ts.fit_y[changed] == REST) and np.all(ts.y[changed] == GRASP)
        seen.clear()
        fit.run_fit([path], channels="all", window=WINDOW, hop=HOP, calibrate=False, validation="none",
                    max_epochs=5, model_kind="net", onset_labels=False)
        assert seen[-1].y_model is None and np.array_equal(seen[-1].fit_y, seen[-1].y)
