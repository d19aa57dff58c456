"""Optional blocks of a weights module beyond `device.model`'s (each with its
own checksum; a module without one loads as before; `load_model` calls these).

Evidence onset: ONSET_Q14 (the user's onset evidence threshold,
`device.hand.control.Smoother`, Q14; 0 = the ONSET_K rule) and ONSET_CHECKSUM; a
module without it runs the ONSET_K rule.
Proportional speed: SPEED_REST_Q4 (the user's mean activity at rest:
per-channel MAD averaged over channels, Q4 counts), SPEED_LEVEL_Q4 (N_OUT
values: each class's typical mean activity in the training recording, the
rest class's equal to SPEED_REST_Q4) and SPEED_CHECKSUM; a module without it
moves at constant speed (`device.hand.control.Speed`).
"""

from device import config
from device.model_fields import _fail, _get, checksum_of

ONSET_FIELDS = (("ONSET_Q14", "i"),)
ONSET_Q14_MAX = 32 * config.CONF_ONE     # = device.hand.control.ONSET_Q14_MAX
SPEED_FIELDS = (("SPEED_REST_Q4", "i"), ("SPEED_LEVEL_Q4", "t"))


def block(module, where, fields, name):
    """dict of an optional block's fields, its checksum `name` verified; None if absent."""
    if not hasattr(module, name):
        for n, _ in fields:
            if hasattr(module, n):
                _fail(where, "has %s but no %s" % (n, name))
        return None
    v = {}
    for n, kind in fields:
        v[n] = _get(module, where, n, kind)
    stored = _get(module, where, name, "i")
    got = checksum_of(lambda n: v[n], fields)
    if got != stored:
        _fail(where, "%s mismatch (stored 0x%08x, computed 0x%08x): the file is corrupt or was edited"
              % (name, stored, got))
    return v


def load_onset(module, where):
    """The validated ONSET_Q14 of `module` (0: the ONSET_K rule, also without the block)."""
    v = block(module, where, ONSET_FIELDS, "ONSET_CHECKSUM")
    q = v["ONSET_Q14"] if v else 0
    if not 0 <= q <= ONSET_Q14_MAX:
        _fail(where, "ONSET_Q14 %d outside 0..%d (Q14)" % (q, ONSET_Q14_MAX))
    return q


def load_speed(module, where, f):
    """(SPEED_REST_Q4, SPEED_LEVEL_Q4) of `module`, None without the block;
    one level per class, each 0..16 x the ADC span (a MAD above it cannot occur)."""
    v = block(module, where, SPEED_FIELDS, "SPEED_CHECKSUM")
    if v is None:
        return None
    r, lv = v["SPEED_REST_Q4"], v["SPEED_LEVEL_Q4"]
    top = 16 * (f["ADC_MAX"] - f["ADC_MIN"])
    if len(lv) != f["N_OUT"] or not 0 <= r <= top or min(lv) < 0 or max(lv) > top:
        _fail(where, "speed block: SPEED_REST_Q4 and one SPEED_LEVEL_Q4 per class (%d), each 0..%d"
              % (f["N_OUT"], top))
    return r, lv


# --- front-end gain (information: hal_sim runs its board at it; trainer fit writes it) ---
GAIN_FIELDS = (("GAIN", "i"),)
LEGACY_GAIN = 1000                 # V/V: a module without GAIN (every one before the field: the paper's gain)
GAIN_MAX = 1000000                 # V/V, sanity bound


def load_gain(module, where):
    """The validated GAIN of `module` (V/V, 0 = unknown), LEGACY_GAIN if it has none."""
    v = block(module, where, GAIN_FIELDS, "GAIN_CHECKSUM")
    if v is None:
        return LEGACY_GAIN
    g = v["GAIN"]
    if not 0 <= g <= GAIN_MAX:
        _fail(where, "GAIN %d outside 0..%d (V/V, 0 = unknown)" % (g, GAIN_MAX))
    return g
