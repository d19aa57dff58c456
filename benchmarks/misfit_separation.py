"""Can a per-window rule tell a turned armband from the user's own movements? (3DC)

    python benchmarks/misfit_separation.py [--data DIR] [--channels 0,3,7] [--participants 1-12] [--json]

For every participant: the weights `benchmarks/online_replay.py` fits (and
caches) on the train file; every test segment replayed through the device App
from a fresh start, at the trained sites (healthy) and with the armband turned
by one electrode both ways (`benchmarks/refit.py`'s rotation). Per window the
App's gated class (what the plausibility check judges) and the network's
normalised inputs z (`trainer.plausible.window_figures`, the same windows).

Figures, each per class divided by the largest in-sample D of that class's
training windows (so 1.0 = the training maximum; the fitted limit
PLAUS_DIST_MAX is printed in the same unit):

  train_in / train_loro   D of the training windows the net calls the class,
                          with the class statistics of all windows / of the other
                          repetitions (leave one repetition out)
  healthy                 every healthy test window the gate passes as a movement
  turned_starts           per wrong start of the turned replay outside a hold
                          (`trainer.online` false starts), the largest value over
                          the gated windows of that class in the ONSET windows
                          up to it (a hold in any of them would have stopped it)

for four per-window quantities: `diag` (the device's D), `full` (a
full-covariance Mahalanobis distance, what a richer device rule could compute),
`nn` (standardised squared distance to the nearest training window of the
class, leave one repetition out for the training scale) and `other` (the
nearest other class's D over the own class's D, both divided as above: below
1, the window is nearer another class). `caught`: the share of turned starts
a threshold at the pooled healthy windows' THIRD-largest value would hold
(about the 0.1 holds per minute the healthy 3DC streams allow; for `other`,
the third smallest); `caught_per_user`: the same with each user's own
threshold just above that user's healthy windows (no healthy hold at all).
Both thresholds are read off the test files, so they are an upper bound of
what such a rule could do: this chooses nothing.
"""

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import numpy as np  # noqa: E402

import online_replay  # noqa: E402
import refit as bench_refit  # noqa: E402

ONSET = 8            # windows before a start in which a hold would have stopped it
QS = (50, 90, 99, 99.9, 100)
SD_FLOOR = 64.0      # Q12, as trainer.plausible.SD_FLOOR_Q12 (ridge of the full covariance)
KINDS = ("diag", "full", "nn", "other")


def app_windows(model, emg, fs):
    """Per window of a fresh App run over `emg`: (decision, gated class, hold) [W, 3]."""
    from device import hand_config
    from device.app import App
    hal = online_replay.ReplayHAL(emg, fs, model.adc_min, model.adc_max, model.hop)
    app = App(hal, model=model, cfg=hand_config)
    app.start()
    rows = []
    while True:
        if app.step():
            rows.append((app.decision, app.smoother.gated, int(app.hold)))
        elif hal.done and not app.clf.ring.ready():
            break
    return np.array(rows, dtype=np.int64).reshape(-1, 3)


class ClassModel:
    """The four quantities of the module doc for one class's training windows."""

    def __init__(self, z, groups):
        from trainer import plausible as tp
        self.tp = tp
        self.mu = np.round(z.mean(0)).astype(np.int64)
        self.isd = np.clip(np.round(65536.0 / np.maximum(z.std(0), tp.SD_FLOOR_Q12)), 0, 32767).astype(np.int64)
        d = tp.distance(z, self.mu, self.isd)
        self.dmax = float(d.max())
        zf = z.astype(float)
        self.mf = zf.mean(0)
        self.ic = np.linalg.inv(np.cov(zf.T) + np.eye(z.shape[1]) * SD_FLOOR ** 2)
        self.fmax = float(self._full(zf).max())
        self.z, self.sd = zf, zf.std(0) + SD_FLOOR
        self.nnmax = float(max(self._nn(zf[groups == g], zf[groups != g]).max() for g in np.unique(groups)))
        self.loro = np.zeros(len(z))
        for g in np.unique(groups):
            o = groups != g
            mu = np.round(z[o].mean(0)).astype(np.int64)
            isd = np.clip(np.round(65536.0 / np.maximum(z[o].std(0), tp.SD_FLOOR_Q12)), 0, 32767).astype(np.int64)
            self.loro[~o] = tp.distance(z[~o], mu, isd)
        self.train_in, self.loro = d / self.dmax, self.loro / self.dmax

    def _full(self, zf):
        e = zf - self.mf
        return np.einsum("ij,jk,ik->i", e, self.ic, e)

    def _nn(self, q, ref):
        return np.array([np.min(np.sum(((ref - x) / self.sd) ** 2, 1)) for x in q])

    def diag(self, z):
        return self.tp.distance(z, self.mu, self.isd) / self.dmax

    def values(self, z, others):
        d = self.diag(z)
        oth = np.min([m.diag(z) for m in others], axis=0) / np.maximum(d, 1e-9) if others else np.full(len(z), np.inf)
        return {"diag": d, "full": self._full(z.astype(float)) / self.fmax,
                "nn": self._nn(z.astype(float), self.z) / self.nnmax, "other": oth}


