"""Online replay benchmark: what a user of the hand would feel, on real recordings.

    python benchmarks/online_replay.py [--data DIR] [--channels 0,3,7] [--participants 1-12]
                                       [--control calibrated|defaults|raw] [--json]
                                       [--timescale board|recording]
                                       [--select td3:10,td3:20,hudgins4:10,hudgins4:20]

--timescale: board (default) fits and replays at the board's durations: the
board's window and hop (device.config WINDOW / HOP samples at FS_HZ, 64 ms /
32 ms) in samples of the recording's rate (64 / 32 samples at 3DC's 1000 Hz),
the recording not resampled; recording: device.config's WINDOW / HOP samples
at the recording's own rate (128 ms / 64 ms at 1000 Hz).

--select: `trainer fit --select` (per user, the feature set and hidden width
with the lowest cross-validated control cost on the TRAIN file).

For every `*_train.npz` / `*_test.npz` pair in DIR (default
`../shared/datasets/3dc` from the repository root), fit the device weights with
the trainer on the train file only (`trainer.fit.run_fit`, which also
calibrates the control on it), then replay each test segment through the
unchanged device `App` (integer features and network, gate, smoothing, hand
control, servos) from a fresh start after --lead-ms (LEAD_MS) of the user's
rest from the TRAIN file (so the motion authority's entry rule, one rest
window before anything moves, is met as at a power-up at rest; only windows
ending a whole window into the segment are scored), and score it
(`trainer.online`): timing from each segment's EMG onset.

--control chooses what the App runs with the fitted network:
  calibrated  the weights module as `trainer fit` writes it (its per-user
              control calibration; hand_config defaults where it has none)
  defaults    the same network with the calibration removed: hand_config's
              smoothing defaults (today's pipeline)
  raw         the paper's plain pipeline: every window's class drives the hand
              (no gate, no vote, no debounce, no confidence threshold)

Test files are only read to replay and score; nothing is chosen on them.
Fits are cached in build/online_replay/ by the train file's and the trainer's
contents (`--no-cache` refits). With --json the last line is one object:
{"pooled": {...}, "participants": [{"name": ..., ...}], "channels": [...],
 "minutes_rest": float, "control": str}.
"""

import argparse
import glob
import hashlib
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from device import config, hand_config  # noqa: E402
from device.app import App  # noqa: E402
from device.model import load_model  # noqa: E402
from host.checks import int_span  # noqa: E402
from trainer import evaluate, export, online  # noqa: E402
from trainer.recording import RecordingError, load_recording, load_recordings  # noqa: E402

DATA = next((d for d in (ROOT.parent / "shared" / "datasets" / "3dc",
                         ROOT.parent.parent / "shared" / "datasets" / "3dc") if d.is_dir()),
            ROOT.parent / "shared" / "datasets" / "3dc")     # a checkout beside shared/, or a worktree
CACHE = ROOT / "build" / "online_replay"
CONTROLS = ("calibrated", "defaults", "raw")
TIMESCALES = ("board", "recording")
LEAD_MS = 500       # rest fed before every test segment (the user at rest when the hand starts)
BOARD_WINDOW_MS = 1000.0 * config.WINDOW / config.FS_HZ     # 64 ms
BOARD_HOP_MS = 1000.0 * config.HOP / config.FS_HZ           # 32 ms


def window_hop(fs, timescale):
    """(window, hop) in samples at `fs` Hz for `timescale` (see the module docstring)."""
    if timescale == "recording":
        return config.WINDOW, config.HOP
    return (max(2, int(round(BOARD_WINDOW_MS * fs / 1000.0))),
            max(1, int(round(BOARD_HOP_MS * fs / 1000.0))))


def timescale_text(fs, timescale):
    w, h = window_hop(fs, timescale)
    txt = "%d-sample windows, %d-sample hops at %g Hz = %g ms / %g ms" % (w, h, fs, 1000.0 * w / fs,
                                                                          1000.0 * h / fs)
    if timescale == "board":
        txt += (" (the board's %d/%d at %d Hz; recording not resampled)"
                % (config.WINDOW, config.HOP, config.FS_HZ))
    return txt
RAW_CFG = dict(VOTE_N=1, ONSET_K=1, CONF_MIN_Q14=0)


