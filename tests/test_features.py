"""Device integer features == numpy mirror, bounds, and the float reference."""

from array import array
from pathlib import Path

import numpy as np
import pytest

from device.dsp import features_td
from device.dsp.features_td import P_SIZE, var_shift
from trainer import features as F

DATA = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "3dc"
SMALL = 1 << 30


def device_features(emg, starts, window, feature_set, adc_min, params):
    """Run the device's pure-Python kernel on each window (buffer = one window per channel)."""
    emg = np.asarray(emg, dtype=np.int64) - adc_min
    ch = emg.shape[1]
    per = 3 if feature_set == "td3" else 4
    kern = getattr(features_td, feature_set)
    p = array("i", [0] * P_SIZE)
    p[0], p[1], p[2] = window, window, ch
    p[3], p[4], p[5] = params
    p[6] = int(emg.max()) if emg.size else 0      # (rail counts are not part of the mirror)
    out = array("i", [0] * (ch * per + 2 * ch))
    rows = []
    for s in starts:
        buf = array("H", emg[s:s + window].T.ravel().tolist())
        kern(buf, 0, p, out)
        rows.append(list(out[:ch * per]))
    return np.array(rows, dtype=np.int64)


CONFIGS = [
    # (adc_min, adc_max, window, channels)
    (0, 4095, 128, 3),
    (-32768, 32767, 128, 4),
    (0, 1023, 100, 2),
    (0, 4095, 256, 3),
]


