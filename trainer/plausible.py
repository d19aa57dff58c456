"""The user's plausibility limits and confidence floors, fitted on the training recording.

`fit_block(recs, chs, fields)` runs the device's own kernels (features,
network, signal-quality figures; the module `device.safety.plausible` documents the
rules) over every window of every recorded segment of the training
recordings, as the device sees them, and picks the PLAUS_* fields of the
weights module whose quantised `fields` it is given:

  PLAUS_ACT_MAX_Q4   max activity x m            (m: the margin below)
  PLAUS_ACT_MIN_Q4   min activity / m
  PLAUS_SPIKE        the largest second difference of the training hops x m
                     (real dry electrodes make isolated spikes: only a jump larger
                     than all of them counts)
  PLAUS_MAINS_ACT_Q4 the rest windows' median activity (the level of a
                     relaxed arm; the rest gate sits above it)
  PLAUS_MAINS_Q8     min S_MAINS of the windows at or above that level / m
  PLAUS_SHORT_Q8     per channel pair: min ratio / m
  PLAUS_WHITE_Q8     max whiteness x m, but at most WHITE_CAP_Q8 unless the
                     training max x WHITE_MIN_X is above it (a stuck ADC's
                     quantised white noise is 1.33-1.46 x 256: the cap keeps
                     the rule able to see it, the floor keeps it off the
                     user's own data, e.g. 1 kHz recordings whose EMG is
                     nearly white)
  PLAUS_MU, ISD      per class, over the windows the network calls that class:
                     the mean and 65536 / standard deviation of each normalised
                     input (sd at least SD_FLOOR_Q12)
  PLAUS_DIST_MAX     per class: max D of those windows x m (D: device.safety.plausible)
  PLAUS_CONF_FLOOR_Q14 per movement class: the FLOOR_PCT percentile of the
                     confidence of the windows labelled and called that class,
                     at most FLOOR_MAX_Q14 (rest: 0)

with m = tquality.SAFETY x the cross-validated margin (`trainer.quality`:
the largest factor by which a held-out repetition's, or recording's,
extreme passes the other groups'), as for the signal-quality limits. Every
choice is made on the training recording only.
"""

from array import array

import numpy as np

from device import config
from device import model as dmodel
from device import model_plausible as dmp
from device.dsp import network
from device.safety import plausible as dp
from device.safety import plausible_layout
from device.safety import quality as dq
from device import hand_config
from device.dsp import kernels
from device.dsp.pipeline import feature_params
from trainer import quality as tq
from trainer.evaluate import _FieldModule

SD_FLOOR_Q12 = 64        # a class input's sd is at least this (Q12: 1/64 of the training spread)
FLOOR_PCT = 1.0          # confidence floor: this percentile of a class's correct windows
FLOOR_MAX_Q14 = 8192     # ... at most 0.5
WHITE_CAP_Q8 = 320       # whiteness limit at most 1.25 x 256 (quantised white noise: 1.33 and up) ...
WHITE_MIN_X = 1.5        # ... and at least the training max x this
EXTRA = 2.0              # margin on top of the signal-quality limits' (see the module doc)
DIST_EXTRA = 2.0         # and on top of that for PLAUS_DIST_MAX (a squared distance: x1.41 in sd)