class ReplayHAL:
    """Device HAL that feeds one recorded segment, `hop` samples per poll, by
    bulk writes into the ring (as DMA would); no FSR contact, motors ignored."""
    servos = 3
    regions = 3
    fsr_max = 4095
    supply_mv = 3300

    def __init__(self, emg, fs, adc_min, adc_max, hop):
        self.x = np.asarray(emg, dtype=np.int64)
        self.channels = self.x.shape[1]
        self.fs = fs
        self.adc_min = adc_min
        self.adc_max = adc_max
        self.hop = hop
        self.pos = 0
        self.ring = None
        self.pulse = [0, 0, 0]

    def start_emg(self, ring):
        self.ring = ring
        self.view = np.frombuffer(ring.buf, dtype=np.uint16).reshape(ring.channels, ring.stride)

    def stop_emg(self):
        pass

    @property
    def done(self):
        return self.pos >= len(self.x)

    def poll(self):
        r = self.ring
        blk = (self.x[self.pos:self.pos + self.hop] - r.adc_min).T.astype(np.uint16)
        n = blk.shape[1]
        w, cap = r.slot(), r.capacity
        done = 0
        while done < n:
            k = min(n - done, cap - w)
            self.view[:, w:w + k] = blk[:, done:done + k]
            self.view[:, w + cap:w + cap + k] = blk[:, done:done + k]
            done += k
            w = (w + k) % cap
        r.commit(n)
        self.pos += n

    def ticks_us(self):
        return self.pos * 1000000 // self.fs

    def servo_pulse_us(self, index, pulse_us):
        self.pulse[index] = pulse_us

    def fsr_read(self, region):
        return 0

    def motor_duty(self, region, duty_u16):
        pass

    def status(self, code):
        pass


