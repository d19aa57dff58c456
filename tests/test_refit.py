"""`trainer refit`: a shifted session re-fitted from a short recording, the
short "refit" recording protocol, and the command's one-line errors."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hal_sim.changes import Changes
from hal_sim.recordings import simulate_recording
from host import prompts
from host.recording import Recording, save_recording
from trainer import cli, export, fit, refit, windows
from trainer.evaluate import extract
from trainer.recording import load_recordings

ROOT = Path(__file__).resolve().parent.parent
SUBJECT = 1
SHIFT_MM = 20.0          # every electrode where its neighbour was (hal_sim.changes.SPACING_MM)
REPS, HOLD_S, REST_S = prompts.PROTOCOLS["refit"]


def short_session(seed, changes=None, **kw):
    """A recording made with `trainer record --protocol refit`'s numbers."""
    return simulate_recording(seed, subject=SUBJECT, reps=REPS, hold_s=HOLD_S, rest_s=REST_S,
                              changes=changes, **kw)


def accuracy(weights, rec_path):
    qm = export.from_module(export.load_weights_module(weights))
    rec = load_recordings([rec_path])[0]
    f = qm.fields
    win = windows.cut(rec, f["WINDOW"], f["HOP"])
    x = extract([rec], win, list(f["ELECTRODES"]), f["WINDOW"], f["FEATURES"], f["FEATURE_PARAMS"],
                f["ADC_MIN"], f["ADC_MAX"])
    return float(np.mean(qm.predict(x)[0] == win.labels))


@pytest.fixture(scope="module")
def shifted(tmp_path_factory):
    """Yesterday's weights (a 3-repetition session), today's shifted donning:
    a short refit recording and a test session of the same donning."""
    d = tmp_path_factory.mktemp("refit")
    ch = Changes(shift_mm=SHIFT_MM)
    p = {name: str(d / (name + ".npz")) for name in ("old", "same", "test", "short")}
    save_recording(p["old"], simulate_recording(1001, subject=SUBJECT, reps=3))
    save_recording(p["same"], simulate_recording(2001, subject=SUBJECT, reps=2, donning=1001))
    save_recording(p["test"], simulate_recording(2001, subject=SUBJECT, reps=2, changes=ch, donning=3001))
    save_recording(p["short"], short_session(3001, ch))
    p["old_w"] = str(d / "old.py")
    fit.run_fit([p["old"]], (), p["old_w"], model_kind="net", calibrate=False)
    p["dir"] = d
    return p


@pytest.fixture(scope="module")
def refitted(shifted):
    """(result, path) of the default re-fit of yesterday's weights on the shifted short recording."""
    out = str(shifted["dir"] / "new.py")
    return refit.run_refit(shifted["old_w"], shifted["short"], out), out


@pytest.fixture(scope="module")
def refitted_prompt_labels(shifted):
    """The same re-fit with the network fitted to the prompt's labels (no
    pre-onset windows called rest): on this fixture its calibration picks the
    evidence onset, which the default's does not."""
    out = str(shifted["dir"] / "new_prompt.py")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(refit, "model_labels", lambda ts: ts.y)
        return refit.run_refit(shifted["old_w"], shifted["short"], out), out


def test_refit_recovers_most_of_a_shifted_session(shifted, refitted):
    p = shifted
    r, out = refitted
    same = accuracy(p["old_w"], p["same"])
    none = accuracy(p["old_w"], p["test"])
    new = accuracy(out, p["test"])
    renorm = str(p["dir"] / "renorm.py")
    refit.run_refit(p["old_w"], p["short"], renorm, kind="renorm", calibrate=False)
    assert r["recording_s"] <= 30.0
    assert same - none > 0.2                       # the shift hurts
    assert new - none >= 0.75 * (same - none)      # the re-fit gets most of it back
    assert new > accuracy(renorm, p["test"])       # more than renormalising the old network
    mod = export.load_weights_module(out)
    from device import model as dmodel
    m = dmodel.load_model(mod)
    assert m.quality is not None and mod.VOTE_N > 0 and len(mod.CONF_MIN_Q14) == 5
    # the signal limits are today's, from the short recording
    from trainer import quality as tquality
    short = load_recordings([p["short"]])[0]
    limits, _ = tquality.fit_limits([refit.split_halves(short)], list(m.electrodes), m.window, m.hop,
                                    short.fs, m.adc_min, m.adc_max)
    assert mod.QUALITY_LEVEL_Q4 == limits["QUALITY_LEVEL_Q4"]
    assert mod.QUALITY_DIFF_MIN == limits["QUALITY_DIFF_MIN"]