@pytest.mark.parametrize("feature_set", ["td3", "hudgins4"])
@pytest.mark.parametrize("adc_min,adc_max,window,ch", CONFIGS)
def test_mirror_equals_device_on_random_signals(feature_set, adc_min, adc_max, window, ch):
    rng = np.random.default_rng(window + ch)
    n = window * 6
    mid = (adc_min + adc_max) // 2
    amp = (adc_max - adc_min) // 2
    scale = rng.uniform(0.01, 1.0, size=(n, ch))
    emg = np.clip(mid + rng.normal(0, 1, (n, ch)) * amp * scale, adc_min, adc_max).astype(np.int64)
    emg[: window // 2, 0] = adc_max   # a saturated stretch
    starts = np.arange(0, n - window + 1, window // 3)
    params = F.default_params(feature_set, adc_min, adc_max, window)
    want = device_features(emg, starts, window, feature_set, adc_min, params)
    got = F.extract(emg, starts, window, feature_set, adc_min, adc_max, params)
    np.testing.assert_array_equal(got, want)


def worst_case_signals(adc_min, adc_max, window, rng):
    """Full-scale square waves (several periods), rail-to-rail noise, rails, one spike."""
    t = np.arange(window)
    sigs = []
    for period in (2, 3, 4, 8, window):
        sq = np.where((t // max(1, period // 2)) % 2 == 0, adc_max, adc_min)
        sigs.append(sq)
    sigs.append(rng.choice([adc_min, adc_max], size=window))
    sigs.append(rng.integers(adc_min, adc_max + 1, size=window))
    sigs.append(np.full(window, adc_max))
    spike = np.full(window, adc_min)
    spike[window // 2] = adc_max
    sigs.append(spike)
    return np.stack(sigs)


@pytest.mark.parametrize("adc_min,adc_max,window", [(0, 4095, 128), (-32768, 32767, 128),
                                                    (0, 65535, 1024), (0, 4095, 512)])
def test_feature_intermediates_stay_in_small_int_range(adc_min, adc_max, window):
    rng = np.random.default_rng(1)
    sigs = worst_case_signals(adc_min, adc_max, window, rng)
    vs = var_shift(window, adc_max - adc_min)
    x = sigs.astype(np.int64) - adc_min
    s = x.sum(axis=1)
    d = x - (s // window)[:, None]
    sq = ((d >> vs) ** 2).sum(axis=1)
    mad_num = np.abs(d).sum(axis=1) << 4
    wl = np.abs(np.diff(x, axis=1)).sum(axis=1)
    for name, v in (("sum", s), ("sum sq", sq), ("16*sum|d|", mad_num), ("wl", wl)):
        assert np.abs(v).max() < SMALL, name
    # one shift less would overflow on the square wave: the shift is the smallest that works
    if vs > 0:
        sq_less = ((d >> (vs - 1)) ** 2).sum(axis=1)
        bound_less = ((window * (adc_max - adc_min) ** 2 // 4 + window) // 4 ** (vs - 1))
        assert sq_less.max() >= SMALL or bound_less >= SMALL
    # and the device kernel gives the same values on these inputs
    params = F.default_params("td3", adc_min, adc_max, window)
    emg = sigs.T
    for c in range(emg.shape[1]):
        col = emg[:, [c]]
        got = F.extract(col, [0], window, "td3", adc_min, adc_max, params)
        want = device_features(col, [0], window, "td3", adc_min, params)
        np.testing.assert_array_equal(got, want)


def test_float_reference_within_documented_tolerance():
    """Paper formulas in float64 vs integer features (tolerances from features_td's docstring)."""
    rng = np.random.default_rng(7)
    window = 128
    for adc_min, adc_max in ((0, 4095), (-32768, 32767)):
        emg = np.clip(rng.normal((adc_min + adc_max) / 2, 300, (window * 20, 3)), adc_min, adc_max).astype(np.int64)
        starts = np.arange(0, emg.shape[0] - window + 1, 64)
        params = F.default_params("td3", adc_min, adc_max, window)
        vs = params[0]
        feats = F.extract(emg, starts, window, "td3", adc_min, adc_max, params).reshape(len(starts), 3, 3)
        x = F.windows(emg, starts, window, adc_min, adc_max).astype(np.float64)
        var = x.var(axis=-1, ddof=1)
        mad = np.abs(x - x.mean(axis=-1, keepdims=True)).mean(axis=-1)
        wl = np.abs(np.diff(x, axis=-1)).sum(axis=-1)
        var_int = feats[..., 0] * 4.0 ** vs
        tol = window / (window - 1) * (2 ** (vs + 1) * mad + 4 ** vs) + 2 * 4 ** vs
        assert np.all(np.abs(var_int - var) <= tol)
        # MAD about the floor mean: within 1 count (the floor mean is < 1 count off), plus Q4 floor
        assert np.all(np.abs(feats[..., 1] / 16 - mad) <= 1 + 1 / 16)
        np.testing.assert_array_equal(feats[..., 2], wl.astype(np.int64))


def test_log2_transform_mirror_and_accuracy():
    from device.dsp.network import log2q8
    vals = np.unique(np.concatenate([np.arange(0, 600), (1 << np.arange(31)) - 1,
                                     np.random.default_rng(0).integers(0, SMALL - 1, 2000)]))
    vals = vals[vals < SMALL - 1]
    got = F.log2q8(vals)
    np.testing.assert_array_equal(got, [log2q8(int(v)) for v in vals])
    exact = np.log2(vals + 1.0) * 256
    assert np.all(exact - got >= -0.5) and np.all(exact - got <= 3.5)


def test_out_of_range_counts_name_the_channel():
    emg = np.zeros((200, 3), dtype=np.int64)
    emg[50, 2] = 4096
    with pytest.raises(ValueError, match="channel 2"):
        F.extract(emg, [0], 128, "td3", 0, 4095)


@pytest.mark.skipif(not DATA.is_dir(), reason="shared 3dc dataset absent")
@pytest.mark.parametrize("feature_set", ["td3", "hudgins4"])
def test_mirror_equals_device_on_shared_recording(feature_set):
    d = np.load(DATA / "p03_train.npz")
    emg = d["emg"][:, [0, 3, 7]].astype(np.int64)
    seg0, n0 = int(d["segment_starts"][5]), int(d["segment_lengths"][5])
    starts = np.arange(seg0, seg0 + n0 - 128 + 1, 64)[:40]
    params = F.default_params(feature_set, -32768, 32767, 128)
    want = device_features(emg, starts, 128, feature_set, -32768, params)
    got = F.extract(emg, starts, 128, feature_set, -32768, 32767, params)
    np.testing.assert_array_equal(got, want)


def test_ring_wrap_constants_match_the_small_int_bound():
    from device import config, ringbuf
    assert ringbuf._MASK == config.SMALL_INT - 1 and ringbuf._HALF == config.SMALL_INT >> 1
