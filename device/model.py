"""Load and validate a generated weights module into a `Model`.

A weights module (written by `trainer fit`, e.g. `device/weights.py`) is plain
Python: integer constants and tuples, with the configuration it was trained
for and a checksum over all of it. `load_model` checks everything before it
builds anything, so a module that fails is never half-used: on any problem it
raises `WeightsError` naming the module, the field and what is wrong.

Fields (all required):
  FORMAT "myohand-weights", FORMAT_VERSION 2
  CHANNELS, FS (Hz), WINDOW, HOP (samples), ADC_MIN, ADC_MAX (counts)
  ELECTRODES  tuple: recording channel of each input channel (information)
  FEATURES, FEATURES_VERSION, FEATURE_PARAMS: td3/hudgins4 (vshift, zc_dead_zone,
      ssc_dead_zone); fd8 (pre, 8 bins per channel) (see features_fd)
  TRANSFORM "log2" or "linear"
  CLASS_NAMES tuple of N_OUT names
  N_IN, N_HIDDEN, N_OUT, F1, F2 (fraction bits of W1, W2)
  PRE, OFF, MUL (N_IN each), W1 (N_HIDDEN*N_IN), B1 (N_HIDDEN), W2 (N_OUT*N_HIDDEN), B2 (N_OUT)
  VOTE_N, ONSET_K, CONF_MIN_Q14 (N_OUT values, Q14), REST_GATE_Q4 (CHANNELS
      values, Q4 counts): the user's control calibration (`device.gate`,
      written by `trainer fit`); 0 / () = the device's hand_config default,
      checked by `check_control`
  CHECKSUM  `checksum(module)`: Adler-32 over the canonical integer stream
Optional block (signal quality, see `load_quality`): QUALITY_* per-channel
  limits, QUALITY_RUN_REF (optional in the block: the flat run's reference,
  absent in modules written before it) and QUALITY_CHECKSUM.
Optional block (front end, see `load_gain`): GAIN, the front-end voltage gain
  (V/V, 0 = unknown) of the recordings it was trained on, and GAIN_CHECKSUM;
  information for the host (the board's gain is a jumper set at fitting), a
  module without it (written before the field) reads as LEGACY_GAIN. Older
  loaders ignore both blocks. Two more optional blocks (evidence onset,
  proportional speed): `device.model_blocks`.
Optional block (plausibility, see `device.model_plausible.load_plausible`): PLAUS_* limits of the
  check `device.plausible` runs (per channel, per channel pair, per class)
  and the per-class confidence floors PLAUS_CONF_FLOOR_Q14 (`device.gate`),
  then PLAUS_CHECKSUM; a module without it (written before the block) gets
  `plausible = None` (no check) and no floors. Older loaders ignore it.
See `device.network` for what the numbers mean. Version 1 modules (no control
calibration) are refused with a message to refit them.
"""

from array import array

from device import config
from device.features_td import var_shift
from device.model_arrays import Model  # noqa: F401  (device.model.Model)
from device.quality import LIMIT_FIELDS, RUN_REF_FIRST, RUN_REF_PREV, window_shift

FORMAT = "myohand-weights"
FORMAT_VERSION = 2

#: (name, kind) in checksum order; kind: "i" int, "s" str, "t" tuple of ints, "n" tuple of str
FIELDS = (
    ("FORMAT", "s"), ("FORMAT_VERSION", "i"),
    ("CHANNELS", "i"), ("FS", "i"), ("WINDOW", "i"), ("HOP", "i"),
    ("ADC_MIN", "i"), ("ADC_MAX", "i"), ("ELECTRODES", "t"),
    ("FEATURES", "s"), ("FEATURES_VERSION", "i"), ("FEATURE_PARAMS", "t"),
    ("TRANSFORM", "s"), ("CLASS_NAMES", "n"),
    ("N_IN", "i"), ("N_HIDDEN", "i"), ("N_OUT", "i"), ("F1", "i"), ("F2", "i"),
    ("PRE", "t"), ("OFF", "t"), ("MUL", "t"),
    ("W1", "t"), ("B1", "t"), ("W2", "t"), ("B2", "t"),
    ("VOTE_N", "i"), ("ONSET_K", "i"), ("CONF_MIN_Q14", "t"), ("REST_GATE_Q4", "t"),
)

_I16 = 32767
_B_LIMIT = config.BIAS_OFFSET      # biases in -2**29..2**29-1
LOG2Q8_MAX = 30 << 8               # network.log2q8(v) for the largest feature v = 2**30 - 1


