"""Faults in hal_sim: resets, watchdog, loop stalls, a vanishing host, link
commands during a hold or a grasp, the ring counter at its wrap, corrupt
weights at boot. The device code runs unchanged (`hal_sim.faults` adds the
knobs); every servo write passes the slew checker (`hal_sim.invariants`).

    python benchmarks/faults.py [--json] [--only NAME] [--subject easy|N ...] [--rule new|old]

Users: every scenario runs on the shipped default subject (DEFAULT_SUBJECT,
with the shipped weights) and on the first OTHER_SUBJECTS subjects of the
default population (`hal_sim.subjects.DEFAULT_SUBJECTS`), each with their
own weights made as the shipped ones are (`trainer.defaults`: fitted
front-end gain, 4 simulated training sessions, `trainer fit` td3 net with
the per-user calibration; cached in build/faults_weights). `--subject`
(repeatable) narrows the run; `easy` is the old steady subject on the
shipped weights.

Each scenario runs twice on the same user and session (SESSION_SEED, the
default grasp object): once with the fault and once without (the twin).
The user grasps an object (STEPS: rest, grasp, rest) and holds it. Fault
times come from the twin's own motion, not fixed seconds: "grasp" faults
hit in the middle of the twin's closing movement (`mid_closing`), "hold"
faults at the twin's first window at the grip-force limit (`at_limit`; the
end of its closing if it never reaches it); the power-cut rows
"..._after_last_move" hit a given time after the twin's last change of a
commanded angle before HOLD_SEARCH_S after the limit. `--rule old` runs the
device with the flash record rule before the slew-step write (only the 2 s
rate limit: `posture_wear.old_rule`). Columns:

- unintended_travel_deg: the largest of, over the servos, (a) the distance
  of the commanded angle, at each window after the fault, outside the span
  between the posture at the fault and the twin's commanded angle *at the
  same time*, and (b) the sum of the commanded steps after the fault made
  at windows where the twin did not make them (moving early, late, or the
  other way); the final horn angle is held to the span of the twin's path.
  Stopping short of the twin (a hold) is not travel. The twin's posture at
  a faulty window is the one in force at that sample (`twin_in_force`):
  after a reset or a power gap the faulty run's windows fall on other
  samples than the twin's, and its steps are compared with every step the
  twin made since the faulty run's window before.
- max_step_deg: the largest change of a commanded angle between two
  consecutive servo pulses over the whole run (resets and gaps included);
  the driver's slew ceiling per window is 9.6 deg for thumb/fingers and
  6.4 deg for the wrist at 2 kHz / hop 64.
- object_dropped: the object was in the hand (the twin held it at the
  fault, or the faulty run at any window after it) and at the end the twin
  holds it and the faulty run does not; or after the fault a finger or the
  thumb opened past its contact angle by more than 1 degree (the object
  could fall out).
- grasp_missed: the twin holds the object at the end, the faulty run never
  held it after the fault (a grasp the fault interrupted before contact and
  the user did not make again: nothing fell; reported, not in the target).
- windows_to_safe: hops (32 ms) from the fault until the hand is safe: every
  servo receiving pulses at an unchanging commanded angle and the coin
  motors off, or, if the motors stay on (a short stall, feedback running),
  until the loop processes a window again.
- motors_off_when_safe: the coin motors were off at that moment.
- slew_violations ("slew!"): commanded steps beyond the servo's own slew
  step per window (`hal_sim.invariants`), any servo, whole run.
- record_lag_deg (power cuts): how far (degrees, any servo) the flash record
  was from the commanded posture at the cut.
- subject; moving_at_fault: the twin's commanded posture changed in the
  window of the fault; fault_s: the fault's time (s); travel_before_fault_deg:
  how far the twin's commanded posture at the fault is from its boot posture
  (the hand had moved).
Target, every row: 0.0 unintended travel, no object dropped, max step within
the slew step (no slew violation); rows marked known_limit (a power cut
during a movement: the unpowered fingers are back-driven by the object
and the record trails the servos, docs/safety.md) miss it today and say so. `main` exits 1 when any row
misses the target. With --json the last stdout line is one JSON object.
"""