def participant(name, train, test, channels):
    from device import hand_config
    from device.model import load_model
    from trainer import export, online
    from trainer import plausible as tp
    from trainer.recording import load_recordings
    wpath, _ = online_replay.fit_cached(train, channels)
    mod = export.load_weights_module(wpath)
    model = load_model(mod)
    chs = list(model.electrodes)
    rest = list(model.class_names).index(hand_config.REST_NAME)
    tr, te = load_recordings([train])[0], load_recordings([test])[0]
    ftr = tp.window_figures([tr], chs, model)
    cms = {k: ClassModel(ftr["z"][ftr["cls"] == k], ftr["group"][ftr["cls"] == k])
           for k in range(model.n_out) if k != rest and np.sum(ftr["cls"] == k) >= 2}
    from device import model_plausible as dmp
    lim = dmp.unpack(mod.PLAUS, len(chs), model.n_in, model.n_out)["PLAUS_DIST_MAX"]
    out = {"name": name, "train_in": [], "train_loro": [], "limit": [lim[k] / cms[k].dmax for k in cms],
           "healthy": {k: [] for k in KINDS}, "turned_starts": {k: [] for k in KINDS}, "minutes": 0.0}
    for k, cm in cms.items():
        out["train_in"].extend(cm.train_in.tolist())
        out["train_loro"].extend(cm.loro.tolist())
    for turn in (0,) + bench_refit.DIRECTIONS:
        rec = bench_refit.rotate(te, turn) if turn else te
        fig = tp.window_figures([rec], chs, model)
        at = 0
        for s0, n in zip(rec.segment_starts.tolist(), rec.segment_lengths.tolist()):
            lab = rec.labels[s0:s0 + n]
            rows = app_windows(model, rec.emg[s0:s0 + n][:, chs], int(model.fs))
            z = fig["z"][at:at + len(rows)]
            at += len(rows)
            if lab.min() != lab.max() or lab[0] < 0:
                continue
            dec, gated, hold = rows.T
            if not turn:
                out["minutes"] += n / rec.fs / 60.0
                for k, cm in cms.items():
                    m = gated == k
                    if m.any():
                        v = cm.values(z[m], [c for j, c in cms.items() if j != k])
                        for q in KINDS:
                            out["healthy"][q].extend(v[q].tolist())
                continue
            seg = online.Segment(int(lab[0]), 1000.0 * n / rec.fs, np.arange(len(dec)), dec, dec)
            for i in np.nonzero(online._starts(seg, rest) & (hold == 0))[0]:
                k = int(dec[i])
                w = [j for j in range(max(0, i - ONSET), i + 1) if gated[j] == k]
                if not w or k not in cms:
                    continue
                v = cms[k].values(z[w], [c for j, c in cms.items() if j != k])
                for q in KINDS:
                    out["turned_starts"][q].append(float(v[q].min() if q == "other" else v[q].max()))
        assert at == len(fig["z"]), (at, len(fig["z"]))
    out["caught_per_user"] = {}
    for q in KINDS:
        h, t = np.array(out["healthy"][q]), np.array(out["turned_starts"][q])
        out["caught_per_user"][q] = int(np.sum(t < h.min()) if q == "other" else np.sum(t > h.max())) if len(h) else 0
    return out


def summary(rows):
    def pct(v):
        return {"p%g" % q: float(np.percentile(v, q)) for q in QS} if len(v) else {}
    s = {"train_in": pct(sum((r["train_in"] for r in rows), [])),
         "train_loro": pct(sum((r["train_loro"] for r in rows), [])),
         "limit": pct(sum((r["limit"] for r in rows), [])),
         "healthy_minutes": sum(r["minutes"] for r in rows)}
    for q in KINDS:
        h = np.sort(sum((r["healthy"][q] for r in rows), []))
        t = np.array(sum((r["turned_starts"][q] for r in rows), []))
        if q == "other":
            thr = float(h[2])
            caught = float(np.mean(t < thr))
        else:
            thr = float(h[-3])
            caught = float(np.mean(t > thr))
        s[q] = {"healthy": pct(h), "turned_starts": pct(t), "threshold": thr, "caught": caught,
                "caught_per_user": sum(r["caught_per_user"][q] for r in rows) / max(1, len(t)),
                "healthy_windows": int(len(h)), "turned_starts_n": int(len(t))}
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(bench_refit.DATA), help="folder of NAME_train.npz / NAME_test.npz pairs")
    ap.add_argument("--channels", default="0,3,7", help="trained channels (default %(default)s)")
    ap.add_argument("--participants", default=None, help="e.g. 1-12 or 2,5,7 (default: every pair)")
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    a = ap.parse_args(argv)
    todo, _ = online_replay.chosen_pairs(ap, "misfit_separation.py", a.data, a.participants)
    rows = [participant(n, tr, te, a.channels) for n, tr, te in todo]
    s = summary(rows)
    f = "%s" % " ".join("p%g" % q for q in QS)
    print("per class, in units of the largest in-sample D of the class's training windows (%s)" % f)
    for key in ("train_in", "train_loro", "limit"):
        print("%-28s %s" % (key, " ".join("%.2f" % v for v in s[key].values())))
    for q in KINDS:
        print("%-5s healthy windows (%5d)     %s" % (q, s[q]["healthy_windows"],
                                                   " ".join("%.2f" % v for v in s[q]["healthy"].values())))
        print("%-5s turned wrong starts (%4d)  %s" % (q, s[q]["turned_starts_n"],
                                                   " ".join("%.2f" % v for v in s[q]["turned_starts"].values())))
        print("      threshold %.2f (healthy's %s) holds %.1f %% of the turned wrong starts"
              % (s[q]["threshold"], "3rd smallest" if q == "other" else "3rd largest", 100 * s[q]["caught"]))
        print("      each user's threshold beyond all of that user's healthy windows: %.1f %%"
              % (100 * s[q]["caught_per_user"]))
    print("healthy minutes %.1f" % s["healthy_minutes"])
    if a.json:
        print(json.dumps({"summary": s, "participants": [r["name"] for r in rows], "channels": a.channels}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
