"""Re-fit benchmark: the armband put on again one electrode round, on real 3DC recordings.

    python benchmarks/refit.py [--data DIR] [--channels 0,3,7] [--participants 1-12] [--json]
                               [--tune] [--no-cache]

3DC's armband has 10 electrodes in a ring round the forearm, in channel order
(the dataset README), so "rotated by one electrode" moves every channel c to
c + 1 (and, the other direction, c - 1) modulo 10: a model trained on channels
0,3,7 then reads the sites 1,4,8 (or 9,2,6). For every participant:

  same_position            window accuracy of `trainer fit` on the train file
                           (channels C, calibrated; the fit `benchmarks/online_replay.py`
                           caches) on the test file, at the trained sites
  shifted_no_refit         the same weights on the rotated test file
  shifted_fresh_fit_short  `trainer fit` on the short refit recording alone
                           (`trainer.refit.split_halves` of it, so it can
                           cross-validate as the re-fit does), on the rotated test file
  shifted_refit            `trainer refit` of the old weights on the short recording
  refit_recording_s        length of the short recording (s)
  refit_wall_s             wall time of `trainer.refit.run_refit` (s)
  shifted_no_refit_wrong_movement_per_min
                           every test segment of the rotated test file replayed
                           through the device App with the old weights from a
                           fresh start after the rotated train file's rest
                           (`online_replay.replay`, LEAD_MS): movements other
                           than the label started (`trainer.online` false starts)
                           while the hand is not held, per minute of all segments
                           (in a hold the decision moves nothing: its windows
                           count as rest)
  shifted_no_refit_held_per_min
                           the same replay: wrong starts of the decision in
                           windows the hand held (the signal checks caught them),
                           per minute

The short refit recording is cut from the rotated TRAIN file: its first
repetition (cycle 1) of every gesture, each segment capped at SEGMENT_MAX_S,
the rest left out; accuracies are scored on every window of the rotated TEST
file. Pooled: window accuracies over all windows of every participant and both
directions (same_position once per participant), wrong movements over all
minutes, times as the mean (recording) and the largest (wall).

--tune scores on the rotated TRAIN file's other cycles (2-4) instead of the test
file (what `trainer.refit`'s settings were chosen on); the test files are not read.
With --json the last line is one JSON object: {"pooled": {...}, "participants": [...]}.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from host.recording import Recording, RecordingError, save_recording  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
import online_replay  # noqa: E402

# the shared folder beside the checkout (a git worktree sits one level deeper)
DATA = next((p for p in (online_replay.DATA, ROOT.parents[1] / "shared" / "datasets" / "3dc") if p.is_dir()),
            online_replay.DATA)
DIRECTIONS = (1, -1)          # electrodes round the ring
SEGMENT_MAX_S = 6.0           # each segment of the short recording at most this long (5 x 6 = 30 s)
REFIT_REPETITION = 0          # the cycle of the TRAIN file the short recording is cut from
KEYS = ("same_position", "shifted_no_refit", "shifted_fresh_fit_short", "shifted_refit",
        "refit_recording_s", "refit_wall_s", "shifted_no_refit_wrong_movement_per_min")


def rotate(rec, k):
    """`rec` with the armband turned by `k` electrodes: channel c reads site (c + k) mod C."""
    perm = (np.arange(rec.n_channels) + k) % rec.n_channels
    return _copy(rec, emg=rec.emg[:, perm])


def _copy(rec, **kw):
    a = dict(emg=rec.emg, fs=rec.fs, labels=rec.labels, segment_starts=rec.segment_starts,
             segment_lengths=rec.segment_lengths, segment_repetition=rec.segment_repetition,
             channel_names=rec.channel_names, class_names=rec.class_names, adc_bits=rec.adc_bits,
             adc_min=rec.adc_min, adc_max=rec.adc_max, gain=rec.gain, subject=rec.subject,
             session=rec.session, sample_counter=rec.sample_counter, path=rec.path)
    a.update(kw)
    return Recording(**a)


def segments_of(rec, keep, max_s=None):
    """A compact recording of the segments i with keep(i) (each at most `max_s`
    seconds), one after the other, a sample-counter jump between them."""
    idx, starts, lengths, reps, counter = [], [], [], [], []
    at = 0
    for i, (s, n) in enumerate(zip(rec.segment_starts.tolist(), rec.segment_lengths.tolist())):
        if not keep(i):
            continue
        if max_s is not None:
            n = min(n, int(round(max_s * rec.fs)))
        idx.append(np.arange(s, s + n))
        starts.append(at)
        lengths.append(n)
        reps.append(int(rec.segment_repetition[i]))
        counter.append(np.arange(n) + at + len(starts))      # +1 per segment: a gap between them
        at += n
    idx = np.concatenate(idx)
    return _copy(rec, emg=rec.emg[idx], labels=rec.labels[idx], segment_starts=starts,
                 segment_lengths=lengths, segment_repetition=reps,
                 sample_counter=np.concatenate(counter))


def accuracy(qm, rec, chs):
    """(correct, windows) of the integer model on every window of `rec`."""
    from trainer import windows
    from trainer.evaluate import extract
    m = qm.fields
    win = windows.cut(rec, m["WINDOW"], m["HOP"])
    f = extract([rec], win, chs, m["WINDOW"], m["FEATURES"], m["FEATURE_PARAMS"], m["ADC_MIN"], m["ADC_MAX"])
    return int(np.sum(qm.predict(f)[0] == win.labels)), int(len(win))


def wrong_movements(mod, rec, lead_rec=None):
    """(movements other than the label started while the hand is not held,
    such starts in held windows, minutes) of every single-gesture segment of
    `rec` replayed through the device App from a fresh start, after
    `online_replay.LEAD_MS` of `lead_rec`'s rest (the user at rest when the hand
    starts: `online_replay.replay`)."""
    from device import hand_config
    from device.model import load_model
    from trainer import online
    model = load_model(mod)
    chs = list(model.electrodes)
    rest = list(model.class_names).index(hand_config.REST_NAME)
    moved = held = 0
    ms = 0.0
    lead = None if lead_rec is None else online_replay.rest_lead(lead_rec, chs, model.hop, online_replay.LEAD_MS)
    for s0, n in zip(rec.segment_starts.tolist(), rec.segment_lengths.tolist()):
        lab = rec.labels[s0:s0 + n]
        if lab.min() != lab.max() or lab[0] < 0:
            continue
        hold = []
        t, raw, dec, trav = online_replay.replay(model, hand_config, rec.emg[s0:s0 + n][:, chs], int(model.fs),
                                                 lead, held=hold)[:4]
        hold = np.asarray(hold, dtype=bool)
        seg = online.Segment(int(lab[0]), 1000.0 * n / rec.fs, t, raw, dec, trav)
        starts = online._starts(seg, rest)
        held += int(np.sum(starts & hold))
        seg.dec = np.where(hold, rest, seg.dec)       # a held hand moves nothing
        moved += online.false_starts(seg, rest)
        ms += seg.ms
    return moved, held, ms / 60000.0


def participant(name, train, test, channels, tune, use_cache, tmp, log):
    from trainer import export, fit, refit
    from trainer.recording import load_recordings
    wpath, _ = online_replay.fit_cached(train, channels, use_cache)
    old_mod = export.load_weights_module(wpath)
    old_qm = export.from_module(old_mod)
    chs = [int(c) for c in old_qm.fields["ELECTRODES"]]
    tr = load_recordings([train])[0]
    if tune:      # score on the train file's other cycles: the test file is not read
        te = segments_of(tr, lambda i: tr.segment_repetition[i] != REFIT_REPETITION)
    else:
        te = load_recordings([test])[0]
    row = {"name": name, "directions": {}}
    row["same_position_counts"] = accuracy(old_qm, te, chs)
    row["same_position"] = row["same_position_counts"][0] / row["same_position_counts"][1]
    for d in DIRECTIONS:
        te_r, tr_r = rotate(te, d), rotate(tr, d)
        short = segments_of(tr_r, lambda i: tr_r.segment_repetition[i] == REFIT_REPETITION, SEGMENT_MAX_S)
        short_path = os.path.join(tmp, "%s_%+d_short.npz" % (name, d))
        save_recording(short_path, short)
        split_path = os.path.join(tmp, "%s_%+d_split.npz" % (name, d))
        save_recording(split_path, refit.split_halves(short))
        r = {"refit_recording_s": short.n_samples / short.fs}
        r["shifted_no_refit_counts"] = accuracy(old_qm, te_r, chs)
        fresh_path = os.path.join(tmp, "%s_%+d_fresh.py" % (name, d))
        fr = fit.run_fit([split_path], (), fresh_path, channels=",".join(map(str, chs)))
        r["fresh_model"] = fr["model"]
        r["shifted_fresh_fit_short_counts"] = accuracy(
            export.from_module(export.load_weights_module(fresh_path)), te_r, chs)
        new_path = os.path.join(tmp, "%s_%+d_refit.py" % (name, d))
        t0 = time.perf_counter()
        rr = refit.run_refit(wpath, short_path, new_path)
        r["refit_wall_s"] = time.perf_counter() - t0
        r["refit_model"] = rr["model"]
        r["shifted_refit_counts"] = accuracy(export.from_module(export.load_weights_module(new_path)),
                                             te_r, chs)
        r["wrong_movements"], r["held_starts"], r["minutes"] = wrong_movements(old_mod, te_r, tr_r)
        r["shifted_no_refit_wrong_movement_per_min"] = r["wrong_movements"] / r["minutes"]
        r["shifted_no_refit_held_per_min"] = r["held_starts"] / r["minutes"]
        for key in ("shifted_no_refit", "shifted_fresh_fit_short", "shifted_refit"):
            c, n = r[key + "_counts"]
            r[key] = c / n
        row["directions"]["%+d" % d] = r
        if log:
            log("%s %+d: same %.3f, no refit %.3f, fresh short %.3f (%s), refit %.3f (%s), %.1f s "
                "recording, %.1f s wall, %d wrong movements (%d more held) in %.2f min"
                % (name, d, row["same_position"], r["shifted_no_refit"], r["shifted_fresh_fit_short"],
                   r["fresh_model"], r["shifted_refit"], r["refit_model"], r["refit_recording_s"],
                   r["refit_wall_s"], r["wrong_movements"], r["held_starts"], r["minutes"]))
    dirs = list(row["directions"].values())
    for key in ("shifted_no_refit", "shifted_fresh_fit_short", "shifted_refit"):
        c = sum(x[key + "_counts"][0] for x in dirs)
        n = sum(x[key + "_counts"][1] for x in dirs)
        row[key] = c / n
    row["refit_recording_s"] = float(np.mean([x["refit_recording_s"] for x in dirs]))
    row["refit_wall_s"] = float(max(x["refit_wall_s"] for x in dirs))
    for key, n in (("shifted_no_refit_wrong_movement_per_min", "wrong_movements"),
                   ("shifted_no_refit_held_per_min", "held_starts")):
        row[key] = sum(x[n] for x in dirs) / sum(x["minutes"] for x in dirs)
    return row


def pool(rows):
    out = {}
    c = sum(r["same_position_counts"][0] for r in rows)
    n = sum(r["same_position_counts"][1] for r in rows)
    out["same_position"] = c / n
    dirs = [x for r in rows for x in r["directions"].values()]
    for key in ("shifted_no_refit", "shifted_fresh_fit_short", "shifted_refit"):
        out[key] = sum(x[key + "_counts"][0] for x in dirs) / sum(x[key + "_counts"][1] for x in dirs)
    out["refit_recording_s"] = float(np.mean([x["refit_recording_s"] for x in dirs]))
    out["refit_recording_s_max"] = float(max(x["refit_recording_s"] for x in dirs))
    out["refit_wall_s"] = float(max(x["refit_wall_s"] for x in dirs))
    out["refit_wall_s_mean"] = float(np.mean([x["refit_wall_s"] for x in dirs]))
    for key, n in (("shifted_no_refit_wrong_movement_per_min", "wrong_movements"),
                   ("shifted_no_refit_held_per_min", "held_starts")):
        out[key] = sum(x[n] for x in dirs) / sum(x["minutes"] for x in dirs)
    out["refit_over_same_position"] = out["shifted_refit"] / out["same_position"]
    out["refit_beats_fresh"] = out["shifted_refit"] > out["shifted_fresh_fit_short"]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(DATA), help="folder of NAME_train.npz / NAME_test.npz pairs")
    ap.add_argument("--channels", default="0,3,7", help="trained channels (default %(default)s)")
    ap.add_argument("--participants", default=None, help="e.g. 1-12 or 2,5,7 (default: every pair)")
    ap.add_argument("--tune", action="store_true",
                    help="score on the train file's other cycles (settings are chosen this way)")
    ap.add_argument("--no-cache", action="store_true", help="refit the old weights even if cached")
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    a = ap.parse_args(argv)
    chans = [t.strip() for t in a.channels.split(",")]
    if not chans or not all(t.isdigit() for t in chans) or len(set(chans)) != len(chans):
        ap.exit(2, "refit.py: --channels must be distinct channel indices like 0,3,7, got %r\n" % a.channels)
    todo, _ = online_replay.chosen_pairs(ap, "refit.py", a.data, a.participants)

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for name, tr, te in todo:
                rows.append(participant(name, tr, te, a.channels, a.tune, not a.no_cache, tmp, log))
    except (RecordingError, ValueError) as e:
        ap.exit(2, "refit.py: %s\n" % str(e).replace("\n", " "))
    pooled = pool(rows)
    print("re-fit after rotating the armband by one electrode (both directions), channels %s, %s"
          % (a.channels, "scored on the train files' cycles 2-4 (--tune)" if a.tune else "scored on the test files"))
    print("| participant | same position | shifted, no re-fit | shifted, fresh fit on the short recording "
          "| shifted, re-fit | recording (s) | re-fit wall (s) | wrong movements / min, no re-fit "
          "| held instead / min |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows + [dict(pooled, name="**pooled**")]:
        print("| %s | %.3f | %.3f | %.3f | %.3f | %.1f | %.1f | %.2f | %.2f |"
              % (r["name"], r["same_position"], r["shifted_no_refit"], r["shifted_fresh_fit_short"],
                 r["shifted_refit"], r["refit_recording_s"], r["refit_wall_s"],
                 r["shifted_no_refit_wrong_movement_per_min"], r["shifted_no_refit_held_per_min"]))
    print("targets: re-fit / same position %.3f (>= 0.95 %s), re-fit > fresh fit %s, recording <= 30 s "
          "(longest %.1f s) %s, wrong movements without a re-fit %.2f / min (<= 1 %s)"
          % (pooled["refit_over_same_position"], "met" if pooled["refit_over_same_position"] >= 0.95 else "NOT met",
             "met" if pooled["refit_beats_fresh"] else "NOT met", pooled["refit_recording_s_max"],
             "met" if pooled["refit_recording_s_max"] <= 30.0 else "NOT met",
             pooled["shifted_no_refit_wrong_movement_per_min"],
             "met" if pooled["shifted_no_refit_wrong_movement_per_min"] <= 1.0 else "NOT met"))
    if a.json:
        import json
        print(json.dumps({"pooled": pooled, "participants": rows, "channels": a.channels, "tune": a.tune},
                         default=lambda o: o.item() if isinstance(o, np.generic) else str(o)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