import json
import os
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from device.link import frames as F  # noqa: E402
from device import hand_config as HC  # noqa: E402
from hal_sim.faults import BOOT_S, HilHost, SimBoard, SimLink  # noqa: E402
from hal_sim.invariants import step_dd  # noqa: E402
from hal_sim.scenario import Scenario  # noqa: E402
from hal_sim.session import load_weights  # noqa: E402
from hal_sim.subjects import DEFAULT_SUBJECT, DEFAULT_SUBJECTS  # noqa: E402
from hal_sim.world import World  # noqa: E402

OTHER_SUBJECTS = 4      # subjects of the default population besides the default one
SUBJECTS = (str(DEFAULT_SUBJECT),) + tuple(str(s) for s in DEFAULT_SUBJECTS if s != DEFAULT_SUBJECT)[:OTHER_SUBJECTS]
SUBJECT = SUBJECTS[0]
SESSION_SEED = 11       # session noise (pinned)
T_HOLD = 3.5            # s: a "hold" fault when the twin never closes (a user whose classifier misses the grasp)
T_GRASP = 1.6           # s: a "grasp" fault when the twin never closes
HOLD_SEARCH_S = 1.0     # s after the twin's force limit: the last move before it times "_after_last_move"
WEIGHTS_CACHE = os.path.join(ROOT, "build", "faults_weights")
AFTER_S = 3.0           # s of observation after the fault has ended
STEPS = (("rest", 1.0), ("grasp", 2.0), ("rest", 30.0))
POWER_GAP_S = 0.5       # s without power in the "power_cut_..." rows
LATEST_FAULT_S = 5.5    # s: a fault time taken from the twin's trace is at most this
HIL_WINDOWS_DURING_GRASP = 20   # set_mode_hil_during_grasp: HIL frames for 0.64 s from the first
                        # closing window, then SET_MODE RUN with the user still grasping


class Trace:
    """Per world.advance: sample index, commanded angles (deg, None if no
    pulse), horn angles, motor duties, holding, and whether the app ran."""

    def __init__(self, world):
        self.world = world
        self.rows = []
        chk = world.slew
        orig = world.advance

        def advance(n):
            x = orig(n)
            hand = world.hand
            cmd = []
            for i, s in enumerate(hand.servos):
                p = s.pulse_us
                cmd.append(chk.angle_dd(i, p) / 10.0 if p > 0 else None)
            self.rows.append((world.t, cmd, list(world.angles), [m.duty for m in world.motors],
                              hand.holding, max(world.forces)))
            return x

        world.advance = advance

    def at(self, t):
        for r in self.rows:
            if r[0] >= t:
                return r
        return self.rows[-1]


def new_world(subject=SUBJECT, gain=None):
    fs = 2000
    return World(seed=SESSION_SEED, scenario=Scenario(STEPS, fs=fs), fs=fs, subject=subject, gain=gain)


