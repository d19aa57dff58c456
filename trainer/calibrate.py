"""Per-user control calibration from the training recording, by cross-validation.

The device runs `device.hand.gate.Gate` (rest gate per channel, confidence threshold
per class to start or switch a movement) then `device.hand.control.Smoother`
(VOTE_N, ONSET_K). This module picks
those settings for one user from their own training recording only:

1. out-of-fold streams: for each validation group g (a repetition, or a
   recording), a network trained like the final one but without g (same epoch
   count, `trainer.fit_model.build`) classifies every window of g with
   the device's integer arithmetic (`QuantModel.predict`), and every run of g
   (one gesture elicitation) is replayed through the gate and smoother: from
   a fresh start, as the device would see it after a reset, or, where a
   continuous recording runs on from the run before (a release, a direct
   gesture -> gesture change), from where that run left them (below);
2. the rest level of each channel is the median activity (per-channel MAD,
   Q4 counts, the quantity the device gate reads) of the rest windows of the
   other groups; the gate threshold is GATE_MULTS x that level;
3. every combination of gate multiplier, one confidence threshold for all
   classes (CONF_Q14), VOTE_N and ONSET_K (VOTE_K) is scored on the pooled
   out-of-fold runs by `trainer.online.score` and `cost`, averaged over the
   streams replayed at each amplitude gain in GAINS; the highest gate
   within GATE_TOL (one movement's timing) of the best cost is kept with its best other settings;
   then each movement class's threshold is refined in turn (two passes);
4. the final rest level comes from every training rest window.

`cost` weighs the online scores (lower is better): COST_REST per false start
per minute of rest (`rest_false_starts_per_min`: the decision changing to a
movement in a rest segment; from a fresh start the same as rest onsets),
COST_LEAK per unit of the fraction of rest windows that leave the gates as a
movement (`rest_leak`: a margin, since a user's training file has only about
20 s of rest, where a smoother can hide what a longer rest shows), COST_WRONG
per wrong movement started per movement prompted (`wrong_starts_per_movement`:
every start of a movement other than the label in an active segment, before
its first correct decision or after it, and every false start in the release
after it; from a fresh start and with at most one, wrong_first), COST_LATE per
unit of (1 - within_500ms), COST_STEADY per unit of (1 - steady_correct).
Before direct changes were in the recordings, the cost priced only the first
wrong movement of a segment and never a release: on hal_sim's gesture ->
gesture script the control it chose (VOTE_N 1, ONSET_K 1, no confidence
threshold for some classes) switched movement on any single stray window.
There is no delay term: a mean delay term (1 per 500 ms, or 0.1 per 500 ms)
let more wrong onsets and rest onsets through on the 3DC replay (5-6 rest
onsets instead of 1), and the issue's responsiveness target is within_500ms,
which is in the cost.
"""

import numpy as np

from device import config
from device.hand.control import Smoother
from trainer import features, online, windows

GATE_MULTS = (0.0, 1.5, 2.0, 3.0, 4.0, 6.0)      # 0 = no rest gate
CONF_Q14 = (0, 6554, 8192, 9830, 11469, 13107, 14746)   # 0, 0.40 .. 0.90
# (VOTE_N, ONSET_K, ONSET_Q14): ONSET_Q14 0 is the K-agreeing-windows onset,
# > 0 the evidence onset (`device.hand.control.Smoother`: confidence summed, Q14)
VOTE_K = ((1, 1, 0), (3, 2, 0), (5, 2, 0), (5, 3, 0), (7, 3, 0), (7, 4, 0), (9, 4, 0), (9, 5, 0),
          (7, 1, 32768), (9, 1, 32768), (9, 1, 49152))