class WeightsError(ValueError):
    """A weights module is corrupt, inconsistent, or for another configuration."""


def _stream(get, fields=FIELDS):
    # canonical integer stream of all fields (names included) for the checksum
    for name, kind in fields:
        for ch in name:
            yield ord(ch)
        v = get(name)
        if kind == "i":
            yield v
        elif kind == "s":
            yield len(v)
            for ch in v:
                yield ord(ch)
        elif kind == "t":
            yield len(v)
            for x in v:
                yield x
        else:
            yield len(v)
            for s in v:
                yield len(s)
                for ch in s:
                    yield ord(ch)


def checksum_of(get, fields=FIELDS):
    """Adler-32 over each value's low 32 bits (4 bytes, little-endian)."""
    a = 1
    b = 0
    for v in _stream(get, fields):
        v &= 0xFFFFFFFF
        for _ in range(4):
            a = (a + (v & 0xFF)) % 65521
            b = (b + a) % 65521
            v >>= 8
    return (b << 16) | a


def checksum(module):
    """Checksum of a weights module (or any object with the FIELDS as attributes)."""
    return checksum_of(lambda n: getattr(module, n))


def _fail(where, msg):
    raise WeightsError("weights module %s: %s" % (where, msg))


def _get(mod, where, name, kind):
    if not hasattr(mod, name):
        _fail(where, "missing field %s" % name)
    v = getattr(mod, name)
    ok = True
    if kind == "i":
        ok = isinstance(v, int) and not isinstance(v, bool)
    elif kind == "s":
        ok = isinstance(v, str)
    elif kind == "t":
        ok = isinstance(v, tuple) and all(isinstance(x, int) for x in v)
    else:
        ok = isinstance(v, tuple) and all(isinstance(x, str) for x in v)
    if not ok:
        _fail(where, "field %s has the wrong type (%s expected)"
              % (name, {"i": "int", "s": "str", "t": "tuple of int", "n": "tuple of str"}[kind]))
    return v


def load_model(module, expect=None):
    """Validate `module` (a weights module object) and return a `Model`.

    `expect` (optional dict) pins fields the caller is built for, e.g.
    `{"FEATURES": "td3", "CHANNELS": 3, "FS": 2000}`: a mismatch raises
    WeightsError naming the field, the expected and the found value."""
    where = getattr(module, "__name__", "?")
    ver = getattr(module, "FORMAT_VERSION", None)
    if getattr(module, "FORMAT", None) == FORMAT and ver == 1:
        _fail(where, "FORMAT_VERSION 1 is an older weights module without the control calibration "
              "(version %d): refit it with `trainer fit`" % FORMAT_VERSION)
    f = {}
    for name, kind in FIELDS:
        f[name] = _get(module, where, name, kind)
    f["CHECKSUM"] = _get(module, where, "CHECKSUM", "i")
    if f["FORMAT"] != FORMAT:
        _fail(where, "FORMAT is %r, not %r: not a weights module" % (f["FORMAT"], FORMAT))
    if f["FORMAT_VERSION"] != FORMAT_VERSION:
        _fail(where, "FORMAT_VERSION %d, this device reads %d" % (f["FORMAT_VERSION"], FORMAT_VERSION))
    got = checksum_of(lambda n: f[n])
    if got != f["CHECKSUM"]:
        _fail(where, "checksum mismatch (stored 0x%08x, computed 0x%08x): the file is corrupt or was edited"
              % (f["CHECKSUM"], got))
    if expect:
        for k in expect:
            if k not in f:
                raise KeyError("load_model: cannot expect unknown field %r" % k)
            if f[k] != expect[k]:
                _fail(where, "trained for %s=%r but this device runs %s=%r"
                      % (k, f[k], k, expect[k]))
    _check(f, where)
    check_control(f, where)
    m = _arrays(f, where)
    m.quality = load_quality(module, where, f)
    # S_RUN's reference (device.quality P_RUN_REF); validated by load_quality
    m.quality_run_ref = getattr(module, RUN_REF_FIELDS[0][0], RUN_REF_PREV) if m.quality else RUN_REF_PREV
    m.gain = load_gain(module, where)
    # compiled on its own (a smaller peak on a board compiling .py at boot)
    from device import model_blocks as _blocks
    m.onset_q14 = _blocks.load_onset(module, where)
    m.speed = _blocks.load_speed(module, where, f)
    if hasattr(module, "PLAUS_CHECKSUM") or hasattr(module, "PLAUS"):
        from device.model_plausible import load_plausible   # its own module: the validator stays small
        m.plausible, m.conf_floor_q14 = load_plausible(module, where, f)
    return m