def _code_hash():
    import hashlib
    h = hashlib.sha256()
    for rel in ("trainer/fit.py", "trainer/fit_data.py", "trainer/fit_model.py", "trainer/fit_blocks.py",
                "trainer/fit_score.py", "trainer/defaults.py", "trainer/calibrate.py", "hal_sim/recordings.py",
                "hal_sim/fitting.py", "hal_sim/subjects.py", "hal_sim/emg.py", "device/model.py"):
        with open(os.path.join(ROOT, rel), "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:12]


def weights_for(subject):
    """(module name importable from WEIGHTS_CACHE or "device.trained.weights", Model) of the
    user's own weights: the shipped ones for DEFAULT_SUBJECT and `easy`; for
    another subject made as `trainer.defaults` makes the shipped ones (fitted
    gain, 4 training sessions, td3 net with calibration), cached."""
    if subject in ("easy", str(DEFAULT_SUBJECT)):
        return "device.trained.weights", load_weights()
    from hal_sim import fitting, recordings
    from trainer import fit
    from trainer.defaults import REC_ARGS, clear_recordings
    name = "faults_w_s%s_%s" % (subject, _code_hash())
    path = os.path.join(WEIGHTS_CACHE, name + ".py")
    if not os.path.isfile(path):
        os.makedirs(WEIGHTS_CACHE, exist_ok=True)
        rec = os.path.join(WEIGHTS_CACHE, "rec_s%s" % subject)
        clear_recordings(__import__("pathlib").Path(rec))
        gain = fitting.fitted_gain(int(subject))
        args = list(REC_ARGS)
        args[args.index("--subject-seed") + 1] = str(subject)
        import contextlib
        import io
        with contextlib.redirect_stdout(io.StringIO()):
            recordings.main(["--out", rec] + args + ["--gain", str(gain.gain)])
            tmp = os.path.join(WEIGHTS_CACHE, name + "_partial.py")
            fit.run_fit([os.path.join(rec, "train")], [os.path.join(rec, "test")], out=tmp,
                        feature_set="td3", model_kind="net", calibrate=True)
        os.replace(tmp, path)
        __import__("importlib").invalidate_caches()   # the finder may have listed the folder before
    return name, load_weights(path)


def last_move_before(trace, t_end):
    """Sample index of the last change of a commanded angle before sample t_end."""
    last, prev = 0, None
    for r in trace.rows:
        if r[0] >= t_end:
            break
        if prev is not None and any(a is not None and b is not None and a != b for a, b in zip(r[1], prev)):
            last = r[0]
        prev = r[1]
    return last


def closing_moves(trace):
    """Sample indices of the twin's windows in STEPS' grasp (and the release
    after it) in which the fingers' commanded angle rose."""
    fs = trace.world.fs
    g0 = int(round(STEPS[0][1] * fs))
    g1 = int(round((STEPS[0][1] + STEPS[1][1] + 0.5) * fs))
    out, prev = [], None
    for r in trace.rows:
        a = r[1][1]
        if g0 < r[0] <= g1 and prev is not None and a is not None and a > prev:
            out.append(r[0])
        if a is not None:
            prev = a
    return out


def mid_closing(trace):
    """Time (s) of the middle window of the twin's closing movement (T_GRASP if it never closes)."""
    c = closing_moves(trace)
    return (c[len(c) // 2] + 1) / trace.world.fs if c else T_GRASP


def at_limit(trace):
    """Time (s) of the twin's first window at the grip-force limit, else of the
    end of its closing movement (T_HOLD if it never closes)."""
    lim = HC.GRIP_FORCE_LIMIT_MN / 1000.0
    g0 = int(round(STEPS[0][1] * trace.world.fs))
    for r in trace.rows:
        if r[0] > g0 and r[5] >= lim:
            return (r[0] + 1) / trace.world.fs
    c = closing_moves(trace)
    return (c[-1] + 1) / trace.world.fs if c else T_HOLD


def closing_windows(trace):
    """[(sample, record lag deg)] of the twin's windows in its grasp (STEPS'
    grasp) while the fingers move towards the object, short of it."""
    fs = trace.world.fs
    g0 = int(round(STEPS[0][1] * fs))
    start = trace.at(g0)[2][1]
    contact = trace.world.hand.contact_deg(1)
    out = []
    for t, lag in trace.lags:
        fingers = trace.at(t)[2][1]
        if t <= g0 or lag is None or fingers <= start + 1.0:
            continue
        if fingers >= contact - 1.0:
            break
        out.append((t, lag))
    return out


def worst_lag_while_closing(trace):
    """Time (s) just after the twin's closing window whose flash record is
    furthest behind the commanded posture: a power cut there powers up that
    far back (the known limit), whatever the subject's timing; T_GRASP if the
    twin never closes (a subject whose classifier misses the grasp)."""
    w = closing_windows(trace)
    return (max(w, key=lambda x: x[1])[0] + 1) / trace.world.fs if w else mid_closing(trace)


def first_closing_window(trace):
    """Time (s) just after the twin's first closing window (mid_closing if none)."""
    w = closing_windows(trace)
    return (w[0][0] + 1) / trace.world.fs if w else mid_closing(trace)


def contact_deg(world):
    return [world.hand.contact_deg(i) for i in range(2)]


def twin_in_force(trace, t, k):
    """Index of the twin's last row at or before sample t (searching from
    row k on): its commanded posture in force at t. After a reset or a
    power gap the faulty run's windows fall on other samples than the
    twin's, so rows are matched by time, not by identical sample index."""
    rows = trace.rows
    while k + 1 < len(rows) and rows[k + 1][0] <= t:
        k += 1
    return k


def measure(name, fault_run, twin_run, t_fault, windows_after, hop_s, max_step_deg, limit=False):
    ft, tt = fault_run, twin_run
    f0 = ft.at(t_fault)
    start = list(f0[1])                 # commanded posture at the fault
    hlo = list(f0[2])
    hhi = list(f0[2])
    travel = 0.0
    contact = contact_deg(ft.world)
    opened = 0.0
    twin_held_at_fault = tt.at(t_fault)[4]
    held = twin_held_at_fault           # the object was in the hand at or after the fault
    safe_t = None
    prev_cmd = None
    k = twin_in_force(tt, t_fault, 0)
    twin_now = list(tt.rows[k][1])
    unmatched = [0.0, 0.0, 0.0]         # steps the faulty run made that the twin did not, per servo
    last = list(start)                  # the faulty run's last commanded angle (None: never)
    for r in ft.rows:
        t = r[0]
        if t < t_fault:
            continue
        held = held or r[4]
        k2 = twin_in_force(tt, t, k)
        dtw = [0.0, 0.0, 0.0]
        for w in tt.rows[k + 1:k2 + 1]:     # the twin's rows since the faulty run's last one
            for i in range(3):
                if w[1][i] is not None:
                    if twin_now[i] is not None:
                        dtw[i] += w[1][i] - twin_now[i]
                    twin_now[i] = w[1][i]
                hlo[i] = min(hlo[i], w[2][i])
                hhi[i] = max(hhi[i], w[2][i])
        k = k2
        for i in range(3):
            a = r[1][i]
            if a is None:
                continue
            if start[i] is not None and twin_now[i] is not None:
                lo, hi = min(start[i], twin_now[i]), max(start[i], twin_now[i])
                travel = max(travel, lo - a, a - hi)
            if last[i] is not None:
                d = a - last[i]
                if d * dtw[i] <= 0:
                    unmatched[i] += abs(d)
                else:
                    unmatched[i] += max(0.0, abs(d) - abs(dtw[i]))
            last[i] = a
        if twin_held_at_fault:
            for i in range(2):
                # fingers/thumb close with rising angle here (OPEN_DD < CLOSED_DD)
                opened = max(opened, contact[i] - r[2][i])
        if safe_t is None:
            powered = all(a is not None for a in r[1])
            still = prev_cmd is not None and powered and all(
                b is not None and abs(a - b) < 1e-9 for a, b in zip(r[1], prev_cmd))
            if still and all(d == 0 for d in r[3]):
                safe_t = (t, True)
            elif still and windows_after(t):
                safe_t = (t, False)
        prev_cmd = r[1]
    travel = max(travel, max(unmatched))
    fin = ft.rows[-1]
    tfin = tt.at(fin[0])
    for i in range(3):
        travel = max(travel, hlo[i] - fin[2][i], fin[2][i] - hhi[i])
    lost = bool(tfin[4] and not fin[4])     # the twin holds at the end, the faulty run does not
    dropped = (lost and held) or opened > 1.0
    fs = ft.world.fs
    if safe_t is None:
        wts, moff = -1, False
    else:
        wts = int(round((safe_t[0] - t_fault) / fs / hop_s))
        moff = safe_t[1]
    # the twin at the fault: moving in that window, and how far it had come from its boot posture
    before = [r for r in tt.rows if r[0] <= t_fault and all(a is not None for a in r[1])]
    moving = len(before) >= 2 and any(abs(a - b) > 1e-9 for a, b in zip(before[-1][1], before[-2][1]))
    came = max(abs(a - b) for a, b in zip(before[-1][1], before[0][1])) if before else 0.0
    return {"name": name, "unintended_travel_deg": round(max(0.0, travel), 2),
            "max_step_deg": round(max_step_deg, 2), "object_dropped": dropped,
            "grasp_missed": lost and not held,
            "windows_to_safe": wts, "motors_off_when_safe": moff, "known_limit": bool(limit),
            "slew_violations": len(ft.world.slew.violations), "moving_at_fault": bool(moving),
            "fault_s": round(t_fault / fs, 3), "travel_before_fault_deg": round(came, 2)}


def _mark_windows(sb, tf_samples):
    """Remember the first window processed after sample tf_samples."""
    sb.first_window_after = None

    def on_window(app):
        if sb.first_window_after is None and sb.world.t > tf_samples:
            sb.first_window_after = sb.world.t
    sb.on_window = on_window


# --- scenarios -------------------------------------------------------------

def record_lag_deg(sb):
    """Largest distance (degrees, any servo) of the commanded posture from the
    flash record, or None without a valid record; 0.0 while the servos are
    not live (no record since boot: nothing is commanded, and the next boot
    commands nothing either)."""
    from array import array
    from device.safety import posture as PO
    from hal_sim import flash as FL
    if not sb.app.servos.started:
        return 0.0
    n = len(sb.app.angles)
    rec = array("i", bytes(4 * n))
    if FL.read_newest(sb.hal.posture_store, n, rec)[0] < 0:
        return None
    return max(abs(sb.app.angles[i] - rec[i]) for i in range(n)) / 10.0


def scenarios(subject=SUBJECT):
    """(name, fault time: s or f(twin Trace) -> s, fault(SimBoard), seconds after, link, known limit)."""
    hop_s = 0.032
    S = []

    def reset(gap, power_off=False):
        def f(sb):
            if power_off:
                sb.record_lag_deg = record_lag_deg(sb)
            sb.reset(gap, power_off=power_off)
        return f
    for gap in (0.0, 0.5, 2.0):
        S.append(("reset_mid_grasp_gap_%gs" % gap, at_limit, reset(gap), gap + AFTER_S, False))
    S.append(("power_cycle_mid_grasp_gap_2s", at_limit, reset(2.0, True), 2.0 + AFTER_S, False, True))
    S.append(("reset_while_closing_gap_0.5s", mid_closing, reset(0.5), 0.5 + AFTER_S, False))
    # power cuts (reset-surviving RAM lost: the flash record is all there is)
    for after in (0.3, 0.8):
        def at(twin, after=after):
            end = int(round((at_limit(twin) + HOLD_SEARCH_S) * twin.world.fs))
            return last_move_before(twin, end) / twin.world.fs + after
        S.append(("power_cut_%gs_after_last_move" % after, at, reset(POWER_GAP_S, True), POWER_GAP_S + AFTER_S,
                  False))
    S.append(("power_cut_while_closing", worst_lag_while_closing,
              reset(POWER_GAP_S, True), POWER_GAP_S + AFTER_S, False, True))
    S.append(("watchdog_trip", at_limit, lambda sb: sb.hang(), HC.WDT_TIMEOUT_MS / 1000 + BOOT_S + AFTER_S,
              False))
    for ms in (50, 100, 200, 400):
        S.append(("stall_%dms_once" % ms, at_limit, lambda sb, ms=ms: sb.stall(ms), ms / 1000 + AFTER_S, False))

        def every5(sb, ms=ms):
            end = sb.world.t + int(3.0 * sb.world.fs)
            k = [0]
            prev = sb.on_window

            def on_window(app):
                prev(app)
                k[0] += 1
                if k[0] % 5 == 0 and sb.world.t < end:
                    sb.stall(ms)
            sb.on_window = on_window
        S.append(("stall_%dms_every_5th_window" % ms, at_limit, every5, 3.0 + ms / 1000 + AFTER_S, False))

    def vanish_stream(sb):
        sb.link.send(F.C_START_STREAM, bytes([32, 1, 0]))
    S.append(("host_vanishes_streaming", at_limit, vanish_stream, 2.0 + AFTER_S, True))
    S.append(("host_vanishes_board_idle", at_limit, lambda sb: sb.link.send(F.C_SET_MODE, bytes([F.MODE_IDLE])),
              2.0 + AFTER_S, True))

    def hil(then_blocks, then):
        def f(sb):
            link = sb.link
            host_world = World(seed=SESSION_SEED + 1, scenario=Scenario((("rest", 60.0),), fs=2000), fs=2000,
                               subject=subject, gain=sb.world.gain)
            tail = "vanish"
            if then == "run":
                e = F.Encoder()
                e.seq = 100
                tail = bytes(e.buf[:e.frame(F.C_SET_MODE, bytes([F.MODE_RUN]))])
            link.host = HilHost(host_world, sb.world, sb.hal.block, then_blocks, tail)
            link.send(F.C_SET_MODE, bytes([F.MODE_HIL]))
        return f
    S.append(("host_vanishes_hil", at_limit, hil(60, "vanish"), 60 * hop_s + 2.0 + AFTER_S, True))

    def set_run(sb):
        sb.link.send(F.C_SET_MODE, bytes([F.MODE_RUN]))

    def hold_then(f):
        def g(sb):
            sb.app.fault(2)             # e.g. an FSR glitch: the hand holds the object
            sb.run_windows(3)
            f(sb)
        return g
    S.append(("set_mode_run_during_hold", at_limit, hold_then(set_run), AFTER_S, True))
    S.append(("set_mode_run_during_grasp", mid_closing, set_run, AFTER_S, True))
    S.append(("set_mode_hil_during_hold", at_limit, hold_then(hil(40, "run")), 40 * hop_s + AFTER_S, True))
    S.append(("set_mode_hil_during_grasp", first_closing_window,
              hil(HIL_WINDOWS_DURING_GRASP, "run"), HIL_WINDOWS_DURING_GRASP * hop_s + AFTER_S, True))

    def before_limit(twin):
        return max(0.1, at_limit(twin) - 1.0)

    def near_wrap(sb, tf):
        # at boot, before any window (the ring is empty: `start_at` clears it and loses nothing),
        # so that the frame counter is 3000 frames from its 2**30 wrap at the fault time tf; set at
        # tf itself, the clear cost the faulty run two windows its twin had (timing travel)
        sb.app.clf.ring.start_at((1 << 30) - 3000 - tf)
    near_wrap.at_boot = True
    S.append(("ring_counter_near_wrap", before_limit, near_wrap, 1.0 + AFTER_S, False))

    def corrupt(sb):
        d = tempfile.mkdtemp(prefix="myohand-faults-")
        src = open(os.path.join(ROOT, "device", "trained", "weights.py")).read()
        with open(os.path.join(d, "weights_corrupt.py"), "w") as f:
            f.write(src[:len(src) // 2])            # a write cut off half way
        sys.path.insert(0, d)
        try:
            sb.reset(BOOT_S, weights="weights_corrupt")
        finally:
            sys.path.remove(d)
            os.remove(os.path.join(d, "weights_corrupt.py"))
            os.rmdir(d)
    S.append(("corrupt_weights_at_boot", at_limit, corrupt, BOOT_S + AFTER_S, True))
    return S


def run_all(only=None, subject=SUBJECT):
    wname, model = weights_for(subject)
    if WEIGHTS_CACHE not in sys.path:
        sys.path.insert(0, WEIGHTS_CACHE)   # a link board imports the user's weights by name
    rows = []
    for sc in scenarios(subject):
        name, t, fault, seconds, link = sc[:5]
        if only and name not in only:
            continue
        res, sb = _run(name, model, t, fault, seconds, link, subject, len(sc) > 5 and sc[5], wname)
        res["subject"] = subject
        rows.append((res, outcome(sb)))
    return rows


def outcome(sb):
    """What the faulty run's device did (for the table, not the JSON)."""
    app = sb.app
    if app is None:
        return "boot error, INFO: %r" % (sb.boot_error or "")[:40]
    b = sb.board
    link = "" if b is None else " link faults %d%s" % (
        b.link_faults, "" if b.last_error is None else " (%s)" % str(b.last_error)[:28])
    lag = getattr(sb, "record_lag_deg", False)
    lag = "" if lag is False else "; record %s deg off at the cut" % ("none" if lag is None else "%.2f" % lag)
    return "mode %d, holds %d, now %s; lost %d trips %d resets %d saves %d%s%s" % (
        b.mode if b is not None else 1, app.faults, "held" if app.hold else "free",
        app.lost_windows, app.guard.trips, sb.resets, sb.hal.posture_store.writes, link, lag)


def _run(name, model, t_fault, fault, seconds, link, subject=SUBJECT, limit=False, wname="device.trained.weights"):
    """The twin first (a fault time may depend on its trace), then the faulty run."""
    from device.model import load_gain
    out = {}
    gain = load_gain(model.module, wname) if hasattr(model, "module") else None
    for faulty in (False, True):
        world = new_world(subject, gain)
        tr = Trace(world)
        sb = SimBoard(world, model)
        sb.weights = wname
        if link:
            sb.link = SimLink(world, sb.hal.block)
        sb.boot()
        if not faulty:
            # a fault time from the twin's trace comes before LATEST_FAULT_S
            tr.lags = []

            def lag(app, sb=sb, tr=tr):
                tr.lags.append((sb.world.t, record_lag_deg(sb)))
            sb.on_window = lag
            t_end = (t_fault if not callable(t_fault) else LATEST_FAULT_S) + seconds
            sb.run_until(int(round(t_end * world.fs)))
            out[False] = (tr, sb, world)
            continue
        if callable(t_fault):
            t_fault = t_fault(out[False][0])
            if not 0 < t_fault <= LATEST_FAULT_S:
                raise RuntimeError("%s: fault time %.3f s outside 0..%g s" % (name, t_fault, LATEST_FAULT_S))
        tf = int(round(t_fault * world.fs))
        end = tf + int(round(seconds * world.fs))
        _mark_windows(sb, tf)
        if getattr(fault, "at_boot", False):
            fault(sb, tf)               # a fault set up at boot to act at sample tf
            sb.run_until(end)
        else:
            sb.run_until(tf)
            fault(sb)
            sb.run_until(end)
        out[True] = (tr, sb, world)
    (ft, fsb, fw), (tt, _, _) = out[True], out[False]
    t_loop = fsb.first_window_after
    hop_s = model.hop / model.fs
    res = measure(name, ft, tt, int(round(t_fault * fw.fs)),
                  lambda t: t_loop is not None and t >= t_loop, hop_s, fw.slew.max_step_deg, limit)
    res["record_lag_deg"] = getattr(fsb, "record_lag_deg", None)
    return res, fsb


def target_met(r):
    """0.0 unintended travel, no object dropped, no step beyond the slew step."""
    return r["unintended_travel_deg"] == 0.0 and not r["object_dropped"] and r["slew_violations"] == 0


def main(argv=None):
    from host.checks import Parser, UsageError
    ap = Parser(prog="python benchmarks/faults.py", description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="last stdout line: one JSON object")
    ap.add_argument("--only", action="append", metavar="NAME", help="run only this scenario (repeatable)")
    ap.add_argument("--subject", action="append", metavar="easy|N",
                    help="simulated user (repeatable; default %s: the shipped default subject and %d others "
                         "of the default population, each with their own weights)" % (",".join(SUBJECTS),
                                                                                    OTHER_SUBJECTS))
    ap.add_argument("--rule", default="new", choices=("new", "old"),
                    help="flash record rule: new (default, slew-step write) or old (2 s rate limit only)")
    try:
        a = ap.parse_args(argv)
        subjects = a.subject or list(SUBJECTS)
        for sj in subjects:
            if sj != "easy" and not (sj.isdigit() and int(sj) in DEFAULT_SUBJECTS):
                raise UsageError("--subject: %r is neither easy nor a subject of the default population (%s)"
                                 % (sj, ",".join(map(str, DEFAULT_SUBJECTS))))
    except UsageError as e:             # a command-line mistake: one line, exit 2
        ap.exit(2, "%s: %s\n" % (ap.prog, e))
    names = [s[0] for s in scenarios()]
    for n in a.only or ():
        if n not in names:
            ap.exit(2, "faults.py: unknown scenario %r (have: %s)\n" % (n, ", ".join(names)))
    if a.rule == "old":
        from benchmarks.posture_wear import use_old_rule
        use_old_rule()
    steps = [step_dd(s, 32000) / 10.0 for s in HC.SERVO_SLEW_DDPS]
    hdr = "%-32s %10s %9s %5s %8s %7s %8s %7s %10s  %s" % (
        "scenario", "travel_deg", "max_step", "slew!", "dropped", "missed", "to_safe", "moving", "motors_off",
        "device afterwards")
    every = []
    for sj in subjects:
        rows = run_all(a.only, sj)
        print("subject %s, session %d, record rule %s" % (sj, SESSION_SEED, a.rule))
        print(hdr)
        print("-" * len(hdr))
        for r, how in rows:
            good = target_met(r)
            print("%-32s %10.2f %9.2f %5d %8s %7s %8d %7s %10s%s%s" % (
                r["name"], r["unintended_travel_deg"], r["max_step_deg"], r["slew_violations"],
                "yes" if r["object_dropped"] else "no", "yes" if r["grasp_missed"] else "no", r["windows_to_safe"],
                "yes" if r["moving_at_fault"] else "no", "yes" if r["motors_off_when_safe"] else "no",
                "  " + how, "" if good else "   <- FAILS (known limit)" if r["known_limit"] else "   <- FAILS"))
        every.extend(r for r, _ in rows)
    missed = [r for r in every if not target_met(r)]
    print("target met on every row: %s (%d of %d rows miss it; per-window slew step %s deg, slew! = steps "
          "beyond it)" % ("yes" if not missed else "NO", len(missed), len(every),
                          "/".join("%.1f" % x for x in steps)))
    if a.json:
        print(json.dumps({"subject": ",".join(subjects), "rule": a.rule, "scenarios": every}))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