# Each term is 1 at the target: 0.25 rest onsets per minute, wrong
# first 0.05 (here: 0.05 wrong movements started per movement), within 500 ms
# 0.90 (a gap of 0.10), steady correct 0.97 (a gap of 0.03); a rest leak of 5 %
# of the rest windows counts 1.
COST_REST = 1 / 0.25
COST_WRONG = 1 / 0.05
COST_LATE = 1 / 0.10
COST_STEADY = 1 / 0.03
COST_LEAK = 1 / 0.05
# speed: 1 at the within-300-ms target 0.60 (a gap of 0.40)
COST_FAST = 1 / 0.40
# The rest gate chosen is the highest multiplier whose best cost is within
# GATE_TOL of the best of all: a user's training file holds about 20 s of
# rest, too little to show the rare false onsets a gate prevents, so at a
# cost that differs by less than one movement's timing the higher gate is
# kept. One of the ~64 training movements crossing the 300 ms mark at one of
# the three gains moves the cost by COST_FAST / 64 / 3 = 0.013, crossing
# 500 ms by COST_LATE / 64 / 3 = 0.052; GATE_TOL is that one movement.
GATE_TOL = 0.05
# Session-to-session amplitude change (electrode contact, effort): the cost is
# the mean over the out-of-fold streams with the EMG scaled by each gain (the
# features scaled exactly as the amplitude scales them, `features.GAIN_EXPONENT`),
# the gate level staying the training one: a user's effort and electrode
# contact never repeat exactly, so a gate or a threshold that only fits the
# training amplitude is priced. The gains are a round +/-40 %, not fitted.
GAINS = (1.0, 0.7, 1.4)


def cost(sc):
    """Scalar cost of `trainer.online.score` figures (lower is better)."""
    return (COST_REST * (sc["rest_false_starts_per_min"] or 0.0) + COST_LEAK * sc.get("rest_leak", 0.0)
            + COST_WRONG * sc.get("wrong_starts_per_movement", sc["wrong_starts_per_segment"] or 0.0)
            + COST_LATE * (1.0 - (sc["within_500ms"] if sc["within_500ms"] is not None else 1.0))
            + COST_STEADY * (1.0 - (sc["steady_correct"] if sc["steady_correct"] is not None else 1.0))
            + COST_FAST * (1.0 - (sc["within_300ms"] if sc["within_300ms"] is not None else 1.0)))


def gate_numpy(raw, conf, activity, rest, conf_q14, rest_q4=None):
    """Vectorised `device.hand.gate.Gate.step` (onset_only False) over windows."""
    raw = np.asarray(raw, dtype=np.int64)
    t = np.where(np.asarray(conf) >= np.asarray(conf_q14, dtype=np.int64)[raw], raw, rest)
    if rest_q4 is not None and len(rest_q4):
        on = (np.asarray(activity) >= np.asarray(rest_q4, dtype=np.int64)).any(axis=1)
        t = np.where(on, t, rest)
    return t


def control(raw, conf_ok, active, n_classes, rest, vote_n, onset_k, onset_only, conf=None, onset_q14=0):
    """Gate then the device's Smoother over one run from a fresh start, as
    `device.app.App` runs them: `conf_ok` (confidence >= its class's threshold)
    and `active` (rest gate passed) per window precomputed, `conf` each
    window's confidence (Q14; the smoother's evidence, `onset_q14` > 0).
    Returns (gated classes, decisions) as lists."""
    sm = Smoother(n_classes, rest, vote_n, onset_k, 0, onset_q14)
    qs = conf.tolist() if conf is not None else [config.CONF_ONE] * len(raw)
    gated, dec = [], []
    for c, ok, on, q in zip(raw.tolist(), conf_ok.tolist(), active.tolist(), qs):
        t = c if on and (ok or (onset_only and c == sm.out)) else rest
        gated.append(t)
        dec.append(sm.step(t, q))
    return gated, dec


def activity(recs, win, chs, window):
    """Per-channel MAD (Q4 counts) of every window, as the device kernels write it."""
    out = np.zeros((len(win), len(chs)), dtype=np.int64)
    for i, r in enumerate(recs):
        sel = win.recording == i
        if sel.any():
            f = features.extract(r.emg[:, chs], win.starts[sel], window, "td3", r.adc_min, r.adc_max)
            out[sel] = f[:, 1::3]
    return out


def run_ids(win):
    """Run index of every window (a run: consecutive windows hop apart, one
    recording, segment and label), and each window's end in its run (samples)."""
    n = len(win)
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    brk = np.ones(n, dtype=bool)
    brk[1:] = ((np.diff(win.starts) != win.hop) | (np.diff(win.recording) != 0)
               | (np.diff(win.segment) != 0) | (np.diff(win.labels) != 0))
    rid = np.cumsum(brk) - 1
    first = win.starts[brk][rid]
    return rid, win.starts - first + win.window


