"""Each step of `trainer fit` alone (trainer.fit_data, fit_model, fit_blocks,
fit_score; `run_fit` only calls them): what it returns (shapes, units) and its
error on bad input."""

import copy
import dataclasses
import functools
import hashlib

import numpy as np
import pytest

from device import config, hand_config
from host.recording import save_recording
from test_trainer_cli import synth
from trainer import channels as chsel
from trainer import export, fit, fit_blocks, fit_data, fit_model, fit_score, refit
from trainer.evaluate import FitError

EPOCHS = 10
NET = fit_model.NetOptions(hidden=6, max_epochs=EPOCHS)


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    d = tmp_path_factory.mktemp("steps")
    p = {"train": d / "train.npz", "test": d / "test.npz", "one": d / "one.npz", "dir": d}
    save_recording(p["train"], synth(1))
    save_recording(p["test"], synth(2))
    save_recording(p["one"], synth(3, reps=1, seg=4500))   # 2.25 s a gesture (refit needs 2 s)
    return {k: str(v) for k, v in p.items()}


@pytest.fixture(scope="module")
def inputs(paths):
    return fit_data.load_inputs([paths["train"]], [paths["test"]], "0,1,2")


@pytest.fixture(scope="module")
def ts(inputs):
    return fit_data.choose_channels(fit_data.cut_training(inputs, 200, 100, 0.0, 50.0, "td3", "log2", True),
                                    inputs.spec)


@pytest.fixture(scope="module")
def build(ts, inputs):
    quality, _ = fit_blocks.quality_limits(ts)
    return functools.partial(fit_model.build, ts, fit_model.meta(ts, inputs.gain, quality), EPOCHS, NET)


def test_check_options_names_the_bad_option():
    good = dict(feature_set="td3", transform="log2", model_kind="auto", validation="folds", window=200,
                hop=100, max_epochs=10, out=None)
    fit.check_options(**good)
    for key, bad, word in (("feature_set", "td9", "feature set"), ("model_kind", "svm", "model"),
                           ("validation", "kfold", "validation"), ("hop", 300, "hop"),
                           ("max_epochs", 1, "--max-epochs"), ("out", "/no/such/dir/w.py", "--out")):
        with pytest.raises(FitError, match=word):
            fit.check_options(**dict(good, **{key: bad}))


def test_load_inputs_shares_the_format_and_refuses_a_mismatch(paths, inputs, tmp_path):
    assert len(inputs.train) == len(inputs.test) == 1
    assert inputs.ref.n_channels == 5 and inputs.spec.fixed == [0, 1, 2]
    with pytest.raises(FitError, match="channel"):
        fit_data.load_inputs([paths["train"]], (), "0,9")
    other = tmp_path / "three.npz"
    save_recording(other, synth(4, channels=3))
    with pytest.raises(FitError, match="disagree on channels"):
        fit_data.load_inputs([paths["train"]], [str(other)])


def test_cut_training_windows_every_channel_and_groups_them(inputs):
    t = fit_data.cut_training(inputs, 200, 100, 0.0, 50.0, "td3", "log2", True)
    assert t.chs == [0, 1, 2, 3, 4] and t.u is None
    assert len(t.win) == len(t.y) == len(t.groups) > 0
    assert t.group_kind == "repetition" and t.n_folds == 3
    assert np.all(t.win.starts % 100 == 0)        # hop 100 samples from each run's start
    assert fit_data.cut_training(inputs, 200, 100, 0.0, 50.0, "td3", "log2", False).groups is None
    with pytest.raises(FitError, match="no windows of 5000 samples"):
        fit_data.cut_training(inputs, 5000, 100, 0.0, 0.0, "td3", "log2", True)


def test_validation_needs_two_repetitions_or_recordings(paths):
    one = fit_data.load_inputs([paths["one"]])
    with pytest.raises(FitError, match="single repetition"):
        fit_data.cut_training(one, 200, 100, 0.0, 0.0, "td3", "log2", True)
    two = fit_data.load_inputs([paths["one"], paths["one"]])
    assert fit_data.cut_training(two, 200, 100, 0.0, 0.0, "td3", "log2", True).group_kind == "recording"


