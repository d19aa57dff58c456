"""Fixed-point network: device kernel == numpy emulation, tansig accuracy,
bounds under extreme weights, and weights-module validation."""

import math
import types
from array import array

import numpy as np
import pytest

from device import config
from device.dsp import network
from device import model as dmodel
from device.trained import weights as default_weights
from device.model import WeightsError, load_model
from trainer import export as E
from trainer import features as F

SMALL = 1 << 30
META = dict(n_channels=3, fs=2000, window=128, hop=64, adc_min=0, adc_max=4095,
            feature_set="td3", feature_params=F.default_params("td3", 0, 4095, 128),
            transform="log2", class_names=config.CLASS_NAMES)


def as_module(fields, name="test_weights"):
    mod = types.ModuleType(name)
    for k, v in fields.items():
        setattr(mod, k, v)
    return mod


def random_qm(rng, scale=1.0, meta=META, nh=10):
    nf = meta["n_channels"] * config.FEATURES_PER_CHANNEL[meta["feature_set"]]
    W1 = rng.normal(0, scale, (nh, nf))
    b1 = rng.normal(0, scale, nh)
    W2 = rng.normal(0, scale, (5, nh))
    b2 = rng.normal(0, scale, 5)
    mean = rng.uniform(1000, 4000, nf)
    std = rng.uniform(100, 800, nf)
    return E.quantize(W1, b1, W2, b2, mean, std, meta)


def device_predict(qm, feats):
    m = load_model(as_module(qm.fields))
    out = array("i", [0] * (2 * m.n_out + 1))
    cls, conf, logits = [], [], []
    for row in feats:
        f = array("i", [int(v) for v in row])
        cls.append(network.mlp(m, f, out))
        conf.append(out[m.n_out])
        logits.append(list(out[:m.n_out]))
    return np.array(cls), np.array(conf), np.array(logits)


def test_tansig_lut_max_error():
    worst = 0.0
    for a in range(-40000, 40001, 7):
        worst = max(worst, abs(network.tansig_q12(a) / 4096 - math.tanh(a / 4096)))
    assert worst <= 4.5e-4          # documented in device.dsp.network: 257 entries, <= 4.1e-4 measured
    assert network.tansig_q12(1 << 29) == 4096 and network.tansig_q12(-(1 << 29)) == -4096


@pytest.mark.parametrize("scale", [0.3, 1.0, 3.0])
def test_emulation_equals_device_kernel(scale):
    rng = np.random.default_rng(int(scale * 10))
    qm = random_qm(rng, scale)
    feats = rng.integers(0, 1 << 22, size=(300, 9))
    feats[:10] = 0
    feats[10:20] = SMALL - 1
    want_cls, want_conf, want_logits = device_predict(qm, feats)
    cls, conf = qm.predict(feats)
    np.testing.assert_array_equal(cls, want_cls)
    np.testing.assert_array_equal(conf, want_conf)
    np.testing.assert_array_equal(qm.forward(feats)["logits"], want_logits)
    assert np.all((conf > 0) & (conf <= config.CONF_ONE))


def test_float_and_integer_networks_agree():
    """The integer network tracks the float one it was quantised from."""
    rng = np.random.default_rng(3)
    W1, b1 = rng.normal(0, 1, (10, 9)), rng.normal(0, 0.5, 10)
    W2, b2 = rng.normal(0, 2, (5, 10)), rng.normal(0, 0.5, 5)
    feats = rng.integers(10, 1 << 20, size=(2000, 9))
    u = F.transform(feats, "log2").astype(float)
    mean, std = u.mean(0), u.std(0)
    qm = E.quantize(W1, b1, W2, b2, mean, std, META)
    z = (u - mean) / std
    logits = np.tanh(z @ W1.T + b1) @ W2.T + b2
    p = np.exp(logits - logits.max(1, keepdims=True))
    p /= p.sum(1, keepdims=True)
    cls, conf = qm.predict(feats)
    assert (cls == logits.argmax(1)).mean() >= 0.99
    assert np.abs(conf / config.CONF_ONE - p.max(1)).max() < 0.03


