"""benchmarks/refit.py's wrong-movement count: a decision that changes while the
App holds moves nothing and is counted as held, not as a wrong movement."""

import sys
from pathlib import Path

import numpy as np
import pytest

from host.recording import Recording
from trainer import export

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
import online_replay  # noqa: E402
import refit as bench  # noqa: E402

STANDIN = ROOT / "tests" / "standins" / "weights_plausible.py"


def _recording(mod, labels, seconds=1.0):
    """One single-gesture segment per label, mid-scale ADC plus small noise."""
    from device.model import load_model
    m = load_model(mod)
    n = int(seconds * m.fs)
    rng = np.random.default_rng(3)
    emg = ((m.adc_min + m.adc_max) // 2 + rng.normal(0, 30, (n * len(labels), m.channels))).astype(np.int64)
    return Recording(emg=emg, fs=m.fs, labels=np.repeat(labels, n), segment_starts=np.arange(len(labels)) * n,
                     segment_lengths=[n] * len(labels), segment_repetition=[0] * len(labels),
                     class_names=list(m.class_names), adc_min=m.adc_min, adc_max=m.adc_max)


def test_replay_reports_the_hold_of_every_window():
    mod = export.load_weights_module(STANDIN)
    from device import hand_config
    from device.model import load_model
    m = load_model(mod)
    flat = np.full((2 * m.fs, m.channels), (m.adc_min + m.adc_max) // 2, dtype=np.int64)
    held = []
    dec = online_replay.replay(m, hand_config, flat, m.fs, held=held)[2]
    assert len(held) == len(dec) > 0
    assert all(held)                # a flat input: the signal checks hold from the first window


@pytest.mark.parametrize("hold, moved, held", [
    ((0, 0, 0, 0, 0, 0), 2, 0),     # nothing held: both wrong starts move the hand
    ((0, 1, 1, 0, 0, 0), 1, 1),     # the first wrong start falls in a hold
    ((1, 1, 1, 1, 1, 1), 0, 2),     # held throughout: nothing moves
])
def test_wrong_starts_in_a_hold_count_as_held(monkeypatch, hold, moved, held):
    mod = export.load_weights_module(STANDIN)
    rec = _recording(mod, [1])
    dec = [0, 2, 2, 0, 3, 3]          # label 1: wrong starts at windows 1 and 4

    def fake(model, cfg, emg, fs, lead=None, held=None):
        held.extend(bool(h) for h in hold)
        n = len(dec)
        return [32.0 * (i + 1) for i in range(n)], list(dec), list(dec), [0.0] * n, [256] * n, [0] * n
    monkeypatch.setattr(online_replay, "replay", fake)
    got = bench.wrong_movements(mod, rec)
    assert got[:2] == (moved, held)
    assert got[2] == pytest.approx(1.0 / 60.0)


def _separation():
    import importlib.util
    spec = importlib.util.spec_from_file_location("misfit_separation", ROOT / "benchmarks" / "misfit_separation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("argv", [["--participants", "one"], ["--data", "/nonexistent/folder"]])
def test_separation_mistakes_are_one_line_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        _separation().main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("misfit_separation.py: ")


def test_separation_class_model_units():
    """1.0 is the largest training D; the class mean is 0; a far window is beyond; a window at
    another class's mean is nearer that class (`other` below 1)."""
    sep = _separation()
    rng = np.random.default_rng(5)
    za = rng.normal(0, 400, (60, 4)).astype(np.int64)
    zb = za + 4000
    g = np.repeat([0, 1, 2], 20)
    a, b = sep.ClassModel(za, g), sep.ClassModel(zb, g)
    assert a.train_in.max() == pytest.approx(1.0)
    assert a.diag(a.mu[None, :])[0] == 0
    v = a.values(np.vstack([a.mu, b.mu]), [b])
    assert v["diag"][1] > 1.0 and v["full"][1] > 1.0 and v["nn"][1] > 1.0
    assert v["other"][0] > 1.0 > v["other"][1]