def test_choose_channels_fixed_and_auto(inputs, ts):
    per = config.FEATURES_PER_CHANNEL["td3"]
    assert ts.chs == [0, 1, 2] and ts.u.shape == (len(ts.y), 3 * per) and ts.selection is None
    assert ts.u.dtype == np.int64 and 0 <= ts.u.min() and ts.u.max() < 32 * 256   # log2(1 + v) in Q8
    auto = dataclasses.replace(inputs, spec=chsel.parse("auto:2", inputs.ref.channel_names))
    t = fit_data.choose_channels(fit_data.cut_training(auto, 200, 100, 0.0, 50.0, "td3", "log2", True),
                                 auto.spec)
    assert len(t.chs) == 2 and t.u.shape == (len(t.y), 2 * per)
    assert sorted(s["channel"] for s in t.selection["steps"]) == list(t.chs)
    fixed = dataclasses.replace(inputs, spec=chsel.parse(",".join(map(str, t.chs)), inputs.ref.channel_names))
    assert np.array_equal(fit_data.choose_channels(fit_data.cut_training(
        fixed, 200, 100, 0.0, 50.0, "td3", "log2", True), fixed.spec).u, t.u)     # the same features
    assert set(t.chs) <= {0, 1, 2}                # channels 3, 4 carry the same noise for every class


def test_normalise_floors_the_std_and_clamps_to_the_device_range():
    u = np.array([[0.0, 5.0], [0.0, 7.0], [0.0, 1e9]])
    mean, std = fit_data.normaliser(u)
    assert std[0] == fit_data.STD_FLOOR and std[1] > 1e8
    z = fit_data.normalise(np.array([[1e9, 5.0]]), mean, std)
    assert z[0, 0] == fit_data.Z_MAX and abs(z[0, 1]) < 1


def test_choose_epochs(ts):
    none = fit_model.choose_epochs(ts, "none", NET)
    assert (none.n, none.val_accuracy) == (EPOCHS, None)
    last = fit_model.choose_epochs(ts, "last", NET)
    assert last.n % 5 == 0 and 0 < last.n <= EPOCHS and 0 <= last.val_accuracy <= 1
    assert "last repetition held out" in last.description
    with pytest.raises(ValueError, match="validation"):
        fit_model.choose_epochs(ts, "kfold", NET)


def test_build_net_and_lda(ts, build):
    every = np.ones(len(ts.y), dtype=bool)
    n_in, k = ts.u.shape[1], len(ts.class_names)
    b = build(every)
    w1, b1, w2, b2 = b.layers
    assert w1.shape == (6, n_in) and b1.shape == (6,) and w2.shape == (k, 6) and b2.shape == (k,)
    assert b.mean.shape == b.std.shape == (n_in,)
    assert (b.qm.n_in, b.qm.n_hidden, b.qm.n_out) == (n_in, 6, k)
    assert b.qm.fields["ELECTRODES"] == (0, 1, 2) and b.qm.fields["QUALITY_CHECKSUM"]
    a = build(every, "lda")
    assert a.layers[0].shape == (k, n_in) and a.qm.n_hidden == k
    assert np.array_equal(build(every).qm.w1, b.qm.w1)          # deterministic
    with pytest.raises(ValueError, match="kind"):
        build(every, "svm")
    with pytest.raises(ValueError, match="no training windows"):
        build(np.zeros(len(ts.y), dtype=bool))


def test_quality_limits_one_per_channel(ts):
    fields, report = fit_blocks.quality_limits(ts)
    per_channel = [v for v in fields.values() if isinstance(v, tuple)]
    assert per_channel and all(len(v) == 3 for v in per_channel)
    assert len(report) >= 3


def test_control_calibration(ts, build):
    kind, c, streams = fit_blocks.choose_control(ts, build, ("net", "lda"))
    assert kind in ("net", "lda") and c["model"] == kind
    assert set(c["model_cv_cost"]) == {"net", "lda"} and c["cv_cost"] == min(c["model_cv_cost"].values())
    assert len(c["conf_q14"]) == len(ts.class_names) and all(0 <= q <= 16384 for q in c["conf_q14"])
    assert c["folds"] == "leave one repetition out (3 folds)" and len(c["speed_levels_q4"][1]) == 5
    qm = fit_blocks.with_fit_control(build(np.ones(len(ts.y), dtype=bool), kind).qm, c)
    assert qm.fields["VOTE_N"] == c["vote_n"] and list(qm.fields["REST_GATE_Q4"]) == c["rest_gate_q4"]
    assert fit_blocks.with_fit_control(qm, None) is qm
    with pytest.raises(ValueError, match="validation groups"):
        fit_blocks.search_control(dataclasses.replace(ts, groups=None), lambda g: None)
    assert not fit_blocks.can_calibrate(dataclasses.replace(ts, ref=_renamed(ts.ref)))