def _arrays(f, where):
    """The `Model` of the validated fields `f` (here, not in the class: this
    module is boot-only, `device.model_arrays` stays loaded)."""
    m = Model()
    m.source = where
    m.channels = f["CHANNELS"]
    m.fs = f["FS"]
    m.window = f["WINDOW"]
    m.hop = f["HOP"]
    m.adc_min = f["ADC_MIN"]
    m.adc_max = f["ADC_MAX"]
    m.electrodes = f["ELECTRODES"]
    m.features = f["FEATURES"]
    m.features_version = f["FEATURES_VERSION"]
    m.feature_params = f["FEATURE_PARAMS"]
    m.transform = f["TRANSFORM"]
    m.class_names = f["CLASS_NAMES"]
    m.n_in = f["N_IN"]
    m.n_hidden = f["N_HIDDEN"]
    m.n_out = f["N_OUT"]
    m.checksum = f["CHECKSUM"]
    m.dims = array("i", (m.n_in, m.n_hidden, m.n_out, 1 if m.transform == "log2" else 0, f["F1"], f["F2"]))
    w16 = array("h")
    for name in ("PRE", "OFF", "MUL", "W1", "W2"):
        for v in f[name]:
            w16.append(v)
    m.w16 = w16
    b32 = array("i")
    for name in ("B1", "B2"):
        for v in f[name]:
            b32.append(v + config.BIAS_OFFSET)
    m.b32 = b32
    m.z16 = array("h", bytes(2 * (m.n_in + m.n_hidden)))
    m.vote_n = f["VOTE_N"]
    m.onset_k = f["ONSET_K"]
    m.conf_min_q14 = f["CONF_MIN_Q14"]
    m.rest_gate_q4 = f["REST_GATE_Q4"]
    m.plausible = None       # device.plausible limits (device.model_plausible.load_plausible)
    m.conf_floor_q14 = ()    # per-class confidence floors (device.gate), () none
    return m


# --- front-end gain (information: hal_sim runs its board at it; trainer fit writes it) ---
GAIN_FIELDS = (("GAIN", "i"),)
LEGACY_GAIN = 1000                 # V/V: a module without GAIN (every one before the field: the paper's gain)
GAIN_MAX = 1000000                 # V/V, sanity bound


def load_gain(module, where):
    """The validated GAIN of `module` (V/V, 0 = unknown), LEGACY_GAIN if it has none."""
    if not hasattr(module, "GAIN_CHECKSUM"):
        if hasattr(module, "GAIN"):
            _fail(where, "has GAIN but no GAIN_CHECKSUM")
        return LEGACY_GAIN
    g = _get(module, where, "GAIN", "i")
    stored = _get(module, where, "GAIN_CHECKSUM", "i")
    got = checksum_of(lambda n: g, GAIN_FIELDS)
    if got != stored:
        _fail(where, "GAIN_CHECKSUM mismatch (stored 0x%08x, computed 0x%08x): the file is corrupt or was edited"
              % (stored, got))
    if not 0 <= g <= GAIN_MAX:
        _fail(where, "GAIN %d outside 0..%d (V/V, 0 = unknown)" % (g, GAIN_MAX))
    return g


