"""The weights module's per-user blocks, fitted on a training set (`fit_data.TrainSet`)
by `trainer fit` and `trainer refit` alike: the signal-quality limits
(`trainer.quality`), the control calibration (`trainer.calibrate`: rest gate,
confidence thresholds, VOTE_N/ONSET_K, onset evidence, speed levels) and the
plausibility limits (`trainer.plausible`).
"""

import time

from device import hand_config
from trainer import calibrate as calib
from trainer import export
from trainer import plausible as tplausible
from trainer import quality as tquality
from trainer.evaluate import calibration_text, log

DEFAULTS = (hand_config.VOTE_N, hand_config.ONSET_K, hand_config.CONF_MIN_Q14)   # hand_config's control


def quality_limits(ts):
    """(QUALITY_* fields, report) from the training recordings at the chosen channels."""
    return tquality.fit_limits(ts.recs, ts.chs, ts.window, ts.hop, ts.ref.fs,
                               ts.ref.adc_min, ts.ref.adc_max)


def can_calibrate(ts):
    """True if `ts` has validation groups and a rest class (what the calibration needs)."""
    return ts.groups is not None and hand_config.REST_NAME in ts.class_names


def search_control(ts, build_qm):
    """(calibration dict of `calib.search`, out-of-fold streams): every training
    window of group g classified by `build_qm(g)` (a QuantModel trained without g)."""
    if not can_calibrate(ts):
        raise ValueError("the control calibration needs validation groups and a %r class"
                         % hand_config.REST_NAME)
    streams = calib.oof_streams(ts.recs, ts.chs, ts.window, ts.hop, ts.feature_set, ts.params,
                                ts.transform, ts.group_kind, build_qm, len(ts.class_names),
                                ts.class_names.index(hand_config.REST_NAME), ts.ref.fs)
    return calib.search(streams, DEFAULTS), streams


def finish_control(calibration, streams, model_name, folds, t0):
    """`calibration` completed: the model it was searched for, the final rest
    gate (from every training rest window), the proportional-speed levels (the
    user's rest and contraction levels, `calib.speed_levels`), the folds'
    description and the seconds since `t0` (time.perf_counter)."""
    calibration["model"] = model_name
    calibration["rest_gate_q4"] = list(calib.final_gate(streams, calibration["gate_mult"]))
    calibration["speed_levels_q4"] = calib.speed_levels(streams)
    calibration["folds"] = folds
    calibration["seconds"] = time.perf_counter() - t0
    return calibration


def choose_control(ts, build, kinds):
    """(kind, calibration, streams): the control calibrated for each model kind
    of `kinds` (`build(sel, kind).qm`), the lowest cross-validated cost winning
    (ties: "net"); the calibration names every kind's cost (`model_cv_cost`)."""
    t0 = time.perf_counter()
    found = {}
    for kd in kinds:
        def build_qm(g, kd=kd):
            return build(ts.groups != g, kd).qm
        found[kd] = search_control(ts, build_qm)
    kind = min(kinds, key=lambda kd: (found[kd][0]["cv_cost"], kd != "net"))
    calibration, streams = found[kind]
    calibration["model_cv_cost"] = {kd: found[kd][0]["cv_cost"] for kd in kinds}
    calibration = finish_control(calibration, streams, kind, "leave one %s out (%d folds)"
                                 % (ts.group_kind, ts.n_folds), t0)
    log("control calibration: %s" % calibration_text(calibration))
    return kind, calibration, streams


def with_fit_control(qm, calibration):
    """`qm` carrying everything a finished calibration (`finish_control`)
    chose: VOTE_N, ONSET_K, CONF_MIN_Q14, REST_GATE_Q4, the onset evidence
    (ONSET_Q14; none for 0) and the proportional speed; unchanged for None."""
    if calibration is None:
        return qm
    c = calibration
    qm = export.with_control(qm, c["vote_n"], c["onset_k"], c["conf_q14"], c["rest_gate_q4"])
    return export.with_speed(export.with_onset(qm, c["onset_q14"]), c["speed_levels_q4"])


def with_plausible(ts, qm):
    """(`qm` carrying the plausibility limits and confidence floors fitted on
    the training recordings for this network, report)."""
    block, report = tplausible.fit_block(ts.recs, ts.chs, qm.fields)
    log("plausibility: confidence floors %s, distance limits %s"
        % (tuple(report["plaus_conf_floor_q14"]), tuple(report["plaus_dist_max"])))
    return export.with_plausible(qm, block), report