def _renamed(rec):
    """A shallow copy of `rec` whose rest class has another name."""
    r = copy.copy(rec)
    r.class_names = tuple("still" if c == hand_config.REST_NAME else c for c in rec.class_names)
    return r


def test_plausibility_block(ts, build):
    qm, report = fit_blocks.with_plausible(ts, build(np.ones(len(ts.y), dtype=bool)).qm)
    assert "PLAUS_CHECKSUM" in qm.fields and len(report["plaus_conf_floor_q14"]) == len(ts.class_names)


def test_scored_windows(inputs, ts, build):
    final = build(np.ones(len(ts.y), dtype=bool))
    test = fit_score.scored_windows(ts, inputs.test, build, "net", final)
    assert test.name == "test" and test.model is final and test.feats.shape == (len(test.y), ts.u.shape[1])
    val = fit_score.scored_windows(ts, [], build, "net", final)
    assert val.name == "validation" and val.model is not final and 0 < len(val.y) < len(ts.y) * 2
    train = fit_score.scored_windows(dataclasses.replace(ts, groups=None), [], build, "net", final)
    assert train.name == "train" and len(train.y) == len(ts.y)
    with pytest.raises(FitError, match="TEST recordings give no windows"):
        fit_score.scored_windows(dataclasses.replace(ts, window=5000), inputs.test, build, "net", final)


def test_figures_and_the_device_check(inputs, ts, build):
    final = build(np.ones(len(ts.y), dtype=bool))
    sc = fit_score.scored_windows(ts, inputs.test, build, "net", final)
    f = fit_score.figures(sc, fit_score.unsaved(final.qm), ts.transform, ts.class_names)
    for tag in fit_score.TAGS:
        assert 0 <= f["test_accuracy_%s" % tag] <= 1
        assert np.asarray(f["test_confusion_%s" % tag]).sum() == len(sc.y)
    assert 0 <= f["agreement"] <= 1
    emul = final.qm.predict(sc.feats)[0]
    assert np.array_equal(fit_score.check_device(fit_score.unsaved(final.qm), sc.feats, emul), emul)
    with pytest.raises(RuntimeError, match="disagree on 1 of"):
        fit_score.check_device(fit_score.unsaved(final.qm), sc.feats, np.r_[(emul[0] + 1) % 5, emul[1:]])


def test_write_module_reads_back_and_signs(ts, build, tmp_path):
    qm = build(np.ones(len(ts.y), dtype=bool)).qm
    out = tmp_path / "w.py"
    sha = fit_score.write_module(str(out), qm, "header line")
    assert sha == hashlib.sha256(out.read_bytes()).hexdigest()
    assert export.from_module(export.load_weights_module(str(out))).fields["CHECKSUM"] == qm.fields["CHECKSUM"]
    with pytest.raises(FitError, match="does not exist"):
        fit_score.check_out(str(tmp_path / "nodir" / "w.py"))
    with pytest.raises(refit.RefitError):
        fit_score.check_out(str(tmp_path / "nodir" / "w.py"), refit.RefitError)


def test_refit_training_set_is_the_two_halves(paths, ts, build, tmp_path):
    out = str(tmp_path / "old.py")
    fit_score.write_module(out, build(np.ones(len(ts.y), dtype=bool)).qm, "")
    _, m, _ = refit.load_old(out)
    rec = refit.load_one(paths["one"], m)
    t = refit.training_set(refit.split_halves(rec), m)
    assert t.chs == [0, 1, 2] and t.group_kind == "repetition" and set(t.groups.tolist()) == {0, 1}
    assert t.u.shape == (len(t.y), ts.u.shape[1]) and fit_blocks.can_calibrate(t)