def test_extreme_weights_keep_intermediates_in_range():
    """Weights at the validator's limit with saturated inputs stay inside 2**30."""
    nf, nh = 9, 10
    wmax = (SMALL - 1) // (nf * config.Z_CLAMP)        # largest equal |weight| per row
    w1 = np.full((nh, nf), wmax)
    w1[::2] = -wmax
    # largest bias the bound admits
    b1 = np.full(nh, SMALL - 1 - nf * wmax * config.Z_CLAMP)
    w2 = np.full((5, nh), (config.BIAS_OFFSET - 1) // (nh * config.Z_ONE) - 1)
    b2 = np.zeros(5, dtype=np.int64)
    # (t - OFF) * MUL < 2**30 for log2 inputs t <= LOG2Q8_MAX
    MUL_MAX = (SMALL - 1) // (dmodel.LOG2Q8_MAX + 32767)
    fields = dict(E.quantize(np.zeros((nh, nf)), np.zeros(nh), np.zeros((5, nh)), np.zeros(5),
                             np.zeros(nf), np.ones(nf), META).fields)
    fields.update(W1=tuple(int(v) for v in w1.ravel()), B1=tuple(int(v) for v in b1),
                  W2=tuple(int(v) for v in w2.ravel()), B2=tuple(int(v) for v in b2),
                  OFF=(-32767,) * nf, MUL=(MUL_MAX,) * nf, F1=0, F2=0)
    fields["CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n])
    load_model(as_module(fields))      # accepted: exactly at the bound
    qm = E.QuantModel(fields, META)
    feats = np.array([[SMALL - 1] * nf, [0] * nf, [SMALL - 1, 0] * 4 + [7]])
    tr = qm.forward(feats)
    for name in ("z", "acc1", "h", "logits"):
        assert np.abs(tr[name]).max() < SMALL, name
    _, _, logits = device_predict(qm, feats)
    np.testing.assert_array_equal(logits, tr["logits"])
    # one step past the bound is refused
    bad = dict(fields, B1=(fields["B1"][0] + 1,) + fields["B1"][1:])
    bad["CHECKSUM"] = dmodel.checksum_of(lambda n: bad[n])
    with pytest.raises(WeightsError, match="hidden unit 0 can reach"):
        load_model(as_module(bad))
    bad = dict(fields, MUL=(MUL_MAX + 1,) + fields["MUL"][1:])
    bad["CHECKSUM"] = dmodel.checksum_of(lambda n: bad[n])
    with pytest.raises(WeightsError, match=r"input 0: \(t - OFF\) \* MUL can reach"):
        load_model(as_module(bad))


def fields_of(mod):
    f = {name: getattr(mod, name) for name, _ in dmodel.FIELDS}
    f["CHECKSUM"] = mod.CHECKSUM
    return f


def resigned(f, **changes):
    f = dict(f, **changes)
    f["CHECKSUM"] = dmodel.checksum_of(lambda n: f[n])
    return as_module(f)


def test_default_weights_load_and_are_consistent():
    m = load_model(default_weights)
    assert (m.channels, m.fs, m.window) == (3, 2000, 128)
    assert (m.n_in, m.n_hidden, m.n_out) == (9, 10, 5)
    assert m.class_names == config.CLASS_NAMES
    assert dmodel.checksum(default_weights) == default_weights.CHECKSUM


@pytest.mark.parametrize("change,match", [
    (dict(W1=None), "checksum mismatch"),
    (dict(FORMAT="something-else"), "not a weights module"),
    (dict(FEATURES="fd16"), "unknown feature set 'fd16'"),
    (dict(FEATURES="fd8"), "fd8 FEATURE_PARAMS must be"),
    (dict(FEATURES_VERSION=7), "version 7"),
    (dict(N_IN=12), "N_IN 12"),
    (dict(CLASS_NAMES=("a", "b")), "CLASS_NAMES has 2 names"),
    (dict(FEATURE_PARAMS=(-1, 0, 0)), "FEATURE_PARAMS"),
    (dict(ADC_MIN=-32768, ADC_MAX=32767), "vshift 0 < 4"),
    (dict(MUL=(40000,) * 9), "MUL value 40000 outside int16"),
    (dict(W2=(1, 2)), "W2 has 2 values"),
])
def test_bad_weights_modules_are_refused_with_a_named_reason(change, match):
    f = fields_of(default_weights)
    if change == dict(W1=None):        # corrupt one weight without re-signing
        w = list(f["W1"])
        w[3] += 1
        mod = as_module(dict(f, W1=tuple(w)))
    else:
        mod = resigned(f, **change)
    with pytest.raises(WeightsError, match=match):
        load_model(mod)


def test_missing_field_and_wrong_type_are_named():
    f = fields_of(default_weights)
    del f["B2"]
    with pytest.raises(WeightsError, match="missing field B2"):
        load_model(as_module(f))
    f = fields_of(default_weights)
    f["W1"] = list(f["W1"])
    with pytest.raises(WeightsError, match="W1 has the wrong type"):
        load_model(as_module(f))


def test_expectations_pin_the_configuration():
    with pytest.raises(WeightsError, match="trained for FS=2000 but this device runs FS=1000"):
        load_model(default_weights, expect={"FS": 1000})
    with pytest.raises(WeightsError, match="FEATURES='td3' but this device runs FEATURES='hudgins4'"):
        load_model(default_weights, expect={"FEATURES": "hudgins4"})
    assert load_model(default_weights, expect={"FEATURES": "td3", "CHANNELS": 3}).channels == 3


def test_written_module_roundtrips_and_truncated_file_is_refused(tmp_path):
    qm = random_qm(np.random.default_rng(5))
    p = E.write_weights_module(tmp_path / "w.py", qm, header="test")
    assert E.render(qm, "test") == p.read_text()
    m = load_model(E.load_weights_module(p))
    assert m.checksum == qm.fields["CHECKSUM"]
    text = p.read_text()
    (tmp_path / "t.py").write_text(text[: len(text) // 2])
    with pytest.raises(WeightsError):
        load_model(E.load_weights_module(tmp_path / "t.py"))
    # truncated at a line boundary: still valid Python, but fields are missing
    lines = text.splitlines(keepends=True)
    (tmp_path / "u.py").write_text("".join(lines[:20]))
    with pytest.raises(WeightsError, match="missing field"):
        load_model(E.load_weights_module(tmp_path / "u.py"))


def test_luts_module_is_generated():
    from pathlib import Path
    from trainer import gen_luts
    dsp = Path(__file__).resolve().parents[1] / "device" / "dsp"
    assert sorted(gen_luts.FILES) == ["luts.py", "luts_fft.py"]
    for file in gen_luts.FILES:
        assert (dsp / file).read_text() == gen_luts.render(file)


def test_viper_bias_offset_matches_config():
    from pathlib import Path
    src = (Path(__file__).resolve().parents[1] / "device" / "dsp" / "network_viper.py").read_text()
    assert "_BIAS = const(0x%X)" % config.BIAS_OFFSET in src
    assert network._BIAS == config.BIAS_OFFSET