def window_figures(recs, chs, model):
    """Per training window (device kernels, python family): dict of arrays
    act [W, C] (Q4), z [W, n_in] (Q12), cls [W], conf [W] (Q14), label [W]
    (-1 mixed), rest [W] (all rest), group [W], mains [W, C] (S_MAINS),
    spike [W, C] (largest |second difference| of the newest hop), short [W, pairs] (Q8 pair ratio)."""
    ch = len(chs)
    n, hop = model.window, model.hop
    feat = kernels.get("python", model.features)
    nin, nout = model.n_in, model.n_out
    feats = array("i", bytes(4 * (nin + 2 * ch)))
    out = array("i", bytes(4 * (2 * nout + 1)))
    q = dq.Quality(model, hand_config, dq.measure_impls()["python"], dq.judge_impls()["python"])
    prs = plausible_layout.pairs(ch)
    hn = hop if hop < n - 1 else n - 2
    by_rep = all(len(set(r.segment_repetition.tolist())) >= 2 for r in recs)
    acc = {k: [] for k in ("act", "z", "cls", "conf", "label", "rest", "group", "mains", "spike", "short", "white")}
    for ri, r in enumerate(recs):
        for s0, ln, rep in tq.segments(r):
            if ln < n:
                continue
            x = np.asarray(r.emg[s0:s0 + ln][:, chs], dtype=np.int64) - model.adc_min
            planar = np.ascontiguousarray(x.T).astype(np.uint16)
            buf = array("H", planar.tobytes())
            p = feature_params(model, ln)
            q.p[dq.P_STRIDE] = ln
            q.reset()
            lab = r.labels[s0:s0 + ln]
            span = model.adc_max - model.adc_min
            clipped = array("i", bytes(4 * ch))
            for s in range(0, ln - n + 1, hop):
                feat(buf, s, p, feats)
                c = network.mlp(model, feats, out)
                for k in range(ch):
                    w = planar[k, s:s + n]
                    clipped[k] = int(np.count_nonzero((w == 0) | (w == span)))
                q.check(buf, s, clipped)
                st = q.stats
                acc["act"].append([feats[nin + k] for k in range(ch)])
                acc["z"].append(list(model.z16[:nin]))
                acc["cls"].append(c)
                acc["conf"].append(out[nout])
                lw = lab[s:s + n]
                acc["label"].append(int(lw[0]) if lw.min() == lw.max() else -1)
                acc["rest"].append(bool(np.all(lw == tq.REST_LABEL)))
                wh = []
                for k in range(ch):
                    dif, a_ = st[k * dq.NSTAT + dq.S_DIFF], feats[nin + k]
                    wh.append((dif << 12) // (hn * a_ + 1) if dif < 0x40000 else dif // (((hn * a_) >> 12) + 1))
                acc["white"].append(wh)
                acc["group"].append(rep if by_rep else ri)
                acc["mains"].append([st[k * dq.NSTAT + dq.S_MAINS] for k in range(ch)])
                hop_x = planar[:, s + n - hn - 2:s + n].astype(np.int64)
                dd = np.abs(hop_x[:, 2:] - 2 * hop_x[:, 1:-1] + hop_x[:, :-2])
                acc["spike"].append(dd.max(axis=1).tolist())
                g = np.diff(planar[:, s + n - hn - 1:s + n].astype(np.int64), axis=1)
                row = []
                for a, b in prs:
                    sd_ = int(np.abs(g[a] - g[b]).sum())
                    den = st[a * dq.NSTAT + dq.S_DIFF] + st[b * dq.NSTAT + dq.S_DIFF]
                    row.append((sd_ << 8) // (den + 1) if sd_ < 0x400000 else sd_ // ((den >> 8) + 1))
                acc["short"].append(row)
    out_ = {k: np.asarray(v, dtype=np.int64) for k, v in acc.items()}
    if not len(prs):
        out_["short"] = np.zeros((len(out_["cls"]), 0), dtype=np.int64)
    return out_


def distance(z, mu, isd):
    """D of device.safety.plausible for rows z [W, n_in] against one class (mu, isd [n_in]) -> [W]."""
    e = np.minimum(np.abs(z - mu[None, :]), dp.DIFF_CAP)
    u = np.minimum((e * isd[None, :]) >> 12, dp.U_CAP)
    return (u * u).sum(axis=1)


def _upper(v, g):
    m = EXTRA * tq.SAFETY * tq._margin(v, g, "max")
    return float(v.max()) * m, m


def _lower(v, g):
    m = EXTRA * tq.SAFETY * tq._margin(v, g, "min")
    return float(v.min()) / m, m


def fit_block(recs, chs, fields):
    """({"PLAUS": the packed parts, "PLAUS_CHECKSUM"}, report dict with the
    parts by name) for the quantised
    weights `fields` (a dict with every main field and CHECKSUM, the
    QUALITY_* block if any) on the training recordings `recs` (channels `chs`)."""
    model = dmodel.load_model(_FieldModule(fields))
    fig = window_figures(recs, chs, model)
    ch, nin, nout = len(chs), model.n_in, model.n_out
    span = model.adc_max - model.adc_min
    g = fig["group"]
    rep = {"windows": int(len(g))}
    act = fig["act"]
    f = {}
    f["PLAUS_ACT_MAX_Q4"] = tuple(min(16 * span, int(np.ceil(_upper(act[:, c], g)[0]))) for c in range(ch))
    f["PLAUS_ACT_MIN_Q4"] = tuple(int(_lower(act[:, c], g)[0]) for c in range(ch))
    f["PLAUS_SPIKE"] = tuple(min(4 * span, int(np.ceil(_upper(fig["spike"][:, c], g)[0]))) for c in range(ch))
    rest = fig["rest"]
    lvl = []
    mq = []
    for c in range(ch):
        a = act[rest, c] if rest.any() else act[:, c]
        lv = int(np.median(a))
        lvl.append(lv)
        sel = act[:, c] >= lv
        mq.append(max(0, int(_lower(fig["mains"][sel, c], g[sel])[0])) if sel.any() else 0)
    f["PLAUS_MAINS_Q8"] = tuple(min(1 << 16, v) for v in mq)
    f["PLAUS_MAINS_ACT_Q4"] = tuple(lvl)
    wl = []
    for c in range(ch):
        top = float(fig["white"][:, c].max())
        wl.append(int(np.ceil(max(min(_upper(fig["white"][:, c], g)[0], WHITE_CAP_Q8), top * WHITE_MIN_X))))
    f["PLAUS_WHITE_Q8"] = tuple(wl)
    f["PLAUS_SHORT_Q8"] = tuple(max(0, int(_lower(fig["short"][:, j], g)[0]))
                                for j in range(fig["short"].shape[1]))
    mu = np.zeros((nout, nin), dtype=np.int64)
    isd = np.zeros((nout, nin), dtype=np.int64)
    dmax = []
    d_top = nin * dp.U_CAP * dp.U_CAP
    z = fig["z"]
    for k in range(nout):
        sel = fig["cls"] == k
        if sel.sum() < 2:
            dmax.append(d_top)          # never called this class in training: no distance rule
            continue
        mu[k] = np.clip(np.round(z[sel].mean(axis=0)), -config.Z_CLAMP, config.Z_CLAMP).astype(np.int64)
        sd = np.maximum(z[sel].std(axis=0), SD_FLOOR_Q12)
        isd[k] = np.clip(np.round(65536.0 / sd), 0, config.Z_CLAMP).astype(np.int64)
        d = distance(z[sel], mu[k], isd[k])
        dmax.append(min(d_top, int(np.ceil(DIST_EXTRA * _upper(d, g[sel])[0]))))
    f["PLAUS_MU"] = tuple(int(v) for v in mu.ravel())
    f["PLAUS_ISD"] = tuple(int(v) for v in isd.ravel())
    f["PLAUS_DIST_MAX"] = tuple(dmax)
    names = list(model.class_names)
    rest_i = names.index(hand_config.REST_NAME) if hand_config.REST_NAME in names else -1
    floors = []
    for k in range(nout):
        sel = (fig["cls"] == k) & (fig["label"] == k)
        if k == rest_i or not sel.any():
            floors.append(0)
        else:
            floors.append(int(min(FLOOR_MAX_Q14, np.percentile(fig["conf"][sel], FLOOR_PCT))))
    f["PLAUS_CONF_FLOOR_Q14"] = tuple(floors)
    rep.update({n.lower(): list(v) for n, v in f.items() if n not in ("PLAUS_MU", "PLAUS_ISD")})
    block = {"PLAUS": dmp.pack(f, ch, nin, nout)}
    block["PLAUS_CHECKSUM"] = dmodel.checksum_of(lambda n: block[n], dmp.PLAUS_FIELDS)
    return block, rep