@pytest.mark.parametrize("which", ["refitted", "refitted_prompt_labels"])
def test_refit_writes_the_control_its_calibration_chose(which, request):
    """Every control block `trainer fit` writes, as the calibration priced it
    (the prompt-label fixture's calibration picks the evidence onset: before,
    the module went without ONSET_Q14 and SPEED, and the board ran another control)."""
    from device import model as dmodel
    r, out = request.getfixturevalue(which)
    c = r["calibration"]
    mod = export.load_weights_module(out)
    m = dmodel.load_model(mod)                     # the device's validation
    assert (mod.VOTE_N, mod.ONSET_K) == (c["vote_n"], c["onset_k"])
    assert tuple(mod.CONF_MIN_Q14) == tuple(c["conf_q14"])
    assert tuple(mod.REST_GATE_Q4) == tuple(c["rest_gate_q4"])
    if which == "refitted_prompt_labels":
        assert c["onset_q14"] > 0, "the fixture no longer exercises the evidence onset"
    assert getattr(mod, "ONSET_Q14", 0) == c["onset_q14"] == m.onset_q14
    rest_q4, levels_q4 = c["speed_levels_q4"]
    assert m.speed is not None
    assert (mod.SPEED_REST_Q4, tuple(mod.SPEED_LEVEL_Q4)) == (rest_q4, tuple(levels_q4))
    head = Path(out).read_text()
    assert "ONSET_Q14 %d" % c["onset_q14"] in head and "speed levels" in head


def _rejected(mod, rec):
    """(windows the App found a bad signal in, windows) over every segment of
    `rec` replayed through the device App from a fresh start (quality, then plausibility)."""
    import importlib.util
    from device import hand_config
    from device import model as dmodel
    from device.app import App
    spec = importlib.util.spec_from_file_location("online_replay", ROOT / "benchmarks" / "online_replay.py")
    replay = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(replay)
    m = dmodel.load_model(mod)
    chs = list(m.electrodes)
    verdicts = []
    for s0, n in zip(rec.segment_starts.tolist(), rec.segment_lengths.tolist()):
        hal = replay.ReplayHAL(rec.emg[s0:s0 + n][:, chs], rec.fs, m.adc_min, m.adc_max, m.hop)
        app = App(hal, model=m, cfg=hand_config)
        judge = app._bad_signal

        def judged(judge=judge):
            verdicts.append(judge())
            return verdicts[-1]
        app._bad_signal = judged
        app.start()
        while app.step() or not hal.done or app.clf.ring.ready():
            pass
    return sum(v >= 0 for v in verdicts), len(verdicts)


def test_refit_plausibility_is_fitted_on_the_new_recording_only(shifted, refitted):
    """The PLAUS block is the one `trainer fit`'s step fits on the new short
    recording (its two halves) for the new network, not yesterday's; the App
    with it accepts every window of that recording."""
    from device import model as dmodel
    from device import model_plausible as dmp
    from trainer import plausible as tplausible
    r, out = refitted
    mod = export.load_weights_module(out)
    m = dmodel.load_model(mod)
    assert m.plausible is not None and len(m.conf_floor_q14) == len(m.class_names)
    assert min(m.conf_floor_q14[1:]) > 0
    short = load_recordings([shifted["short"]])[0]
    bare = export.with_plausible(export.from_module(mod), None)
    block, _ = tplausible.fit_block([refit.split_halves(short)], list(m.electrodes), bare.fields)
    assert (tuple(mod.PLAUS), mod.PLAUS_CHECKSUM) == (tuple(block["PLAUS"]), block["PLAUS_CHECKSUM"])
    assert r["plausibility"]["windows"] > 0
    old = export.load_weights_module(shifted["old_w"])
    parts = [dict(dmp.unpack(w.PLAUS, w.CHANNELS, w.N_IN, w.N_OUT)) for w in (old, mod)]
    for name in ("PLAUS_ACT_MAX_Q4", "PLAUS_MU", "PLAUS_DIST_MAX"):
        assert tuple(parts[0][name]) != tuple(parts[1][name]), name       # today's envelopes
    bad, n = _rejected(mod, short)
    assert n > 500 and bad == 0