# A continuous recording (`trainer record`, hal_sim: the label follows the
# prompt, the muscles follow after the user's reaction and release) is replayed
# on from one run to the next, as the device runs through it: a run that
# continues the one before (same recording, the sample counter running on)
# starts with the gate and smoother where that run left them, so a release or a
# direct gesture -> gesture change is scored as the user would feel it (the
# previous movement running on is no start; stopping and starting it again, or
# starting a third one, is a false start). Runs that do not continue (3DC's one
# file per elicitation, files joined with a counter jump) start fresh.
# The first RELEASE_MS of a rest run that continues a movement are that
# movement's release: a decision still on it there is no movement out of rest,
# so those windows count neither for rest onsets nor for the rest leak; a false
# start there (the movement stopped and started again, or another one) is a
# wrong start of the movement released (`release_false_starts`, priced with the
# active segments' wrong starts), as a wrong start during a direct change is.
RELEASE_MS = online.STEADY_MS


def continues_previous(recs, win):
    """Per window: True for the first window of a run that directly continues
    the previous window's run: same recording, no acquisition gap between them
    (the sample counter runs on: one continuous recording)."""
    n = len(win)
    out = np.zeros(n, dtype=bool)
    if n < 2:
        return out
    cand = np.flatnonzero((win.recording[1:] == win.recording[:-1])
                          & ((win.labels[1:] != win.labels[:-1]) | (win.segment[1:] != win.segment[:-1])
                             | (np.diff(win.starts) != win.hop))) + 1
    for i in cand.tolist():
        sc = recs[int(win.recording[i])].sample_counter
        a, b = int(win.starts[i - 1]), int(win.starts[i])
        out[i] = (0 < b - a <= win.window + win.hop
                  and (int(sc[b]) - int(sc[a])) % (1 << 32) == b - a)
    return out


class Streams:
    """Out-of-fold raw classes, confidences and activity of every training window."""

    def __init__(self, labels, raw, conf, act, group, rid, end, fs, n_classes, rest,
                 gain=1.0, rest_act=None, continues=None, window=None):
        self.labels, self.raw, self.conf, self.act = labels, raw, conf, act
        # window length (samples): with it, timing is scored from each run's EMG
        # onset (`trainer.online.mark_onsets`, found once: it depends on no setting)
        self.window = window
        self._onsets = None
        self.gain = gain
        # the device's gate level comes from the training recording as it was
        self.rest_act = act if rest_act is None else rest_act
        self.group, self.rid, self.end = group, rid, end
        self.fs, self.n_classes, self.rest = fs, n_classes, rest
        self.runs = [np.nonzero(rid == r)[0] for r in np.unique(rid)]
        n = len(labels)
        self.continues = np.zeros(n, dtype=bool) if continues is None else continues
        # first windows of runs continuing a movement (a release, a direct change)
        self.follows = self.continues.copy()
        self.follows[1:] &= np.asarray(labels)[:-1] != rest
        self.follows[:1] = False
        # chains of runs replayed on without a reset (a run continuing the one before)
        self.chains = []
        for idx in self.runs:
            if self.chains and self.continues[idx[0]]:
                self.chains[-1].append(idx)
            else:
                self.chains.append([idx])

    def rest_level(self, mask):
        """Median activity per channel of the rest windows in `mask` (Q4, >= 1)."""
        sel = mask & (self.labels == self.rest)
        if not sel.any():
            return None
        return np.maximum(1, np.median(self.rest_act[sel], axis=0)).astype(np.int64)

    def score(self, conf_q14, mult, vote_n, onset_k, onset_only=True, onset_q14=0):
        """`trainer.online.score` of the out-of-fold runs under these settings."""
        if mult > 0:
            lv = np.zeros_like(self.act)
            for g in np.unique(self.group):
                base = self.rest_level(self.group != g)
                if base is None:
                    return None
                lv[self.group == g] = np.round(mult * base).astype(np.int64)
            on = (self.act >= lv).any(axis=1)
        else:
            on = np.ones(len(self.raw), dtype=bool)
        ok = self.conf >= np.asarray(conf_q14, dtype=np.int64)[self.raw]
        leak = n_rest = released = 0
        segs = []
        for chain in self.chains:
            cat = chain[0] if len(chain) == 1 else np.concatenate(chain)
            gated_all, dec_all = control(self.raw[cat], ok[cat], on[cat], self.n_classes,
                                         self.rest, vote_n, onset_k, onset_only, self.conf[cat],
                                         onset_q14)
            pos, start = 0, None
            for idx in chain:
                gated, dec = gated_all[pos:pos + len(idx)], dec_all[pos:pos + len(idx)]
                pos += len(idx)
                lab = self.labels[idx[0]]
                t_ms = 1000.0 * self.end[idx] / self.fs
                if lab == self.rest and self.follows[idx[0]]:
                    n_rel = int(np.sum(t_ms <= RELEASE_MS))     # the release of the movement before
                    released += online.false_starts(online.Segment(
                        lab, RELEASE_MS, t_ms[:n_rel], self.raw[idx[:n_rel]], dec[:n_rel], start=start),
                        self.rest)
                    if n_rel:
                        start = dec[n_rel - 1]
                    idx, t_ms = idx[n_rel:], t_ms[n_rel:]
                    gated, dec = gated[n_rel:], dec[n_rel:]
                    if not len(idx):
                        continue
                if lab == self.rest:
                    n_rest += len(idx)
                    leak += sum(1 for t in gated if t != self.rest)
                segs.append(online.Segment(lab, 1000.0 * (self.end[idx[-1]]) / self.fs,
                                           t_ms, self.raw[idx], dec, start=start,
                                           level_q4=self.act[idx].mean(axis=1)))
                start = dec[-1]
        if self.window:
            if self._onsets is None:
                online.mark_onsets(segs, self.rest, 1000.0 * self.window / self.fs)
                self._onsets = [sg.onset_ms for sg in segs]
            for sg, o in zip(segs, self._onsets):
                sg.onset_ms = o
        sc = online.score(segs, self.rest)
        sc["rest_leak"] = leak / n_rest if n_rest else 0.0
        sc["release_false_starts"] = released
        n_act = sc["active_segments"]
        sc["wrong_starts_per_movement"] = (sc["wrong_starts"] + released) / n_act if n_act else 0.0
        return sc