# --- signal-quality limits (device.quality; written by trainer.quality) ---
#: per-channel limits, one tuple of CHANNELS ints each, then QUALITY_CHECKSUM
#: (`checksum_of(get, QUALITY_FIELDS)`). Optional as a block: a module without
#: them (older weights) gets `quality = None`, and the device then keeps only
#: the rail and flat rules of hand_config.
QUALITY_FIELDS = tuple((n, "t") for n in LIMIT_FIELDS)
#: QUALITY_RUN_REF (int): the flat run's reference (`device.quality` S_RUN):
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
    (channel-major, `device.quality` L_* order; the check reads it in place),
    or None if the module has none. `f`: the
    already validated main fields."""
    if not hasattr(module, "QUALITY_CHECKSUM"):
        for n, _ in QUALITY_FIELDS + RUN_REF_FIELDS:
            if hasattr(module, n):
                _fail(where, "has %s but no QUALITY_CHECKSUM" % n)
        return None
    q = {}
    fields = quality_fields(hasattr(module, RUN_REF_FIELDS[0][0]))
    for n, kind in fields:
        q[n] = _get(module, where, n, kind)
    stored = _get(module, where, "QUALITY_CHECKSUM", "i")
    got = checksum_of(lambda n: q[n], fields)
    if got != stored:
        _fail(where, "QUALITY_CHECKSUM mismatch (stored 0x%08x, computed 0x%08x): the file is corrupt or was edited"
              % (stored, got))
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


def check_control(f, where):
    """The control calibration fields of a weights module (dict `f`): VOTE_N
    0..32 and ONSET_K 0..VOTE_N (0 = hand_config default; both or neither);
    CONF_MIN_Q14 () or one 0..16384 per class; REST_GATE_Q4 () or one per
    channel, 0..16 * ADC span (a MAD above the span cannot occur)."""
    n, k = f["VOTE_N"], f["ONSET_K"]
    if not 0 <= n <= 32:
        _fail(where, "VOTE_N %d outside 0..32 (0 = device default)" % n)
    if (n == 0) != (k == 0) or not 0 <= k <= n:
        _fail(where, "ONSET_K %d must be 1..VOTE_N (%d), or both 0 (device defaults)" % (k, n))
    conf = f["CONF_MIN_Q14"]
    if conf and len(conf) != f["N_OUT"]:
        _fail(where, "CONF_MIN_Q14 has %d values for %d classes" % (len(conf), f["N_OUT"]))
    for v in conf:
        if not 0 <= v <= config.CONF_ONE:
            _fail(where, "CONF_MIN_Q14 value %d outside 0..%d" % (v, config.CONF_ONE))
    gate = f["REST_GATE_Q4"]
    if gate and len(gate) != f["CHANNELS"]:
        _fail(where, "REST_GATE_Q4 has %d values for %d channels" % (len(gate), f["CHANNELS"]))
    top = 16 * (f["ADC_MAX"] - f["ADC_MIN"])
    for v in gate:
        if not 0 <= v <= top:
            _fail(where, "REST_GATE_Q4 value %d outside 0..%d (16 x ADC span)" % (v, top))


def _check(f, where):
    ch = f["CHANNELS"]
    n = f["WINDOW"]
    if not 1 <= ch <= config.MAX_CHANNELS:
        _fail(where, "CHANNELS %d outside 1..%d" % (ch, config.MAX_CHANNELS))
    if not 2 <= n <= config.MAX_WINDOW:
        _fail(where, "WINDOW %d outside 2..%d" % (n, config.MAX_WINDOW))
    if not 1 <= f["HOP"] <= n:
        _fail(where, "HOP %d outside 1..WINDOW" % f["HOP"])
    if f["FS"] <= 0:
        _fail(where, "FS %d is not a sample rate" % f["FS"])
    span = f["ADC_MAX"] - f["ADC_MIN"]
    if not 0 < span <= config.MAX_SPAN:
        _fail(where, "ADC range %d..%d must span 1..%d counts" % (f["ADC_MIN"], f["ADC_MAX"], config.MAX_SPAN))
    if len(f["ELECTRODES"]) != ch:
        _fail(where, "ELECTRODES has %d entries for %d channels" % (len(f["ELECTRODES"]), ch))
    name = f["FEATURES"]
    if name not in config.FEATURE_SETS:
        _fail(where, "unknown feature set %r (this device knows %s)" % (name, ", ".join(sorted(config.FEATURE_SETS))))
    if f["FEATURES_VERSION"] != config.FEATURE_SETS[name]:
        _fail(where, "feature set %s version %d, this device computes version %d"
              % (name, f["FEATURES_VERSION"], config.FEATURE_SETS[name]))
    fp = f["FEATURE_PARAMS"]
    if name == "fd8":
        from device.features_fd import BINS_PER_CHANNEL, fd_pre     # here: a td3 board never loads fd8's code
        if n & (n - 1) or n < 8:
            _fail(where, "fd8 needs a power-of-two WINDOW >= 8, got %d" % n)
        if len(fp) != 1 + BINS_PER_CHANNEL * ch:
            _fail(where, "fd8 FEATURE_PARAMS must be (pre, %d bins), got %d values"
                  % (BINS_PER_CHANNEL * ch, len(fp)))
        if fp[0] != fd_pre(span):
            _fail(where, "fd8 input shift pre=%d is not the safe %d for a %d-count span"
                  % (fp[0], fd_pre(span), span))
        for k in fp[1:]:
            if not 0 <= k < n // 2:
                _fail(where, "fd8 bin %d outside 0..%d" % (k, n // 2 - 1))
    else:
        if len(fp) != 3 or min(fp) < 0:
            _fail(where, "FEATURE_PARAMS must be (vshift, zc_dead_zone, ssc_dead_zone) >= 0, got %r" % (fp,))
        need = var_shift(n, span)
        if fp[0] < need:
            _fail(where, "FEATURE_PARAMS vshift %d < %d needed to keep VAR below 2**30 for WINDOW %d and %d-count span"
                  % (fp[0], need, n, span))
    if f["TRANSFORM"] not in config.INPUT_TRANSFORMS:
        _fail(where, "TRANSFORM %r not one of %s" % (f["TRANSFORM"], ", ".join(config.INPUT_TRANSFORMS)))
    ni, nh, no = f["N_IN"], f["N_HIDDEN"], f["N_OUT"]
    if ni != ch * config.FEATURES_PER_CHANNEL[name]:
        _fail(where, "N_IN %d but %d channels x %d %s features = %d"
              % (ni, ch, config.FEATURES_PER_CHANNEL[name], name, ch * config.FEATURES_PER_CHANNEL[name]))
    if not (1 <= nh <= 256 and 2 <= no <= 16):
        _fail(where, "layer sizes %d-%d-%d out of range (hidden 1..256, outputs 2..16)" % (ni, nh, no))
    if len(f["CLASS_NAMES"]) != no:
        _fail(where, "CLASS_NAMES has %d names for %d outputs" % (len(f["CLASS_NAMES"]), no))
    for name_, want in (("PRE", ni), ("OFF", ni), ("MUL", ni), ("W1", nh * ni),
                        ("B1", nh), ("W2", no * nh), ("B2", no)):
        if len(f[name_]) != want:
            _fail(where, "%s has %d values, %d expected for %d-%d-%d" % (name_, len(f[name_]), want, ni, nh, no))
    for name_ in ("OFF", "MUL", "W1", "W2"):
        for v in f[name_]:
            if not -_I16 <= v <= _I16:
                _fail(where, "%s value %d outside int16 (+/-%d)" % (name_, v, _I16))
    for v in f["PRE"]:
        if not 0 <= v <= 30:
            _fail(where, "PRE value %d outside 0..30" % v)
    for name_ in ("F1", "F2"):
        if not 0 <= f[name_] <= 20:
            _fail(where, "%s %d outside 0..20" % (name_, f[name_]))
    # normalisation: t = min(u >> pre, 32767) with u < 2**30 (log2: u <= LOG2Q8_MAX),
    # so |(t - off) * mul| <= max(|off|, |t_max - off|) * |mul| must stay below 2**30
    u_max = LOG2Q8_MAX if f["TRANSFORM"] == "log2" else config.SMALL_INT - 1
    pre, off, mul = f["PRE"], f["OFF"], f["MUL"]
    for i in range(ni):
        t_max = min(u_max >> pre[i], _I16)
        if max(abs(off[i]), abs(t_max - off[i])) * abs(mul[i]) >= config.SMALL_INT:
            _fail(where, "input %d: (t - OFF) * MUL can reach %d, beyond 2**30 (OFF %d, MUL %d, t <= %d)"
                  % (i, max(abs(off[i]), abs(t_max - off[i])) * abs(mul[i]), off[i], mul[i], t_max))
    w1, b1, w2, b2 = f["W1"], f["B1"], f["W2"], f["B2"]
    for name_, bias in (("B1", b1), ("B2", b2)):
        # stored offset-binary (value + BIAS_OFFSET) in 0..2**30-1: one reading in viper and Python
        for v in bias:
            if not -_B_LIMIT <= v < _B_LIMIT:
                _fail(where, "%s value %d outside -2**29..2**29-1" % (name_, v))
    for j in range(nh):
        tot = abs(b1[j])
        for i in range(ni):
            tot += abs(w1[j * ni + i]) * config.Z_CLAMP
        if tot >= config.SMALL_INT:
            _fail(where, "hidden unit %d can reach %d, beyond 2**30 (weights too large for F1=%d)"
                  % (j, tot, f["F1"]))
    for k in range(no):
        tot = abs(b2[k])
        for j in range(nh):
            tot += abs(w2[k * nh + j]) * config.Z_ONE
        if tot >= _B_LIMIT:
            _fail(where, "output %d can reach %d, beyond 2**29 (weights too large for F2=%d)"
                  % (k, tot, f["F2"]))