def test_refit_on_the_sim_against_a_fresh_fit(shifted):
    """In the simulator one repetition trains nearly as well as three (its
    repetitions barely differ), so the old weights add little there: the
    re-fit stays within a few points of a fresh fit on the same 29 s (on 3DC,
    `benchmarks/refit.py`, it is ahead)."""
    p = shifted
    out = str(p["dir"] / "new2.py")
    refit.run_refit(p["old_w"], p["short"], out, calibrate=False)
    mod = export.load_weights_module(out)
    assert hasattr(mod, "PLAUS") and not hasattr(mod, "ONSET_Q14") and not hasattr(mod, "SPEED_LEVEL_Q4")
    split = str(p["dir"] / "split.npz")
    save_recording(split, refit.split_halves(load_recordings([p["short"]])[0]))
    fresh = str(p["dir"] / "fresh.py")
    fit.run_fit([split], (), fresh, calibrate=False)
    assert accuracy(out, p["test"]) >= accuracy(fresh, p["test"]) - 0.05


def test_dequantize_round_trips():
    mod = export.load_weights_module(ROOT / "device" / "trained" / "weights.py")
    qm = export.from_module(mod)
    layers, mean, std = refit.dequantize(qm)
    again = export.quantize(*layers, mean, std, qm.meta)
    for name in ("OFF", "MUL", "W1", "B1", "W2", "B2", "F1", "F2"):
        assert again.fields[name] == qm.fields[name], name


def test_joined_network_sums_the_logits():
    from trainer import model
    rng = np.random.default_rng(1)
    a = (rng.normal(size=(4, 3)), rng.normal(size=4), rng.normal(size=(2, 4)), rng.normal(size=2))
    b = (rng.normal(size=(2, 3)), rng.normal(size=2), rng.normal(size=(2, 2)), rng.normal(size=2))
    z = rng.normal(size=(7, 3))
    j = refit.joined(a, b)
    assert np.allclose(model.forward_numpy(j, z), model.forward_numpy(a, z) + model.forward_numpy(b, z))


def test_split_halves_makes_two_groups_that_no_window_spans():
    rec = short_session(3002)
    sp = refit.split_halves(rec)
    assert len(sp.segment_starts) == 2 * len(rec.segment_starts)
    assert sorted(set(sp.segment_repetition.tolist())) == [0, 1]
    win = windows.cut(sp, 128, 64)
    for s, n in zip(sp.segment_starts.tolist(), sp.segment_lengths.tolist()):
        inside = (win.starts >= s) & (win.starts < s + n)
        assert np.all(win.starts[inside] + 128 <= s + n)
    # the cut is a counter gap: the second half starts a new run
    assert len(sp.gaps()) >= len(rec.gaps()) + len(rec.segment_starts)


def test_refit_protocol_records_every_gesture_once_in_30_s():
    from trainer.record import _protocol, make_plan
    import argparse
    a = argparse.Namespace(protocol="refit", reps=None, seconds=None, rest_seconds=None)
    _protocol(a)
    assert (a.reps, a.seconds, a.rest_seconds) == prompts.PROTOCOLS["refit"]
    classes = ["rest", "open", "grasp", "wrist_cw", "wrist_ccw"]
    plan = make_plan(classes[1:], a.reps, a.seconds, a.rest_seconds, 2000, classes,
                     prompts.direct_count(4))
    assert sum(s.n for s in plan) / 2000 <= 30.0
    assert sorted(s.name for s in plan if s.name != "rest") == sorted(classes[1:])
    b = argparse.Namespace(protocol="refit", reps=2, seconds=None, rest_seconds=None)
    _protocol(b)
    assert b.reps == 2                              # what the user gives wins
    c = argparse.Namespace(protocol="full", reps=None, seconds=None, rest_seconds=None)
    _protocol(c)
    assert (c.reps, c.seconds, c.rest_seconds) == (5, 3.0, None)
    # what it records is what refit accepts
    from device import model as dmodel
    m = dmodel.load_model(export.load_weights_module(ROOT / "device" / "trained" / "weights.py"))
    refit.check_recording(short_session(3003), m)