def oof_streams(recs, chs, window, hop, feature_set, params, transform, group_kind, build,
                n_classes, rest, fs, gains=None):
    """One `Streams` per gain in `gains` (default GAINS): every training window
    (trim 0), its features scaled as by that EMG amplitude gain, each classified
    by a model trained without its validation group (`build(group) -> qm`,
    groups by `group_kind`)."""
    gains = GAINS if gains is None else gains
    from trainer.evaluate import extract
    win = windows.cut_all(recs, window, hop, 0.0)
    f = extract(recs, win, chs, window, feature_set, params, recs[0].adc_min, recs[0].adc_max)
    act = activity(recs, win, chs, window)
    group = win.repetition if group_kind == "repetition" else win.recording
    rid, end = run_ids(win)
    cont = continues_previous(recs, win)
    expo = np.tile(np.asarray(features.GAIN_EXPONENT[feature_set], dtype=np.float64), len(chs))
    models = {g: build(g) for g in np.unique(group)}
    out = []
    for gain in gains:
        fg = np.minimum(np.round(f * gain ** expo), config.SMALL_INT - 1).astype(np.int64)
        raw = np.zeros(len(win), dtype=np.int64)
        conf = np.zeros(len(win), dtype=np.int64)
        for g, qm in models.items():
            sel = group == g
            raw[sel], conf[sel] = qm.predict(fg[sel])
        ag = np.round(act * gain).astype(np.int64)
        out.append(Streams(win.labels, raw, conf, ag, group, rid, end, fs, n_classes, rest,
                           gain, act, cont, window))
    return out


def search(streams, defaults):
    """Best settings on the out-of-fold `streams` (a Streams, or one per gain,
    the first at gain 1): dict with vote_n, onset_k, conf_q14 (per class),
    gate_mult, the gain-1 scores (`cv`) and the cost (mean over gains), and the
    same for `defaults` ((vote_n, onset_k, conf_q14 for all)) and the raw pipeline."""
    if isinstance(streams, Streams):
        streams = [streams]
    st = streams[0]

    class _All:
        def score(self, conf, mult, n, kk, onset_only=True, oq=0):
            scs = [s.score(conf, mult, n, kk, onset_only, oq) for s in streams]
            if any(x is None for x in scs):
                return None
            return dict(scs[0], cost_over_gains=float(np.mean([cost(x) for x in scs])))

    return _search(_All(), st.n_classes, st.rest, defaults)


