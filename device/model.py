"""Load and validate a generated weights module into a `Model`.

A weights module (written by `trainer fit`, e.g. `device/trained/weights.py`) is plain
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
      values, Q4 counts): the user's control calibration (`device.hand.gate`,
      written by `trainer fit`); 0 / () = the device's hand_config default,
      checked by `check_control`
  CHECKSUM  `checksum(module)`: Adler-32 over the canonical integer stream
Optional block (signal quality, see `device.model_quality.load_quality`): QUALITY_* per-channel
  limits, QUALITY_RUN_REF (optional in the block: the flat run's reference,
  absent in modules written before it) and QUALITY_CHECKSUM.
Optional block (front end, see `device.model_blocks.load_gain`): GAIN, the front-end voltage gain
  (V/V, 0 = unknown) of the recordings it was trained on, and GAIN_CHECKSUM;
  information for the host (the board's gain is a jumper set at fitting), a
  module without it (written before the field) reads as LEGACY_GAIN. Older
  loaders ignore both blocks. Two more optional blocks (evidence onset,
  proportional speed): `device.model_blocks`.
Optional block (plausibility, see `device.model_plausible.load_plausible`): PLAUS_* limits of the
  check `device.safety.plausible` runs (per channel, per channel pair, per class)
  and the per-class confidence floors PLAUS_CONF_FLOOR_Q14 (`device.hand.gate`),
  then PLAUS_CHECKSUM; a module without it (written before the block) gets
  `plausible = None` (no check) and no floors. Older loaders ignore it.
The checks of the main fields and of the control calibration:
`device.model_check`; checksum and field readers: `device.model_fields`.
See `device.dsp.network` for what the numbers mean. Version 1 modules (no control
calibration) are refused with a message to refit them.
"""

from array import array

from device import config
from device.model_arrays import Model  # noqa: F401  (device.model.Model)
from device.model_blocks import GAIN_FIELDS, GAIN_MAX, LEGACY_GAIN, load_gain  # noqa: F401
from device.model_check import LOG2Q8_MAX, _check, check_control  # noqa: F401
from device.model_fields import (FIELDS, FORMAT, FORMAT_VERSION, WeightsError,  # noqa: F401
                                 _fail, _get, checksum, checksum_of)
from device.model_quality import (QUALITY_FIELDS, RUN_REF_FIELDS, load_quality,  # noqa: F401
                                  quality_fields)
from device.safety.quality import LIMIT_FIELDS, RUN_REF_PREV  # noqa: F401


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
    # S_RUN's reference (device.safety.quality P_RUN_REF); validated by load_quality
    m.quality_run_ref = getattr(module, RUN_REF_FIELDS[0][0], RUN_REF_PREV) if m.quality else RUN_REF_PREV
    m.gain = load_gain(module, where)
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
    m.plausible = None       # device.safety.plausible limits (device.model_plausible.load_plausible)
    m.conf_floor_q14 = ()    # per-class confidence floors (device.hand.gate), () none
    return m