# --- the command's mistakes: one line, exit 2 ---
@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    d = tmp_path_factory.mktemp("refit_bad")
    good = short_session(3004)
    save_recording(d / "good.npz", good)
    (d / "old.py").write_text((ROOT / "device" / "trained" / "weights.py").read_text())
    (d / "notweights.py").write_text("X = 1\n")

    def variant(name, **kw):
        a = dict(emg=good.emg, fs=good.fs, labels=good.labels, segment_starts=good.segment_starts,
                 segment_lengths=good.segment_lengths, segment_repetition=good.segment_repetition,
                 channel_names=good.channel_names, class_names=good.class_names, adc_min=good.adc_min,
                 adc_max=good.adc_max, gain=good.gain)
        a.update(kw)
        save_recording(d / name, Recording(**a))

    variant("two_channels.npz", emg=good.emg[:, :2], channel_names=good.channel_names[:2])
    variant("rate.npz", fs=1000.0)
    variant("classes.npz", class_names=("rest", "open", "grasp", "flex", "ext"))
    n = int(1.0 * good.fs)                               # 1 s per segment
    variant("short.npz", segment_lengths=np.minimum(good.segment_lengths, n))
    lab = good.labels.copy()
    lab[lab == 2] = 0                                   # no grasp
    variant("no_grasp.npz", labels=lab)
    return d


@pytest.mark.parametrize("argv, words", [
    (["{d}/good.npz", "{d}/old.py"], "weights module"),                 # swapped
    (["{d}/notweights.py", "{d}/good.npz"], "OLD_WEIGHTS"),
    (["{d}/old.py", "{d}/two_channels.npz"], "channels"),
    (["{d}/old.py", "{d}/rate.npz"], "Hz"),
    (["{d}/old.py", "{d}/classes.npz"], "classes"),
    (["{d}/old.py", "{d}/short.npz"], "too short"),
    (["{d}/old.py", "{d}/no_grasp.npz"], "grasp 0.0 s"),
    (["{d}/old.py", "{d}/missing.npz"], "no such file"),
    (["{d}/old.py", "{d}/good.npz", "--out", "{d}/old.py", "--force"], "OLD_WEIGHTS"),
    (["{d}/old.py", "{d}/good.npz", "--out", "{d}/good.npz"], ".py"),
])
def test_refit_mistakes_are_one_line_exit_2(bad, capsys, argv, words):
    argv = [a.format(d=bad) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(bad / "new.py")]
    status = cli.main(["refit"] + argv)
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("trainer refit: error:"), err
    assert words in err, err
    assert "Traceback" not in err
    assert not (bad / "new.py").exists()


def test_refit_refuses_to_overwrite_without_force(bad, capsys):
    out = bad / "exists.py"
    out.write_text("# mine\n")
    status = cli.main(["refit", str(bad / "old.py"), str(bad / "good.npz"), "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 2 and "--force" in err and err.count("\n") == 1
    assert out.read_text() == "# mine\n"


def test_refit_command_writes_a_module_the_device_loads(bad, tmp_path):
    out = tmp_path / "new.py"
    proc = subprocess.run([sys.executable, "-m", "trainer.cli", "refit", str(bad / "old.py"),
                           str(bad / "good.npz"), "--out", str(out), "--json"],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import json
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["out"] == str(out) and r["recording_s"] <= 30.0
    from device import model as dmodel
    m = dmodel.load_model(export.load_weights_module(out))
    assert m.class_names == dmodel.load_model(export.load_weights_module(bad / "old.py")).class_names


def test_record_protocol_must_be_known(tmp_path, capsys):
    status = cli.main(["record", "--port", "/dev/null-nothing", "--out", str(tmp_path / "r.npz"),
                       "--protocol", "bogus"])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "bogus" in err
