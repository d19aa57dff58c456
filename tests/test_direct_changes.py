"""Direct gesture -> gesture changes: the prompted protocol (host.prompts,
hal_sim.recordings, trainer record's plan), the online scores of segments
replayed on from the one before (trainer.online), the calibration's continuous
replay (trainer.calibrate, equal to the device's Gate + Smoother over the whole
stream) and a calibrated module on a simulated direct-change stretch."""

import numpy as np
import pytest

from device import config
from device import model as dmodel
from device.hand.control import Smoother
from device.hand.gate import Gate
from hal_sim import recordings, session
from hal_sim.scenario import Scenario
from hal_sim.world import World
from host import prompts
from trainer import calibrate, online

REST = config.CLASS_NAMES[config.REST]


# --- the protocol ---

def test_chains_join_the_asked_number_of_gestures_to_the_one_before():
    g = ["a", "b", "c", "d"]
    assert prompts.chains(g, 0) == [["a"], ["b"], ["c"], ["d"]]
    assert prompts.chains(g, 1) == [["a", "b"], ["c"], ["d"]]
    assert prompts.chains(g, 2) == [["a", "b"], ["c", "d"]]
    assert prompts.chains(g, 3) == [["a", "b", "c", "d"]]
    assert prompts.chains(g) == prompts.chains(g, prompts.DIRECT)
    assert prompts.chains(["a", "b"]) == [["a", "b"]]          # the default capped at n - 1
    assert prompts.chains(["a"]) == [["a"]]
    for bad in (-1, 4, 1.5, True):
        with pytest.raises(ValueError, match="direct changes per repetition must be 0..3"):
            prompts.chains(g, bad)


def _old_session_steps(seed, reps, hold_s, rest_s, class_names=config.CLASS_NAMES):
    # the protocol before direct changes were prompted (rest before every gesture)
    rng = np.random.default_rng(np.random.SeedSequence([0x7EC, int(seed)]))
    active = [c for c in class_names if c != class_names[config.REST]]
    steps, rep_of = [], []
    for r in range(reps):
        for i in rng.permutation(len(active)):
            steps += [(class_names[config.REST], rest_s), (active[i], hold_s)]
            rep_of += [r, r]
    return steps + [(class_names[config.REST], rest_s)], rep_of + [reps - 1]


def test_simulated_sessions_prompt_direct_changes_and_direct_0_is_the_old_protocol():
    steps, rep_of = recordings.session_steps(1001, reps=3, hold_s=2.0, rest_s=1.0)
    names = [n for n, _ in steps]
    direct = [(a, b) for a, b in zip(names[:-1], names[1:]) if REST not in (a, b)]
    assert len(direct) == 3 * prompts.DIRECT and all(a != b for a, b in direct)
    for r in range(3):          # every gesture once per repetition, the first one from rest
        mine = [n for n, k in zip(names, rep_of) if k == r]
        assert sorted(n for n in mine if n != REST) == sorted(config.CLASS_NAMES[1:])
        assert mine[0] == REST
    assert names[-1] == REST and len(rep_of) == len(steps)
    assert recordings.session_steps(1001, reps=3, hold_s=2.0, rest_s=1.0, direct=0) == \
        _old_session_steps(1001, 3, 2.0, 1.0)


def test_trainer_record_plan_shuffles_so_direct_changes_differ():
    from trainer.record import make_plan
    classes = [REST, "open", "grasp", "wrist_cw", "wrist_ccw"]
    plan = make_plan(classes[1:], 4, 1.0, 0.5, 1000, classes, 2)
    labels = [s.label for s in plan]
    pairs = {(a, b) for a, b in zip(labels[:-1], labels[1:]) if a and b}
    # 8 direct changes, 7 different ones (one order for every repetition would give 2)
    assert len(pairs) == 7 and labels.count(0) == 4 * 2 + 1
    assert sum(1 for a, b in zip(labels[:-1], labels[1:]) if a and b) == 8
    old = make_plan(classes[1:], 2, 1.0, 0.5, 1000, classes)        # direct 0: as before
    assert [s.label for s in old] == [0, 1, 0, 2, 0, 3, 0, 4] * 2 + [0]


# --- online scores of segments that start where the one before left off ---