def replay(model, cfg, emg, fs, lead=None, held=None):
    """Run `emg` [n, model.channels] through a fresh `App`: per window its end
    time (ms from the segment start), raw class, decision, servo travel (deg),
    commanded speed (Q8) and mean activity (Q4). `lead` [m, channels] (m a
    multiple of the hop) is fed first: the user at rest when the hand starts,
    so the motion authority's entry rule (nothing moves before one rest window)
    is met before the segment, as at a power-up at rest. Windows that end
    inside the lead or less than one window into the segment are not returned.
    `held`: a list that gets each returned window's `App.hold` (True: the hand
    held, so the decision moved nothing)."""
    n0 = 0 if lead is None else len(lead)
    x = emg if lead is None else np.concatenate([np.asarray(lead), np.asarray(emg)])
    hal = ReplayHAL(x, fs, model.adc_min, model.adc_max, model.hop)
    app = App(hal, model=model, cfg=cfg)
    app.start()
    t, raw, dec, trav, speed, level = [], [], [], [], [], []
    prev = list(app.angles)
    end = model.window
    act = app.clf.activity
    while True:
        if app.step():
            a = list(app.angles)
            moved = sum(abs(p - q) for p, q in zip(a, prev)) / 10.0
            prev = a
            if end - n0 >= model.window:
                trav.append(moved)
                t.append(1000.0 * (end - n0) / fs)
                raw.append(app.raw_class)
                dec.append(app.decision)
                speed.append(app.hand.scale_q8)
                level.append(sum(act[c] for c in range(len(act))) // len(act))
                if held is not None:
                    held.append(app.hold)
            end += model.hop
        elif hal.done and not app.clf.ring.ready():
            break
    return t, raw, dec, trav, speed, level


def rest_lead(rec, chs, hop, lead_ms):
    """The first `lead_ms` (rounded down to whole hops) of the first rest
    segment of `rec` long enough, channels `chs`; None for lead_ms 0 or none."""
    n = int(lead_ms * rec.fs / 1000.0) // hop * hop
    if n <= 0:
        return None
    rest = list(rec.class_names).index(hand_config.REST_NAME)
    for s0, ln in zip(rec.segment_starts, rec.segment_lengths):
        if ln >= n and rec.labels[s0] == rest and rec.labels[s0 + n - 1] == rest:
            return rec.emg[s0:s0 + n][:, chs]
    return None


def chosen_pairs(ap, prog, data, participants):
    """`pairs` of folder `data` for the `--participants` text (None: all), or
    `ap.exit(2, ...)` with one line naming `prog` on a bad span, a missing
    folder or no pairs (the 3DC benchmarks' shared argument check)."""
    parts = None
    if participants:
        try:
            parts = set(int_span(participants, 1, 99, "--participants"))
        except ValueError:
            ap.exit(2, "%s: --participants must look like 1-12 or 2,5,7, got %r\n" % (prog, participants))
    if not os.path.isdir(data):
        ap.exit(2, "%s: --data %s is not a folder\n" % (prog, data))
    todo = pairs(data, parts)
    if not todo:
        ap.exit(2, "%s: no *_train.npz / *_test.npz pairs in %s\n" % (prog, data))
    return todo, parts


def pairs(data, participants=None):
    """(name, train path, test path) of every *_train.npz with a *_test.npz in `data`,
    optionally only those whose number (digits in the name) is in `participants`."""
    out = []
    for tr in sorted(glob.glob(os.path.join(data, "*_train.npz"))):
        name = os.path.basename(tr)[:-len("_train.npz")]
        te = os.path.join(data, name + "_test.npz")
        if not os.path.isfile(te):
            continue
        digits = "".join(ch for ch in name if ch.isdigit())
        if participants is not None and (not digits or int(digits) not in participants):
            continue
        out.append((name, tr, te))
    return out


def _code_hash():
    h = hashlib.sha256()
    for pat in ("trainer/*.py", "device/model.py", "device/dsp/features_td.py", "device/dsp/features_fd.py",
                "device/config.py", "device/hand/control.py", "device/hand/gate.py", "device/hand_config.py"):
        for f in sorted(ROOT.glob(pat)):
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def fit_cached(train, channels, use_cache=True, select="", window=config.WINDOW, hop=config.HOP):
    """Path of the weights module `trainer fit` writes for `train` (cached)."""
    from trainer import fit
    h = hashlib.sha256(Path(train).read_bytes()).hexdigest()[:16]
    key = "%s-%s-w%dh%d-%s" % (h, channels.replace(",", "_").replace(":", "-"), window, hop, _code_hash())
    if select:
        key += "-" + hashlib.sha256(select.encode()).hexdigest()[:8]
    CACHE.mkdir(parents=True, exist_ok=True)
    out = CACHE / ("w_%s.py" % key)
    rep = CACHE / ("w_%s.json" % key)
    if use_cache and out.is_file() and rep.is_file():
        return out, json.loads(rep.read_text())
    r = fit.run_fit_select([train], (), str(out), channels=channels, progress=False, window=window, hop=hop,
                           candidates=fit.parse_candidates(select) if select else ())
    rep.write_text(json.dumps(r, default=evaluate._json_default))
    return out, r


def without_calibration(mod):
    """The same network with the per-user control calibration removed (a
    module object whose control fields are the device defaults, re-signed)."""
    from device import model as dmodel
    if not hasattr(mod, "VOTE_N"):
        return mod
    f = {name: getattr(mod, name) for name, _ in dmodel.FIELDS}
    f.update(VOTE_N=0, ONSET_K=0, CONF_MIN_Q14=(), REST_GATE_Q4=())
    f["CHECKSUM"] = dmodel.checksum_of(lambda n: f[n])
    if hasattr(mod, "SPEED_CHECKSUM"):      # proportional speed is no decision control: kept
        for name in ("SPEED_REST_Q4", "SPEED_LEVEL_Q4", "SPEED_CHECKSUM"):
            f[name] = getattr(mod, name)
    out = type("Weights", (), f)
    out.__name__ = getattr(mod, "__name__", "?") + " (device defaults)"
    return out


def _speed_range(cfg):
    """(floor, ceiling) of the speed fraction, Q8 (device.hand.control.Speed)."""
    from device.hand.control import SPEED_MAX_Q8
    return cfg.PROP_MIN_PCT * 256 // 100, SPEED_MAX_Q8


def run(data, channels, participants, control, use_cache=True, log=None, select="", timescale="board",
        lead_ms=LEAD_MS):
    rows, pooled_segs, rest = [], [], None
    speed_segs = []
    cfg = hand_config
    for name, tr, te in pairs(data, participants):
        train = load_recording(tr)         # the fit's window and hop in its samples; the rest lead
        window, hop = window_hop(train.fs, timescale)
        wpath, fitrep = fit_cached(tr, channels, use_cache, select, window, hop)
        mod = export.load_weights_module(wpath)
        cfg = hand_config
        if control == "defaults":
            mod = without_calibration(mod)
        elif control == "raw":
            mod = without_calibration(mod)
            cfg = hand_config.Config(**RAW_CFG)
        model = load_model(mod)
        rec = load_recordings([te])[0]
        if tuple(rec.class_names) != tuple(model.class_names):
            raise RecordingError(te, "classes %r differ from the training file's %r"
                                 % (rec.class_names, model.class_names))
        rest = list(model.class_names).index(hand_config.REST_NAME)
        chs = list(model.electrodes)
        lead = rest_lead(train, chs, model.hop, lead_ms)
        segs = []
        for s0, n in zip(rec.segment_starts, rec.segment_lengths):
            lab = rec.labels[s0:s0 + n]
            if lab.min() != lab.max() or lab[0] < 0:
                continue              # score single-gesture segments only
            t, raw, dec, trav, speed, level = replay(model, cfg, rec.emg[s0:s0 + n][:, chs], int(model.fs), lead)
            segs.append(online.Segment(int(lab[0]), 1000.0 * n / rec.fs, t, raw, dec, trav,
                                       speed_q8=speed, level_q4=level))
        online.mark_onsets(segs, rest, 1000.0 * window / rec.fs)
        sc = online.score(segs, rest)
        sc.update(online.speed_error(segs, rest, model.speed, *_speed_range(cfg)))
        speed_segs.append((segs, model.speed))
        sc["name"] = name
        sc.update(fs=rec.fs, window=window, hop=hop, window_ms=1000.0 * window / rec.fs,
                  hop_ms=1000.0 * hop / rec.fs)
        sc["calibration"] = fitrep.get("calibration")
        sc["model"] = fitrep.get("model", "net")
        sc["selection"] = fitrep.get("selection")
        # float vs device argmax on the fit's own scored windows (training data)
        sc["int_float_agreement"] = fitrep.get("agreement")
        rows.append(sc)
        pooled_segs += segs
        if log:
            log(sc)
    pooled = online.score(pooled_segs, rest) if pooled_segs else {}
    errs = [online.speed_error(sg, rest, lv, *_speed_range(cfg)) for sg, lv in speed_segs]
    n_sp = sum(e["speed_segments"] for e in errs)
    pooled["speed_error"] = (sum(e["speed_error"] * e["speed_segments"] for e in errs if e["speed_segments"])
                             / n_sp if n_sp else None)
    pooled["speed_segments"] = n_sp
    pooled["proportional"] = bool(cfg.PROPORTIONAL) and any(lv is not None for _, lv in speed_segs)
    fs = rows[-1]["fs"] if rows else config.FS_HZ
    pooled.update(window_ms=rows[-1]["window_ms"] if rows else None,
                  hop_ms=rows[-1]["hop_ms"] if rows else None, timescale=timescale,
                  timescale_text=timescale_text(fs, timescale))
    return pooled, rows


KEYS = (("rest_onsets_per_min", "rest onsets / min", "%.2f"),
        ("rest_travel_deg_per_min", "rest travel deg / min", "%.1f"),
        ("wrong_first", "wrong first", "%.3f"),
        ("false_starts_per_min", "false starts / min (all segments)", "%.2f"),
        ("within_300ms", "correct within 300 ms", "%.3f"),
        ("within_500ms", "correct within 500 ms", "%.3f"),
        ("median_time_to_correct_ms", "median time to correct ms", "%s"),
        ("median_emg_onset_ms", "median EMG onset after the prompt ms", "%s"),
        ("within_500ms_from_cue", "correct within 500 ms of the prompt", "%.3f"),
        ("steady_correct", "steady correct (>= 500 ms after the onset)", "%.3f"),
        ("window_accuracy", "window accuracy (raw)", "%.3f"),
        ("never_correct_segments", "never correct", "%d"),
        ("speed_error", "speed error", "%.3f"))


def _fmt(fmt, v):
    if v is None:
        return "-"
    return fmt % v if fmt != "%s" else ("%.0f" % v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(DATA), help="folder of NAME_train.npz / NAME_test.npz pairs")
    ap.add_argument("--channels", default="0,3,7", help="trainer fit --channels (default %(default)s)")
    ap.add_argument("--participants", default=None, help="e.g. 1-12 or 2,5,7 (default: every pair)")
    ap.add_argument("--control", default="calibrated", choices=CONTROLS)
    ap.add_argument("--timescale", default="board", choices=TIMESCALES,
                    help="board: the board's window/hop durations (default); recording: "
                         "device.config's window/hop samples at the recording's rate")
    ap.add_argument("--lead-ms", type=float, default=LEAD_MS,
                    help="ms of the user's training rest fed before every test segment, so the hand "
                         "starts armed (default %(default)s; 0: from a bare fresh start)")
    ap.add_argument("--no-cache", action="store_true", help="refit even if a cached fit exists")
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--select", default="", metavar="F:H,...",
                    help="trainer fit --select candidates (default: none, td3 with 10 hidden)")
    a = ap.parse_args(argv)
    if a.select:
        from trainer.fit import parse_candidates
        try:
            parse_candidates(a.select)
        except ValueError as e:
            ap.exit(2, "online_replay.py: %s\n" % e)
    if a.lead_ms < 0:
        ap.exit(2, "online_replay.py: --lead-ms must be >= 0, got %g\n" % a.lead_ms)
    _, parts = chosen_pairs(ap, "online_replay.py", a.data, a.participants)

    def log(sc):
        print("%s: rest onsets %d in %.2f min, wrong first %d/%d, within 500 ms %.2f, steady %.3f, "
              "window %.3f" % (sc["name"], sc["rest_onsets"], sc["minutes_rest"],
                               sc["wrong_first_segments"], sc["active_segments"], sc["within_500ms"],
                               sc["steady_correct"], sc["window_accuracy"]), file=sys.stderr, flush=True)

    try:
        pooled, rows = run(a.data, a.channels, parts, a.control, not a.no_cache, log, a.select,
                           a.timescale, a.lead_ms)
    except (RecordingError, ValueError) as e:
        ap.exit(2, "online_replay.py: %s\n" % e)
    print("online replay (%s control), %d participants, channels %s, %.2f rest minutes, %d active segments"
          % (a.control, len(rows), a.channels, pooled["minutes_rest"], pooled["active_segments"]))
    print("timescale %s: %s" % (a.timescale, pooled["timescale_text"]))
    print("each test segment from a fresh start after %.0f ms of the user's training rest" % a.lead_ms)
    print("| participant | " + " | ".join(lbl for _, lbl, _ in KEYS) + " |")
    print("|" + "---|" * (len(KEYS) + 1))
    for r in rows + [dict(pooled, name="**pooled**")]:
        print("| %s | %s |" % (r["name"], " | ".join(_fmt(f, r[k]) for k, _, f in KEYS)))
    lo, hi = pooled["rest_onsets_ci_per_min"]
    print("rest onsets: %d in %.2f min (Poisson 95 %% interval %.2f-%.2f / min); wrong first %d of %d; "
          "false starts (a movement other than the label started: hal_sim's false movements) %d, "
          "%d of them in active segments"
          % (pooled["rest_onsets"], pooled["minutes_rest"], lo, hi, pooled["wrong_first_segments"],
             pooled["active_segments"], pooled["false_starts"], pooled["wrong_starts"]))
    print("timing: time to correct and within 300/500 ms from each active segment's EMG onset (the first "
          "window whose activity has risen %.0f %% of the way from the user's rest level to the segment's held "
          "level; its start), the user's reaction to the prompt excluded, and steady correct from 500 ms after "
          "it; from the prompt: within 300 ms %s, within 500 ms %s, median %s ms, steady correct %s"
          % (100 * online.ONSET_FRACTION, _fmt("%.3f", pooled["within_300ms_from_cue"]),
             _fmt("%.3f", pooled["within_500ms_from_cue"]),
             _fmt("%s", pooled["median_time_to_correct_from_cue_ms"]),
             _fmt("%.3f", pooled["steady_correct_from_cue"])))
    ag = [r["int_float_agreement"] for r in rows if r.get("int_float_agreement") is not None]
    print("speed (proportional %s): speed error %s over %d segments (mean |commanded - reference| speed "
          "fraction, reference from each test segment's held contraction level and the user's "
          "training calibration)" % ("on" if pooled["proportional"] else "off",
                                     _fmt("%.3f", pooled["speed_error"]), pooled["speed_segments"]))
    print("models: %s; int/float agreement (fit validation windows) min %.4f, mean %.4f"
          % (", ".join("%s %s%s" % (r["name"], r["model"], " " + r["selection"]["chosen"]
                                    if r.get("selection") else "") for r in rows), min(ag) if ag else float("nan"),
             float(np.mean(ag)) if ag else float("nan")))
    if a.json:
        print(json.dumps({"pooled": pooled, "participants": rows,
                          "channels": [int(c) for c in a.channels.split(",")] if a.channels[0].isdigit()
                          else a.channels,
                          "minutes_rest": pooled["minutes_rest"], "control": a.control,
                          "timescale": a.timescale, "window_ms": pooled["window_ms"],
                          "hop_ms": pooled["hop_ms"]},
                         default=lambda o: o.item() if isinstance(o, np.generic) else str(o)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
