"""fd8: integer FFT features == numpy mirror, vs numpy's float FFT, bounds,
and feature-set mismatches refused."""

from array import array

import numpy as np
import pytest

import types
from pathlib import Path

from device.dsp import features_fd as D
from device import model as dmodel
from device.trained import weights, weights_fd
from device.model import WeightsError, load_model
from trainer import features as F

CONFIGS = [(0, 4095, 128), (-32768, 32767, 128), (0, 4095, 1024), (0, 4095, 16), (0, 1023, 64)]


def signals(lo, hi, n, rng, windows=12):
    emg = np.clip(rng.normal((lo + hi) / 2, (hi - lo) / 8 * rng.uniform(0.01, 1, (n * windows, 1)),
                             (n * windows, 3)), lo, hi).astype(np.int64)
    t = np.arange(n)
    emg[:n, 1] = np.where(t % 2, hi, lo)                      # Nyquist square wave
    emg[n:2 * n, 2] = np.where((t // (n // 8)) % 2, hi, lo)   # low-frequency square wave
    emg[2 * n:3 * n, 0] = np.round((lo + hi) / 2 + (hi - lo) / 2 * np.cos(2 * np.pi * 5 * t / n))
    return emg


@pytest.mark.parametrize("lo,hi,n", CONFIGS)
def test_fd8_mirror_equals_device_kernel(lo, hi, n):
    rng = np.random.default_rng(n)
    emg = signals(lo, hi, n, rng)
    starts = np.arange(0, emg.shape[0] - n + 1, n // 2)
    x = F.windows(emg, starts, n, lo, hi)
    params = F.default_params("fd8", lo, hi, n, bins=F.select_bins(x, lo, hi))
    got = F.extract(emg, starts, n, "fd8", lo, hi, params)
    plan = D.FFTPlan(n, 3, params, n)
    out = array("i", [0] * 30)
    want = []
    for s in starts:
        D.fd8(array("H", (emg[s:s + n] - lo).T.ravel().tolist()), 0, plan, out)
        want.append(list(out[:24]))
    np.testing.assert_array_equal(got, np.array(want))


@pytest.mark.parametrize("lo,hi,n", CONFIGS)
def test_fft_parts_bounded_and_close_to_numpy(lo, hi, n):
    """Every part stays within the int16 scratch bound (so squares < 2**30), and
    each part is within 1 % of the window's largest |X| from numpy (documented)."""
    rng = np.random.default_rng(n + 1)
    emg = signals(lo, hi, n, rng)
    starts = np.arange(0, emg.shape[0] - n + 1, n // 4)
    x = F.windows(emg, starts, n, lo, hi)
    pre = D.fd_pre(hi - lo)
    re, im, e = F.spectrum(x, pre)
    assert max(np.abs(re).max(), np.abs(im).max()) <= D.PART_LIMIT
    assert F.power(re, im, e).max() < 1 << 30
    assert e.max() > 0 and e.min() == 0        # full-scale windows scaled, quiet ones not
    scale = 2.0 ** (pre + e)[..., None]
    X = np.fft.fft(x - (x.sum(-1) // n)[..., None], axis=-1)
    err = np.maximum(np.abs(re * scale - X.real), np.abs(im * scale - X.imag))
    assert np.all(err <= 0.01 * np.abs(X).max(axis=-1, keepdims=True))


def test_quiet_windows_keep_full_resolution():
    """Block floating point: a rest-level window is transformed unscaled."""
    n = 128
    rng = np.random.default_rng(4)
    emg = np.clip(np.round(2048 + rng.normal(0, 20, (n, 3))), 0, 4095).astype(np.int64)
    x = F.windows(emg, [0], n, 0, 4095)
    re, im, e = F.spectrum(x, D.fd_pre(4095))
    assert e.max() == 0
    X = np.fft.fft(x - (x.sum(-1) // n)[..., None], axis=-1)
    # unscaled: the rounding of 7 stages stays within log2(N) counts of the exact DFT
    assert np.abs(re - X.real).max() <= np.log2(n) and np.abs(im - X.imag).max() <= np.log2(n)


def test_bin_selection_prefers_power_and_breaks_ties_low():
    n = 128
    t = np.arange(n * 8)
    rng = np.random.default_rng(2)
    tone = 2048 + 600 * np.sin(2 * np.pi * 20 * t / n) + 300 * np.sin(2 * np.pi * 45 * t / n)
    emg = np.stack([tone + rng.normal(0, 5, t.size), np.full(t.size, 2048.0), tone], axis=1)
    emg = np.clip(np.round(emg), 0, 4095).astype(np.int64)
    x = F.windows(emg, np.arange(0, emg.shape[0] - n + 1, 64), n, 0, 4095)
    bins = F.select_bins(x, 0, 4095)
    assert {20, 45} <= set(bins[0]) and {20, 45} <= set(bins[2])
    np.testing.assert_array_equal(bins[1], np.arange(8))     # all-zero channel: ties -> lowest bins
    assert np.all(np.diff(bins, axis=1) > 0)


def test_feature_set_mismatches_are_refused_both_ways():
    with pytest.raises(WeightsError, match="trained for FEATURES='td3' but this device runs FEATURES='fd8'"):
        load_model(weights, expect={"FEATURES": "fd8"})
    with pytest.raises(WeightsError, match="trained for FEATURES='fd8' but this device runs FEATURES='td3'"):
        load_model(weights_fd, expect={"FEATURES": "td3"})
    m = load_model(weights_fd, expect={"FEATURES": "fd8"})
    assert (m.n_in, m.n_hidden, m.n_out) == (24, 10, 5)


def test_unsafe_input_shift_is_refused():
    f = {name: getattr(weights_fd, name) for name, _ in dmodel.FIELDS}
    f["FEATURE_PARAMS"] = (1,) + f["FEATURE_PARAMS"][1:]
    f["CHECKSUM"] = dmodel.checksum_of(lambda n: f[n])
    mod = types.ModuleType("bad_fd")
    for k, v in f.items():
        setattr(mod, k, v)
    with pytest.raises(WeightsError, match="input shift pre=1 is not the safe 0"):
        load_model(mod)


def test_viper_constants_match_their_definitions():
    src = (Path(__file__).resolve().parents[1] / "device" / "dsp" / "features_fd_viper.py").read_text()
    assert "_BFP_LIMIT = const(%d)" % D.BFP_LIMIT in src
    assert "_POWER_MAX = const(0x%X)" % D.POWER_MAX in src