def test_a_continued_decision_is_no_start_but_stopping_and_restarting_is():
    t = [128 + 64 * i for i in range(8)]
    # direct change open(1) -> grasp(2): open runs on (no start), stops, starts again
    # (a false start), then grasp; then a third movement after grasp (another)
    seg = online.Segment(2, 600, t, [1] * 8, [1, 1, 0, 1, 2, 2, 3, 2], start=1)
    assert online.false_starts(seg, 0) == 2 and online.wrong_first(seg, 0)
    # open running on until grasp: no wrong first, no false start
    seg = online.Segment(2, 600, t, [1] * 8, [1, 1, 1, 2, 2, 2, 2, 2], start=1)
    assert online.false_starts(seg, 0) == 0 and not online.wrong_first(seg, 0)
    # the same decisions from a fresh start: open at once is a wrong first
    seg = online.Segment(2, 600, t, [1] * 8, [1, 1, 1, 2, 2, 2, 2, 2])
    assert online.false_starts(seg, 0) == 1 and online.wrong_first(seg, 0)
    # a release: the movement running into a rest segment is no rest onset; its restart is
    rest = online.Segment(0, 600, t, [1] * 8, [1, 1, 0, 0, 1, 0, 0, 0], start=1)
    s = online.score([rest], 0)
    assert s["rest_onsets"] == 1 and s["rest_false_starts"] == 1 and s["false_starts"] == 1
    # a switch between two movements in rest is a false start, not a rest onset
    s = online.score([online.Segment(0, 600, t, [0] * 8, [0, 1, 3, 3, 0, 0, 0, 0])], 0)
    assert s["rest_onsets"] == 1 and s["rest_false_starts"] == 2
    assert s["false_starts_per_min"] == pytest.approx(2 / (0.6 / 60))


# --- the calibration replays a continuous recording on, as the device does ---

def _device_decisions(raw, conf, act, k, thr, level, vote_n, onset_k):
    g = Gate(k, 0, thr, level, True)
    sm = Smoother(k, 0, vote_n, onset_k, 0)
    return [sm.step(g.step(c, q, a, sm.out), q) for c, q, a in zip(raw, conf, act)]


def _scored_like_the_calibration(run_labels, raw, end, dec, fs):
    """online segments of device decisions `dec` over the whole stream, cut per
    run, a release (rest after a movement) scored apart (calibrate.RELEASE_MS)."""
    segs, pos, start, released = [], 0, None, 0
    for r, lab in enumerate(run_labels):
        n = len(raw[r])
        d, t_ms, rr = dec[pos:pos + n], 1000.0 * end[r] / fs, raw[r]
        pos += n
        if lab == 0 and r > 0 and run_labels[r - 1] != 0:
            m = int(np.sum(t_ms <= calibrate.RELEASE_MS))
            released += online.false_starts(online.Segment(0, 1, t_ms[:m], rr[:m], d[:m], start=start), 0)
            start = d[m - 1] if m else start
            d, t_ms, rr = d[m:], t_ms[m:], rr[m:]
            if not len(d):
                continue            # all of it was the release
        segs.append(online.Segment(lab, t_ms[-1], t_ms, rr, d, start=start))
        start = d[-1]
    return online.score(segs, 0), released


def test_calibration_replay_of_a_continuous_stream_equals_the_device():
    rng = np.random.default_rng(3)
    k, hop, window, fs = 5, 64, 128, 2000.0
    # one continuous recording: rest, movements, direct changes, releases
    run_labels = [0, 1, 2, 0, 3, 0, 4, 1, 0]
    labels, raw, conf, act, rid, end, group, cont = [], [], [], [], [], [], [], []
    for r, lab in enumerate(run_labels):
        n = int(rng.integers(12, 30))
        x = np.full(n, lab)
        x[:4] = run_labels[r - 1] if r else 0            # the previous gesture lingers
        x = np.where(rng.random(n) < 0.25, rng.integers(0, k, n), x)
        labels.append(np.full(n, lab)), raw.append(x)
        a = rng.integers(0, 1500, (n, 3))
        if lab == 0:            # rest: the user's level (the median of every group), some bursts
            a = np.where(rng.random((n, 1)) < 0.3, a, np.array([300, 500, 700]))
        conf.append(rng.integers(4000, 16385, n)), act.append(a)
        rid.append(np.full(n, r)), end.append(window + hop * np.arange(n)), group.append(np.full(n, r % 3))
        c = np.zeros(n, dtype=bool)
        c[0] = r > 0
        cont.append(c)
    cat = np.concatenate
    st = calibrate.Streams(cat(labels), cat(raw), cat(conf), cat(act), cat(group), cat(rid), cat(end),
                           fs, k, 0, continues=cat(cont))
    assert len(st.chains) == 1 and len(st.chains[0]) == len(run_labels)
    fresh = calibrate.Streams(cat(labels), cat(raw), cat(conf), cat(act), cat(group), cat(rid), cat(end),
                              fs, k, 0)
    thr = (0, 9000, 11000, 13000, 8000)
    differ = 0
    for vote_n, onset_k, mult in ((1, 1, 0.0), (5, 2, 0.0), (7, 3, 0.0), (5, 2, 2.0), (1, 1, 1.5)):
        # the device over the whole stream, never reset; the rest gate at mult x the rest level
        level = None if mult == 0 else [int(round(mult * v)) for v in (300, 500, 700)]
        dec = _device_decisions(cat(raw).tolist(), cat(conf).tolist(), cat(act).tolist(), k, thr,
                                level, vote_n, onset_k)
        want, released = _scored_like_the_calibration(run_labels, raw, end, dec, fs)
        got = st.score(list(thr), mult, vote_n, onset_k)
        for key in ("false_starts", "wrong_starts", "rest_onsets", "rest_false_starts",
                    "wrong_first_segments", "within_500ms", "steady_correct", "active_segments",
                    "median_time_to_correct_ms", "windows"):
            assert got[key] == want[key], (vote_n, onset_k, key)
        assert got["release_false_starts"] == released
        assert got["wrong_starts_per_movement"] == pytest.approx(
            (want["wrong_starts"] + released) / want["active_segments"])
        # every run replayed from a fresh start (3DC's files) scores otherwise
        differ += fresh.score(list(thr), mult, vote_n, onset_k) != got
    assert differ == 5 and len(fresh.chains) == len(run_labels)
    assert st.score(list(thr), 2.0, 5, 2) != st.score(list(thr), 0.0, 5, 2)     # the gate gates


