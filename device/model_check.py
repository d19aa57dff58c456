"""Range and bound checks of a weights module's main fields (`_check`) and of
its control calibration (`check_control`), on the dict `f` that
`device.model.load_model` read (field list there)."""

from device import config
from device.dsp.features_td import var_shift
from device.model_fields import _fail

_I16 = 32767
_B_LIMIT = config.BIAS_OFFSET      # biases in -2**29..2**29-1
LOG2Q8_MAX = 30 << 8               # network.log2q8(v) for the largest feature v = 2**30 - 1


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
        from device.dsp.features_fd import BINS_PER_CHANNEL, fd_pre     # here: a td3 board never loads fd8's code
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