def _cost(sc):
    return sc["cost_over_gains"]


def _search(st, k, rest, defaults):
    per_mult = {}
    for mult in GATE_MULTS:
        for thr in CONF_Q14:
            conf = [thr] * k
            for n, kk, oq in VOTE_K:
                sc = st.score(conf, mult, n, kk, True, oq)
                if sc is None:
                    continue
                c = _cost(sc)
                b = per_mult.get(mult)
                if b is None or c < b[0] - 1e-12:
                    per_mult[mult] = (c, mult, list(conf), n, kk, oq, sc)
    top = min(v[0] for v in per_mult.values())
    # the highest rest gate within GATE_TOL of the best: insurance the short
    # training rest cannot price (see GATE_TOL)
    mult = max(m for m, v in per_mult.items() if v[0] <= top + GATE_TOL)
    c0, mult, conf, n, kk, oq, sc = per_mult[mult]
    for _ in range(2):
        for cls in range(k):
            if cls == rest:
                continue
            for thr in CONF_Q14:
                trial = list(conf)
                trial[cls] = thr
                s2 = st.score(trial, mult, n, kk, True, oq)
                c2 = _cost(s2)
                if c2 < c0 - 1e-12:
                    c0, conf, sc = c2, trial, s2
    dn, dk, dthr = defaults
    sd = st.score([dthr] * k, 0.0, dn, dk, False)
    sr = st.score([0] * k, 0.0, 1, 1, False)
    return {"vote_n": n, "onset_k": kk, "onset_q14": oq, "conf_q14": conf, "gate_mult": mult,
            "cv": sc, "cv_cost": c0, "cv_defaults": sd, "cv_defaults_cost": _cost(sd),
            "cv_raw": sr, "cv_raw_cost": _cost(sr)}


def final_gate(st, mult):
    """REST_GATE_Q4 tuple from every training rest window (() without a gate)."""
    if mult <= 0:
        return ()
    if isinstance(st, (list, tuple)):
        st = st[0]
    base = st.rest_level(np.ones(len(st.raw), dtype=bool))
    return tuple(int(v) for v in np.round(mult * base).astype(np.int64))


def speed_levels(st):
    """(rest level, level per class) for the device's proportional speed
    (`device.hand.control.Speed`, Q4 counts) from the training windows of `st`
    (a Streams, or the first of a list: gain 1): the mean over channels of
    each window's activity, as the device averages it; the rest level is its
    median over the rest windows, each class's level its median over the
    class's windows ending at least online.STEADY_MS into their run (the
    held contraction, not its onset); a class without such windows gets the
    rest level (constant speed)."""
    if isinstance(st, (list, tuple)):
        st = st[0]
    return _levels(st.rest_act, st.labels, 1000.0 * np.asarray(st.end) / st.fs, st.n_classes, st.rest)


def speed_levels_of(recs, chs, window, hop, n_classes, rest):
    """`speed_levels` straight from recordings (every window, trim 0)."""
    win = windows.cut_all(recs, window, hop, 0.0)
    _, end = run_ids(win)
    return _levels(activity(recs, win, chs, window), win.labels, 1000.0 * end / recs[0].fs,
                   n_classes, rest)


def _levels(act, labels, end_ms, n_classes, rest_i):
    a = np.asarray(act, dtype=np.int64)
    mean = a.sum(axis=1) // max(1, a.shape[1])
    labels = np.asarray(labels)
    rest_sel = labels == rest_i
    rest = int(np.median(mean[rest_sel])) if rest_sel.any() else 0
    steady = np.asarray(end_ms) >= online.STEADY_MS
    out = []
    for c in range(n_classes):
        sel = (labels == c) & steady
        if c == rest_i or not sel.any():
            out.append(rest)
        else:
            out.append(int(np.median(mean[sel])))
    return rest, tuple(out)