# --- a calibrated module on the simulated subject ---

DIRECT_STRETCH = "rest:1,open:1.5,wrist_cw:1.5,grasp:1.5,wrist_ccw:1.5,open:1.5,grasp:1.5,rest:1.5"
SUBJECT = 12             # trained and run on the same calibrated subject, one whose onset ramp
                         # (0.45 s) is short against the 1.5-s holds (slow starters need longer)


def _fit(tmp, direct, reps, seeds=(1001, 1002)):
    from host.recording import save_recording
    from trainer import fit
    paths = []
    for s in seeds:
        p = str(tmp / ("r%d.npz" % s))
        save_recording(p, recordings.simulate_recording(s, subject=SUBJECT, reps=reps, hold_s=2.0, rest_s=1.5,
                                                        direct=direct))
        paths.append(p)
    out = str(tmp / "w.py")
    return fit.run_fit(paths, out=out, model_kind="net", max_epochs=60), out


def _with_control(path, **control):
    """The module at `path` with its control fields replaced (re-signed)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("w_direct", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    f = {name: getattr(mod, name) for name, _ in dmodel.FIELDS}
    f.update(control)
    f["CHECKSUM"] = dmodel.checksum_of(lambda n: f[n])
    return dmodel.load_model(type("W", (), dict(f, __name__="w_direct")))


def _sim(model, script, seed):
    sc = Scenario.parse(script, fs=model.fs)
    world = World(seed=seed, scenario=sc, fs=model.fs, prompted=True, subject=SUBJECT)
    _, log = session.run_inprocess(world, sc.seconds, model=model)
    return session.summarize(world, log, model.class_names, 1.0)


def test_calibrated_control_starts_few_false_movements_across_direct_changes(tmp_path):
    res, path = _fit(tmp_path, prompts.DIRECT, reps=2)
    cal = res["calibration"]
    assert cal is not None and cal["cv"]["active_segments"] == 2 * 2 * 4
    mine = _sim(session.load_weights(path), DIRECT_STRETCH, seed=2)
    # what the calibration chose when its cost saw neither direct changes nor
    # wrong movements after the first correct one: every window's class at once
    eager = _sim(_with_control(path, VOTE_N=1, ONSET_K=1, CONF_MIN_Q14=(0,) * 5, REST_GATE_Q4=()),
                 DIRECT_STRETCH, seed=2)
    # 5 direct changes in 10.5 s: the eager control starts a false movement
    # every few windows, the calibrated one at most 2, and still follows
    assert eager["false_movements"] >= 10, eager
    assert mine["false_movements"] <= 2, (mine, cal)
    assert mine["onsets_missed"] <= 3 and mine["slew_violations"] == 0, mine     # 6 onsets


def test_old_recordings_without_direct_changes_still_calibrate(tmp_path):
    res, path = _fit(tmp_path, 0, reps=2, seeds=(1003,))
    cal = res["calibration"]
    assert cal is not None and cal["folds"] == "leave one repetition out (2 folds)"
    assert cal["cv"]["active_segments"] == 2 * 4 and cal["cv"]["wrong_starts_per_movement"] >= 0
    m = session.load_weights(path)
    assert (m.vote_n, m.onset_k) == (cal["vote_n"], cal["onset_k"]) and len(m.conf_min_q14) == 5
    assert cal["cv_cost"] <= cal["cv_defaults_cost"] and cal["cv_cost"] <= cal["cv_raw_cost"]
