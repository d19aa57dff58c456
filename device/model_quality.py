"""The optional signal-quality block of a weights module (`load_quality`;
limits of `device.safety.quality`, written by trainer.quality)."""

from array import array

from device import config
from device.model_blocks import block
from device.model_fields import _fail
from device.safety.quality import LIMIT_FIELDS, RUN_REF_FIRST, RUN_REF_PREV, window_shift

# --- signal-quality limits (device.safety.quality; written by trainer.quality) ---
#: per-channel limits, one tuple of CHANNELS ints each, then QUALITY_CHECKSUM
#: (`checksum_of(get, QUALITY_FIELDS)`). Optional as a block: a module without
#: them (older weights) gets `quality = None`, and the device then keeps only
#: the rail and flat rules of hand_config.
QUALITY_FIELDS = tuple((n, "t") for n in LIMIT_FIELDS)
#: QUALITY_RUN_REF (int): the flat run's reference (`device.safety.quality` S_RUN):
#: RUN_REF_FIRST in what `trainer fit` writes; a module without it (written
#: before the field, its QUALITY_RUN_MAX fitted on previous-sample runs) reads
#: as RUN_REF_PREV. When present it is inside QUALITY_CHECKSUM, so a loader
#: that does not know the field refuses the module instead of judging its
#: limits by the other rule.
RUN_REF_FIELDS = (("QUALITY_RUN_REF", "i"),)


def quality_fields(has_run_ref):
    """The fields QUALITY_CHECKSUM covers (with or without QUALITY_RUN_REF)."""
    return QUALITY_FIELDS + RUN_REF_FIELDS if has_run_ref else QUALITY_FIELDS


def load_quality(module, where, f):
    """Validated QUALITY_* limits of `module` as one flat array('i')
    (channel-major, `device.safety.quality` L_* order; the check reads it in place),
    or None if the module has none. `f`: the already validated main fields."""
    q = block(module, where, quality_fields(hasattr(module, RUN_REF_FIELDS[0][0])), "QUALITY_CHECKSUM")
    if q is None:
        return None
    ref = q.get(RUN_REF_FIELDS[0][0], RUN_REF_PREV)
    if ref not in (RUN_REF_PREV, RUN_REF_FIRST):
        _fail(where, "QUALITY_RUN_REF %d is neither %d (previous sample) nor %d (the run's first sample)"
              % (ref, RUN_REF_PREV, RUN_REF_FIRST))
    ch, n, hop = f["CHANNELS"], f["WINDOW"], f["HOP"]
    span = f["ADC_MAX"] - f["ADC_MIN"]
    if 16 * hop * span >= config.SMALL_INT:
        _fail(where, "HOP %d x %d-count span: the hop mean (Q4) would pass 2**30" % (hop, span))
    if 2 * hop * hop * span >= config.SMALL_INT:
        _fail(where, "HOP %d x %d-count span: the hop's trend sum would pass 2**30" % (hop, span))
    if 2 * n * n * (span >> window_shift(n, span)) >= config.SMALL_INT:
        _fail(where, "WINDOW %d x %d-count span: the window's trend sum would pass 2**30" % (n, span))
    top = {"QUALITY_DIFF_MIN": hop * span, "QUALITY_RUN_MAX": n, "QUALITY_MAINS_Q8": 1 << 16,
           "QUALITY_MAINS_DIFF": hop * span, "QUALITY_STEP_Q4": 16 * span, "QUALITY_STEP_R_Q4": 1 << 24,
           "QUALITY_LEVEL_Q4": 16 * span, "QUALITY_DRIFT_Q4": 16 * span,
           "QUALITY_TREND": 2 * span, "QUALITY_TREND_R_Q4": 1 << 24,
           "QUALITY_WTREND": 2 * span, "QUALITY_WTREND_R_Q4": 1 << 24}
    for name, _ in QUALITY_FIELDS:
        v = q[name]
        if len(v) != ch:
            _fail(where, "%s has %d values for %d channels" % (name, len(v), ch))
        for x in v:
            if not 0 <= x <= top[name]:
                _fail(where, "%s value %d outside 0..%d" % (name, x, top[name]))
    out = array("i")
    for c in range(ch):
        for name, _ in QUALITY_FIELDS:
            out.append(q[name][c])
    return out
