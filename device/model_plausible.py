"""Validation of a weights module's optional PLAUS_* block (the plausibility
check's limits, `device.safety.plausible`; written by `trainer.plausible`). Imported
by `device.model.load_model` only for a module that has the block, and, like
the validator, boot-only code (`device.board_main` forgets it)."""

from array import array

from device import config
from device.model import _fail
from device.model_blocks import block
from device.safety.plausible_layout import CHANNEL_FIELDS as PLAUS_CHANNEL_FIELDS
from device.safety.plausible_layout import MU_OFFSET as PLAUS_MU_OFFSET, U_CAP as PLAUS_U_CAP


#: the parts of the one PLAUS tuple, in order: (name, size) with size in "ch"
#: (one value per channel), "pairs" (per channel pair), "cls" (per class) or
#: "cls_in" (classes x inputs, class-major). One field, not one per part: each
#: field name is a qstr a board interns while it compiles the weights module,
#: and a 143 KB heap compiling device/ from .py has no room for a new qstr pool then.
PLAUS_LAYOUT = tuple((n, "ch") for n in PLAUS_CHANNEL_FIELDS) + (
    ("PLAUS_SHORT_Q8", "pairs"), ("PLAUS_MU", "cls_in"), ("PLAUS_ISD", "cls_in"),
    ("PLAUS_DIST_MAX", "cls"), ("PLAUS_CONF_FLOOR_Q14", "cls"))
PLAUS_FIELDS = (("PLAUS", "t"),)


def _sizes(ch, ni, no):
    return {"ch": ch, "pairs": ch * (ch - 1) // 2, "cls": no, "cls_in": no * ni}


def pack(parts, ch, ni, no):
    """The PLAUS tuple of the named parts (dict name -> sequence of ints)."""
    size = _sizes(ch, ni, no)
    out = []
    for n, sz in PLAUS_LAYOUT:
        v = tuple(int(x) for x in parts[n])
        if len(v) != size[sz]:
            raise ValueError("%s has %d values, %d expected" % (n, len(v), size[sz]))
        out.extend(v)
    return tuple(out)


def unpack(t, ch, ni, no):
    """Named parts (dict) of a PLAUS tuple, or None if its length is wrong."""
    size = _sizes(ch, ni, no)
    if len(t) != sum(size[sz] for _, sz in PLAUS_LAYOUT):
        return None
    q = {}
    i = 0
    for n, sz in PLAUS_LAYOUT:
        q[n] = t[i:i + size[sz]]
        i += size[sz]
    return q


def load_plausible(module, where, f):
    """(limits, floors) of `module`'s PLAUS block (PLAUS, its parts in
    PLAUS_LAYOUT order, and PLAUS_CHECKSUM): the limits as one flat
    array('i') in `device.safety.plausible.Plausible.lim` layout (per-channel PL_*
    blocks, the pair limits, MU + MU_OFFSET, ISD, DIST_MAX; the check reads
    this array in place, so the board holds one copy) and the per-class
    confidence floors (Q14); (None, ()) if the module has no block. `f`: the
    already validated main fields. Bounds (device.safety.plausible): 2 * HOP * span
    < 2**30 (16 * HOP * span: whiteness); |MU| <= 32767 (Z_CLAMP), ISD 0..32767, DIST_MAX 0..N_IN * U_CAP**2,
    floors 0..16384."""
    v = block(module, where, PLAUS_FIELDS, "PLAUS_CHECKSUM")
    if v is None:
        return None, ()
    t = v["PLAUS"]
    ch, ni, no, hop = f["CHANNELS"], f["N_IN"], f["N_OUT"], f["HOP"]
    q = unpack(t, ch, ni, no)
    if q is None:
        _fail(where, "PLAUS has %d values, %d expected for %d channels, %d inputs, %d classes"
              % (len(t), sum(_sizes(ch, ni, no)[sz] for _, sz in PLAUS_LAYOUT), ch, ni, no))
    span = f["ADC_MAX"] - f["ADC_MIN"]
    if 16 * hop * span >= config.SMALL_INT:
        _fail(where, "HOP %d x %d-count span: the whiteness and channel-pair sums would pass 2**30" % (hop, span))
    d_top = ni * PLAUS_U_CAP * PLAUS_U_CAP
    rng = {"PLAUS_ACT_MAX_Q4": (0, 16 * span), "PLAUS_ACT_MIN_Q4": (0, 16 * span),
           "PLAUS_SPIKE": (0, 4 * span), "PLAUS_MAINS_Q8": (0, 1 << 16),
           "PLAUS_MAINS_ACT_Q4": (0, 16 * span), "PLAUS_WHITE_Q8": (0, 1 << 20), "PLAUS_SHORT_Q8": (0, 257),
           "PLAUS_MU": (-config.Z_CLAMP, config.Z_CLAMP), "PLAUS_ISD": (0, config.Z_CLAMP),
           "PLAUS_DIST_MAX": (0, d_top), "PLAUS_CONF_FLOOR_Q14": (0, config.CONF_ONE)}
    for n, sz in PLAUS_LAYOUT:
        lo, hi = rng[n]
        for x in q[n]:
            if not lo <= x <= hi:
                _fail(where, "%s value %d outside %d..%d" % (n, x, lo, hi))
    out = array("i")
    for c in range(ch):
        for n in PLAUS_CHANNEL_FIELDS:
            out.append(q[n][c])
    for n in ("PLAUS_SHORT_Q8", "PLAUS_MU", "PLAUS_ISD", "PLAUS_DIST_MAX"):
        d = PLAUS_MU_OFFSET if n == "PLAUS_MU" else 0
        for v in q[n]:
            out.append(v + d)
    return out, q["PLAUS_CONF_FLOOR_Q14"]
