"""Proportional speed end to end: the speed block a fit writes, old modules
without it, and the commanded speed against a known force level (hal_sim
elicitations at several efforts replayed through the device App)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from device import hand_config as hc
from device import model as dmodel
from device.hand.control import SPEED_MAX_Q8
import device.trained.weights as shipped
from hal_sim import recordings
from hal_sim.subjects import DEFAULT_SUBJECT
from trainer import calibrate, export

ROOT = Path(__file__).resolve().parent.parent
GRASP = 2


def _bench():
    spec = importlib.util.spec_from_file_location("online_replay", ROOT / "benchmarks" / "online_replay.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _with_speed(tmp_path, levels):
    qm = export.with_speed(export.from_module(shipped), levels)
    p = tmp_path / "w.py"
    export.write_weights_module(p, qm)
    return export.load_weights_module(p)


def test_speed_block_round_trips_and_old_modules_still_load(tmp_path):
    levels = (300, (300, 4000, 3000, 2000, 2500))
    mod = _with_speed(tmp_path, levels)
    m = dmodel.load_model(mod)
    assert m.speed == levels
    assert dmodel.load_model(shipped).speed is None or hasattr(shipped, "SPEED_CHECKSUM")
    txt = (tmp_path / "w.py").read_text()
    (tmp_path / "bad.py").write_text(txt.replace("SPEED_REST_Q4 = 300", "SPEED_REST_Q4 = 301"))
    with pytest.raises(dmodel.WeightsError, match="SPEED_CHECKSUM mismatch"):
        dmodel.load_model(export.load_weights_module(tmp_path / "bad.py"))
    (tmp_path / "half.py").write_text("\n".join(ln for ln in txt.splitlines()
                                                if not ln.startswith("SPEED_CHECKSUM")) + "\n")
    with pytest.raises(dmodel.WeightsError, match="no SPEED_CHECKSUM"):
        dmodel.load_model(export.load_weights_module(tmp_path / "half.py"))
    # a module without the block loads and runs at constant speed
    plain = export.with_speed(export.from_module(shipped), None)
    export.write_weights_module(tmp_path / "plain.py", plain)
    assert dmodel.load_model(export.load_weights_module(tmp_path / "plain.py")).speed is None


def test_onset_block_round_trips(tmp_path):
    qm = export.with_onset(export.from_module(shipped), 2 * 16384)
    export.write_weights_module(tmp_path / "o.py", qm)
    assert dmodel.load_model(export.load_weights_module(tmp_path / "o.py")).onset_q14 == 2 * 16384
    txt = (tmp_path / "o.py").read_text().replace("ONSET_Q14 = 32768", "ONSET_Q14 = 32769")
    (tmp_path / "o2.py").write_text(txt)
    with pytest.raises(dmodel.WeightsError, match="ONSET_CHECKSUM mismatch"):
        dmodel.load_model(export.load_weights_module(tmp_path / "o2.py"))


def test_commanded_speed_follows_a_known_force_level(tmp_path):
    """Calibrate the speed levels on a simulated training session (the
    subject's own efforts), then replay grasps at 0.5, 1.0 and 1.6 x the
    pattern through the App: the commanded speed rises with the force, is
    near the configured speed at the typical effort, and never leaves the
    floor..ceiling range."""
    m0 = dmodel.load_model(shipped)
    train = recordings.simulate_recording(recordings.TRAIN_SEED_BASE + 1, subject=DEFAULT_SUBJECT,
                                          gain=m0.gain)
    rest = list(m0.class_names).index(hc.REST_NAME)
    levels = calibrate.speed_levels_of([train], list(m0.electrodes), m0.window, m0.hop,
                                       len(m0.class_names), rest)
    assert levels[0] < min(v for c, v in enumerate(levels[1]) if c != rest)
    model = dmodel.load_model(_with_speed(tmp_path, levels))
    efforts = (0.5, 1.0, 1.6)
    steps = []
    for _ in efforts:
        steps += [("rest", 2.0), ("grasp", 3.0)]
    steps.append(("rest", 1.0))
    test = recordings.simulate_recording(recordings.TEST_SEED_BASE + 7, subject=DEFAULT_SUBJECT,
                                         gain=m0.gain, steps=(steps, [0] * len(steps)), effort=efforts)
    b = _bench()
    t, raw, dec, trav, speed, level = b.replay(model, hc, test.emg[:, list(model.electrodes)], model.fs)
    t, dec, speed = np.array(t), np.array(dec), np.array(speed)
    got = []
    for s0, n in zip(test.segment_starts, test.segment_lengths):
        if test.labels[s0] != GRASP:
            continue
        a, e = 1000.0 * s0 / test.fs, 1000.0 * (s0 + n) / test.fs
        sel = (t >= a + 500.0) & (t <= e) & (dec == GRASP)
        assert sel.sum() > 20, "the grasp was decided for %d windows" % sel.sum()
        got.append(float(np.mean(speed[sel])))
    lo = hc.PROP_MIN_PCT * 256 // 100
    assert got[0] < got[1] < got[2], got
    assert 0.6 * 256 <= got[1] <= 1.5 * 256, got          # the typical effort: about the configured speed
    assert lo <= min(speed[dec == GRASP]) and max(speed) <= SPEED_MAX_Q8
    assert got[2] >= 1.2 * got[1] and got[0] <= 0.8 * got[1], got
    # proportional off: the same replay moves at the configured speed throughout
    _, _, dec2, _, speed2, _ = b.replay(model, hc.Config(PROPORTIONAL=0), test.emg[:, list(model.electrodes)],
                                        model.fs)
    assert set(speed2) == {256}
