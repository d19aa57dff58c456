"""The flat run's reference (`device.safety.quality` S_RUN, QUALITY_RUN_REF): runs
measured from each run's first sample keep a lost electrode's run far above
the user's own at any front-end gain; weights written before the field keep
the previous-sample rule they were fitted with."""

from array import array

import pytest

from device import hand_config
from device import model as dmodel
from device.safety import quality as dq
from hal_sim.recordings import simulate_recording
from trainer import export
from trainer import quality as tq

SUBJECT = 4      # its quiet extensor channel wanders in steps of 1-2 counts at gain 500


def _runs(x, ref):
    """S_RUN of one 128-sample channel window x (counts) under reference `ref`."""
    class M:
        channels, window, hop, fs, adc_min, adc_max = 1, 128, 64, 2000, 0, 4095
        quality = None
        quality_run_ref = ref
    q = dq.Quality(M, hand_config)
    q.check(array("H", x), 0, array("i", [0]))
    return q.stats[dq.S_RUN]


def test_a_slow_wander_is_flat_only_from_the_previous_sample_a_lost_electrode_from_both():
    t = [(i // 3) % 80 for i in range(128)]
    wander = [2048 + (v if v < 40 else 80 - v) for v in t]         # steps 0-1, range 40 counts
    lost = [2048 + (i * 7919 >> 3) % 3 - 1 for i in range(128)]   # +/-1 LSB ADC noise
    assert _runs(wander, dq.RUN_REF_PREV) == 129 and _runs(wander, dq.RUN_REF_FIRST) < 16
    assert _runs(lost, dq.RUN_REF_PREV) == _runs(lost, dq.RUN_REF_FIRST) == 129


def test_fitted_run_limit_leaves_a_lost_hop_above_it_at_gain_500_as_at_1000():
    """One hop of a lost electrode (a run of >= HOP samples) must pass
    QUALITY_RUN_MAX on every channel, at the gains the fitting picks. From the
    previous sample it does not at 500 (the quiet channel's small steps chain
    into runs up to the window); from the run's first sample it does at both."""
    hop = 64
    recs = {g: simulate_recording(1001, subject=SUBJECT, reps=1, gain=g) for g in (500, 1000)}
    for g, rec in recs.items():
        fields, report = tq.fit_limits([rec], [0, 1, 2], 128, hop, rec.fs, 0, 4095)
        assert fields["QUALITY_RUN_REF"] == dq.RUN_REF_FIRST == report["QUALITY_RUN_REF"]["limit"]
        assert all(v < hop for v in fields["QUALITY_RUN_MAX"]), (g, fields["QUALITY_RUN_MAX"])
    old = tq.RUN_REF
    try:
        tq.RUN_REF = dq.RUN_REF_PREV
        fields, _ = tq.fit_limits([recs[500]], [0, 1, 2], 128, hop, recs[500].fs, 0, 4095)
    finally:
        tq.RUN_REF = old
    assert max(fields["QUALITY_RUN_MAX"]) >= hop, fields["QUALITY_RUN_MAX"]


class _Mod:
    pass


def _module(run_ref, sign_with_ref=None):
    """The shipped weights' fields with QUALITY_RUN_REF = run_ref (None:
    without it), QUALITY_CHECKSUM over the fields with the reference or not
    (sign_with_ref; default: as the module has it)."""
    import device.trained.weights as W
    m = _Mod()
    for k in dir(W):
        if k.isupper() and k != "QUALITY_RUN_REF":
            setattr(m, k, getattr(W, k))
    if run_ref is not None:
        m.QUALITY_RUN_REF = run_ref
    if sign_with_ref is None:
        sign_with_ref = run_ref is not None
    m.QUALITY_CHECKSUM = dmodel.checksum_of(lambda n: getattr(m, n), dmodel.quality_fields(sign_with_ref))
    m.__name__ = "edited"
    return m


def test_weights_without_the_field_keep_the_previous_sample_rule():
    old = dmodel.load_model(_module(None))
    assert old.quality_run_ref == dq.RUN_REF_PREV
    assert dq.Quality(old, hand_config).p[dq.P_RUN_REF] == dq.RUN_REF_PREV
    new = dmodel.load_model(_module(1))
    assert new.quality_run_ref == dq.RUN_REF_FIRST == dq.Quality(new, hand_config).p[dq.P_RUN_REF]
    assert new.quality == old.quality                     # the limits themselves are the same fields


def test_run_ref_is_validated_and_signed():
    with pytest.raises(dmodel.WeightsError, match="QUALITY_RUN_REF 2 is neither"):
        dmodel.load_model(_module(2))
    # a loader that does not know the field checksums without it: the module is refused
    with pytest.raises(dmodel.WeightsError, match="QUALITY_CHECKSUM mismatch"):
        dmodel.load_model(_module(1, sign_with_ref=False))
    with pytest.raises(dmodel.WeightsError, match="QUALITY_CHECKSUM mismatch"):
        dmodel.load_model(_module(0, sign_with_ref=False))
    m = _module(1)
    del m.QUALITY_CHECKSUM
    with pytest.raises(dmodel.WeightsError, match="has QUALITY_DIFF_MIN but no QUALITY_CHECKSUM"):
        dmodel.load_model(m)
    for k in dmodel.LIMIT_FIELDS:
        delattr(m, k)
    with pytest.raises(dmodel.WeightsError, match="has QUALITY_RUN_REF but no QUALITY_CHECKSUM"):
        dmodel.load_model(m)


def test_export_writes_and_reads_back_the_reference(tmp_path):
    for ref in (None, 1):
        qm = export.from_module(_module(ref))
        path = export.write_weights_module(tmp_path / ("w_%s.py" % ref), qm)
        text = path.read_text()
        assert ("QUALITY_RUN_REF = 1" in text) == (ref == 1)
        m = dmodel.load_model(export.load_weights_module(path))
        assert m.quality_run_ref == (ref or 0)
