"""Vectorised numpy mirror of the device features, bit-identical to
`device.dsp.features_td` (the definition; its docstring gives formulas and units).

`tests/test_features_mirror.py` checks equality with the device kernels on
random signals, worst-case square waves and the shared recordings.
"""

import numpy as np

from device import config
from device.dsp.features_fd import BFP_LIMIT, BINS_PER_CHANNEL, POWER_MAX, FFTPlan, fd_pre
from device.dsp.features_td import var_shift
from device.dsp.luts import LOG2_Q8

_LOG2 = np.asarray(LOG2_Q8, dtype=np.int64)


def default_params(feature_set, adc_min, adc_max, window, zc_dead_zone=None, ssc_dead_zone=None,
                   bins=None):
    """FEATURE_PARAMS tuple. td3/hudgins4: (vshift, zc_dead_zone, ssc_dead_zone)
    in counts, dead-zones default to 1% of the ADC span (at least 1 count).
    fd8: (pre, *bins), `bins` from `select_bins` (required)."""
    if feature_set not in config.FEATURE_SETS:
        raise ValueError("unknown feature set %r (known: %s)" % (feature_set, ", ".join(config.FEATURE_SETS)))
    span = adc_max - adc_min
    if feature_set == "fd8":
        if bins is None:
            raise ValueError("fd8 parameters need the selected bins (trainer.features.select_bins)")
        return (fd_pre(span),) + tuple(int(b) for b in np.asarray(bins).ravel())
    dz = max(1, span // 100)
    return (var_shift(window, span),
            dz if zc_dead_zone is None else int(zc_dead_zone),
            dz if ssc_dead_zone is None else int(ssc_dead_zone))


def fit_params(feature_set, emg_starts, window, adc_min, adc_max):
    """FEATURE_PARAMS for every channel of the recordings, chosen on the
    training windows where the set needs data (fd8: the bins).
    `emg_starts`: iterable of (emg [n, ch], window starts)."""
    if feature_set != "fd8":
        return default_params(feature_set, adc_min, adc_max, window)
    x = np.concatenate([windows(e, s, window, adc_min, adc_max) for e, s in emg_starts if len(s)])
    return default_params("fd8", adc_min, adc_max, window, bins=select_bins(x, adc_min, adc_max))


def subset_params(feature_set, params, chs):
    """The FEATURE_PARAMS of channels `chs` out of all-channel `params`."""
    if feature_set != "fd8":
        return tuple(params)
    bins = np.asarray(params[1:], dtype=np.int64).reshape(-1, BINS_PER_CHANNEL)
    return (int(params[0]),) + tuple(int(b) for b in bins[list(chs)].ravel())


def windows(emg, starts, window, adc_min, adc_max):
    """int64 [n_windows, channels, window] of `count - adc_min`; raises ValueError
    naming the channel if a count lies outside adc_min..adc_max."""
    emg = np.asarray(emg)
    if emg.ndim != 2:
        raise ValueError("emg must be [samples, channels], got shape %r" % (emg.shape,))
    starts = np.asarray(starts, dtype=np.int64)
    if starts.size and (starts.min() < 0 or starts.max() + window > emg.shape[0]):
        raise ValueError("window starts outside the recording (%d samples)" % emg.shape[0])
    lo, hi = emg.min(axis=0), emg.max(axis=0)
    bad = np.nonzero((lo < adc_min) | (hi > adc_max))[0]
    if bad.size:
        c = int(bad[0])
        raise ValueError("channel %d: ADC counts %d..%d outside %d..%d"
                         % (c, lo[c], hi[c], adc_min, adc_max))
    x = emg.astype(np.int64) - adc_min
    view = np.lib.stride_tricks.sliding_window_view(x, window, axis=0)  # [n-w+1, ch, w]
    return view[starts]


def _deviation(x):
    n = x.shape[-1]
    m = x.sum(axis=-1) // n
    return x - m[..., None]


def td3(x, params):
    vs = params[0]
    n = x.shape[-1]
    d = _deviation(x)
    var = ((d >> vs) ** 2).sum(axis=-1) // (n - 1)
    mad = (np.abs(d).sum(axis=-1) << 4) // n
    wl = np.abs(np.diff(x, axis=-1)).sum(axis=-1)
    return np.stack([var, mad, wl], axis=-1)


def hudgins4(x, params):
    _, zt, st = params
    n = x.shape[-1]
    d = _deviation(x)
    mav = (np.abs(d).sum(axis=-1) << 4) // n
    g = np.diff(x, axis=-1)
    ag = np.abs(g)
    wl = ag.sum(axis=-1)
    dp, dn = d[..., :-1], d[..., 1:]
    cross = ((dp > 0) & (dn < 0)) | ((dp < 0) & (dn > 0))
    zc = (cross & (ag >= zt)).sum(axis=-1)
    a, b = g[..., :-1], g[..., 1:]
    turn = ((a > 0) & (b < 0)) | ((a < 0) & (b > 0))
    ssc = (turn & ((np.abs(a) >= st) | (np.abs(b) >= st))).sum(axis=-1)
    return np.stack([mav, wl, zc, ssc], axis=-1)


def spectrum(x, pre):
    """Integer block-floating-point FFT of every window, exactly as
    `device.dsp.features_fd.fd8`: (re, im, e) with re, im int64 [..., N] after the
    last stage (bins in natural order) and the exponent e [...]."""
    n = x.shape[-1]
    plan = FFTPlan(n, 1, (pre,) + (0,) * BINS_PER_CHANNEL)
    rev = np.asarray(plan.rev, dtype=np.int64)
    tw = np.asarray(plan.tw, dtype=np.int64)
    half = n // 2
    re = _deviation(x)[..., rev] >> pre
    im = np.zeros_like(re)
    e = np.zeros(re.shape[:-1], dtype=np.int64)
    h = 1
    while h < n:
        mx = np.maximum(np.abs(re).max(axis=-1), np.abs(im).max(axis=-1))
        sh = np.zeros_like(e)
        while np.any((mx >> sh) > BFP_LIMIT):
            sh += (mx >> sh) > BFP_LIMIT
        e += sh
        re >>= sh[..., None]
        im >>= sh[..., None]
        step = half // h
        ia = (np.arange(0, n, 2 * h)[:, None] + np.arange(h)[None, :]).ravel()
        ib = ia + h
        k = np.tile(np.arange(h) * step, n // (2 * h))
        cw, sw = tw[k], tw[half + k]
        br, bi = re[..., ib], im[..., ib]
        tr = (br * cw + bi * sw + 8192) >> 14
        ti = (bi * cw - br * sw + 8192) >> 14
        ar, ai = re[..., ia], im[..., ia]
        re[..., ia], im[..., ia] = ar + tr, ai + ti
        re[..., ib], im[..., ib] = ar - tr, ai - ti
        h *= 2
    return re, im, e


def power(re, im, e):
    """Bin power as the device computes it: ((re**2 >> 1) + (im**2 >> 1)) << 2e,
    saturated at 2**30 - 1."""
    pw = ((re * re) >> 1) + ((im * im) >> 1)
    sh = 2 * e[..., None]
    lim = POWER_MAX >> np.minimum(sh, 62)
    return np.where(pw > lim, POWER_MAX, pw << np.minimum(sh, 62))


def fd8(x, params):
    pre = params[0]
    ch = x.shape[-2]
    bins = np.asarray(params[1:], dtype=np.int64).reshape(ch, BINS_PER_CHANNEL)
    p = power(*spectrum(x, pre))                       # [nw, ch, N]
    return np.take_along_axis(p, np.broadcast_to(bins, p.shape[:-2] + bins.shape), axis=-1)


def select_bins(x, adc_min, adc_max):
    """The paper's choice: per channel, the 8 bins (of 0..N/2-1) with the highest
    mean power over the training windows `x` ([nw, ch, N] of count - adc_min).
    Ties go to the lower bin; bins are returned ascending, [ch, 8]."""
    n = x.shape[-1]
    mean = power(*spectrum(x, fd_pre(adc_max - adc_min)))[..., : n // 2].mean(axis=0)  # [ch, N/2]
    order = np.argsort(-mean, axis=-1, kind="stable")[:, :BINS_PER_CHANNEL]
    return np.sort(order, axis=-1)


KERNELS = {"td3": td3, "hudgins4": hudgins4, "fd8": fd8}


def extract(emg, starts, window, feature_set="td3", adc_min=config.ADC_MIN,
            adc_max=config.ADC_MAX, params=None):
    """Features of the windows emg[s:s+window] for s in `starts`:
    int64 [n_windows, channels * per_channel], channel-major."""
    if params is None:
        params = default_params(feature_set, adc_min, adc_max, window)
    x = windows(emg, starts, window, adc_min, adc_max)
    f = KERNELS[feature_set](x, params)           # [nw, ch, per]
    return f.reshape(f.shape[0], -1).astype(np.int64)


def log2q8(v):
    """Vectorised `device.dsp.network.log2q8`: log2(1 + v) in Q8, v in 0..2**30."""
    x = np.asarray(v, dtype=np.int64) + 1
    b = np.zeros_like(x)
    for k in range(1, 32):
        b += (x >> k) > 0
    hi = (x >> np.maximum(b - 7, 0)) & 127
    lo = (x << np.maximum(7 - b, 0)) & 127
    return (b << 8) + _LOG2[np.where(b >= 7, hi, lo)]


GAIN_EXPONENT = {"td3": (2, 1, 1), "hudgins4": (1, 1, 0, 0), "fd8": (2,) * BINS_PER_CHANNEL}


def gain_shift_q8(feature_set, n_channels, gain):
    """Change of each log2-transformed feature (Q8) when the EMG amplitude is
    multiplied by `gain`: 256 * e * log2(gain), e = the feature's power of the
    amplitude (VAR and bin power 2, MAD/MAV and WL 1, ZC and SSC 0). Exact for
    large features (log2(1 + v) ~ log2 v), the training-time amplitude augmentation."""
    e = np.tile(np.asarray(GAIN_EXPONENT[feature_set], dtype=np.float64), n_channels)
    return np.round(256.0 * e * np.log2(gain)).astype(np.int64)


def transform(feats, kind):
    """The device's network input transform: "log2" (log2(1+v), Q8) or "linear"."""
    if kind == "log2":
        return log2q8(feats)
    if kind == "linear":
        return np.asarray(feats, dtype=np.int64)
    raise ValueError("unknown transform %r (log2 or linear)" % kind)
