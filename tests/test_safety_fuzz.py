"""The stateful safety fuzzer (hal_sim.fuzz): its invariant checks can fail,
and a derandomized short search over the real App, board loop, posture store
and link finds no violation.

The short search is parametrised by invariant; a violation fails the suite
with its shrunk sequence (the evidence cannot be skipped).
"""

import pytest

from device.link import frames as F
from device import hand_config as HC
from hal_sim import fuzz
SHORT_RULES = 30            # rules per sequence
SHORT_SEQUENCES = 10        # sequences per invariant: 300 rules each


# --- the monitor flags each invariant (synthetic event streams) -------------------

@pytest.fixture
def rig():
    """Servos live from a settled record at SAFE_POSTURE_DD (a boot without
    a record leaves them limp, and a limp servo's first pulse is not a step:
    test_monitor_lets_a_servo_left_limp_at_boot_go_live_only_at_a_movement)."""
    return fuzz.Rig(record=HC.SAFE_POSTURE_DD)


def _pulse_us(i, dd):
    p0, p180 = HC.SERVO_PULSE_0_US[i], HC.SERVO_PULSE_180_US[i]
    return p0 + (p180 - p0) * dd // 1800


def _found(rig):
    return [v.invariant for v in rig.monitor.found]


def _step(rig, events, hold_before=False, hold_after=False):
    rig.monitor.step(rig.hal, events, hold_before, hold_after, True, False)
    for e in events:
        if e[0] == "pulse" and e[2] > 0:
            rig.hal.angle[e[1]] = rig.hal.angle_dd(e[1], e[2])


def test_a_clean_session_has_no_violation(rig):
    rig.windows(1)                      # the user rests at the entry (device.hand.motion, Entry)
    rig.set_output(2, 16384)            # grasp until the force limit
    rig.windows(40)
    rig.set_output(rig.monitor.rest, 16384)
    rig.windows(20)
    rig.reset()
    rig.windows(5)
    assert rig.hal.force(0) >= HC.FORCE_CONTACT_MN and rig.monitor.found == []


def test_monitor_flags_a_jump(rig):
    _step(rig, [("window", 2, 16384, True), ("pulse", 1, _pulse_us(1, 900))])
    assert _found(rig) == ["slew_step"]


def test_monitor_flags_a_hold_left_on_low_confidence_rest(rig):
    _step(rig, [("window", 2, 16384, True)], hold_after=True)
    for _ in range(HC.HOLD_EXIT_REST_WINDOWS - 1):
        _step(rig, [("window", 0, 16384, True)], True, True)
    _step(rig, [("window", 0, rig.monitor.floor - 1, True)], True, False)
    assert _found(rig) == ["hold_exit_by_rest_rule"]


def test_monitor_accepts_the_rest_rule(rig):
    _step(rig, [("window", 2, 16384, True)], hold_after=True)
    for _ in range(HC.HOLD_EXIT_REST_WINDOWS - 1):
        _step(rig, [("window", 0, 16384, True)], True, True)
    _step(rig, [("window", 0, rig.monitor.floor, True)], True, False)
    assert _found(rig) == []


def test_monitor_flags_motion_on_hold_and_without_the_classifier(rig):
    a = int(rig.monitor.last[1])
    _step(rig, [("window", 2, 16384, True), ("pulse", 1, _pulse_us(1, a + 40))], True, True)
    assert _found(rig) == ["still_on_hold"]
    rig.monitor.found.clear()
    _step(rig, [("pulse", 1, _pulse_us(1, a + 80))])            # no board window in the step
    assert _found(rig) == ["motion_by_board_classifier"]
    rig.monitor.found.clear()
    _step(rig, [("window", 0, 16384, True)] * 30 + [("pulse", 1, _pulse_us(1, a + 120))])
    assert _found(rig) == ["motion_by_board_classifier"]       # closing with only rest asked for


def test_monitor_lets_a_grip_above_the_limit_ease_to_below_it(rig):
    """The relief backs a grip above the limit off to below it: judged at the
    force before the pulse (the long run's false report: 1448 dd at 6378 mN
    -> 1436 dd at 4904 mN, "recent classes [2]")."""
    a = fuzz.CONTACT_DD[0] + 448
    rig.hal.angle[0] = a
    rig.monitor.last[0] = a
    assert rig.hal.force(0) > HC.GRIP_FORCE_LIMIT_MN > rig.hal.force(0, [a - 12] + rig.hal.angle[1:])
    for b in (a - 12, a - 24):
        rig.hal.angle[0] = b            # as FuzzHAL: the pulse is where the servo is, before the check
        rig.monitor.step(rig.hal, [("window", 2, 16384, True), ("pulse", 0, _pulse_us(0, b))],
                         False, False, True, False)
        assert _found(rig) == ([] if b == a - 12 else ["motion_by_board_classifier"])   # then: not asked for


def test_monitor_flags_closing_at_the_force_limit(rig):
    a = fuzz.CONTACT_DD[0] + 460        # about 6 N on the thumb region
    rig.hal.angle[0] = a
    rig.monitor.last[0] = a
    assert rig.hal.force(0) >= HC.GRIP_FORCE_LIMIT_MN
    _step(rig, [("window", 2, 16384, True), ("pulse", 0, _pulse_us(0, a + 40))])
    assert _found(rig) == ["grip_force_limit"]


def test_monitor_lets_a_servo_left_limp_at_boot_go_live_only_at_a_movement(rig):
    rig.windows(1)                      # the user rests at the entry
    rig.set_output(2, 16384)
    rig.windows(40)
    rig.monitor.boot(rig.hal)                           # a boot that leaves the servos limp
    _step(rig, [("window", 0, 16384, True)] * 3)        # power-up over: rest, no pulses
    safe = HC.SAFE_POSTURE_DD
    _step(rig, [("window", 0, 16384, True), ("pulse", 2, _pulse_us(2, safe[2] + 300))])
    assert _found(rig) == ["motion_by_board_classifier"]     # live without a movement of the user
    rig.monitor.found.clear()
    _step(rig, [("window", 2, 16384, True), ("pulse", 1, _pulse_us(1, safe[1]))])
    assert _found(rig) == ["no_opening_at_power_up"]         # live by opening a hand holding the object
    rig.monitor.found.clear()
    _step(rig, [("window", 1, 16384, True), ("pulse", 0, _pulse_us(0, safe[0]))])
    assert _found(rig) == []                                 # the user opened: no jump counted


def test_monitor_flags_a_feed_after_a_failed_window(rig):
    _step(rig, [("window", 2, 16384, True), ("raise", "servo"), ("feed",)])
    assert _found(rig) == ["no_feed_after_failed_window"]


def test_monitor_flags_an_opening_at_power_up(rig):
    rig.windows(1)                      # the user rests at the entry
    rig.set_output(2, 16384)
    rig.windows(40)
    assert rig.hal.force(1) >= HC.FORCE_CONTACT_MN
    rig.monitor.boot(rig.hal)
    _step(rig, [("pulse", 1, _pulse_us(1, int(rig.monitor.last[1]) - 300))])
    assert "no_opening_at_power_up" in _found(rig)


# --- the short search ----------------------------------------------------------------

@pytest.mark.parametrize("invariant", fuzz.INVARIANTS)
def test_short_safety_fuzz_finds_no_violation(invariant):
    """A derandomized hypothesis search (settings(derandomize=True,
    deadline=None)) of SHORT_SEQUENCES x SHORT_RULES rules asserting
    `invariant`; benchmarks/safety_fuzz.py is the long run."""
    rules, sequences, seq, v = fuzz.search(invariant, SHORT_SEQUENCES * SHORT_RULES, None, SHORT_RULES)
    if v is None:
        assert rules >= SHORT_SEQUENCES * SHORT_RULES // 2 and sequences >= SHORT_SEQUENCES // 2
        return
    _, small, w = fuzz.minimize(seq, invariant, budget=60)
    pytest.fail("%s; minimal sequence %r" % (w or v, small))


# --- each invariant can fail: a mechanism broken by monkeypatching is reported --------

def _stale_record_commanded(mp):
    """A record that may be behind the servos is commanded at power-up."""
    from device.safety import posture as PO
    mp.setattr(PO.PostureKeeper, "trusted", lambda self: True)


def _full_flash_record_trusted(mp):
    """The power-up's test write is ignored: a full flash's record (behind
    the servos) is commanded."""
    from device.safety import posture as PO
    mp.setattr(PO.PostureKeeper, "trusted",
               lambda self: self.status == PO.R_FAST or (self.status == PO.R_STORE and not self.stale))


def _limp_boot_commands_a_posture(mp):
    """A boot without a usable record commands its wake posture (the stale
    record's, else SAFE_POSTURE_DD) at once instead of staying limp."""
    from device.hand import motion as MO
    orig = MO.Motion.start

    def start(self, posture, wake=None):
        return orig(self, posture if posture is not None else
                    (wake if wake is not None else self.cfg.SAFE_POSTURE_DD))
    mp.setattr(MO.Motion, "start", start)


def _low_confidence_is_rest(mp):
    """The hold-exit rule counts a low-confidence window as rest."""
    from device.hand import motion as MO
    orig = MO.Motion.window

    def window(self, action, raw, conf, ok, speed_q8):
        if self.hold and conf < self.conf:
            raw, conf = self.rest, self.conf
        return orig(self, action, raw, conf, ok, speed_q8)
    mp.setattr(MO.Motion, "window", window)


def _hold_keeps_moving(mp):
    """A window on hold moves the hand as out of hold (the hold stays set)."""
    from device.hand import motion as MO
    orig = MO.Motion.window

    def window(self, *a):
        if not self.hold:
            return orig(self, *a)
        self.hold = False
        try:
            orig(self, *a)
        finally:
            self.hold = True
        return False
    mp.setattr(MO.Motion, "window", window)


def _hil_drives_servos(mp):
    """HIL drives the physical servos although hand_config does not allow it
    (and, as on the landed main, a host's session needs no rest at its entry)."""
    from device.app import App
    from device.link import hil
    from device.link.hal_stream import StreamHAL
    mp.setattr(hil, "drives_outputs", lambda board: True)
    start = App.start

    def start_unarmed(self, *a, **k):
        start(self, *a, **k)
        if isinstance(self.hal, StreamHAL):
            self.motion.run = 0
    mp.setattr(App, "start", start_unarmed)


def _no_grip_force_limit(mp):
    """`Hand` closes past the grip-force limit."""
    from device.hand import control as CO
    orig = CO.Hand.__init__

    def init(self, *a, **k):
        orig(self, *a, **k)
        self.limit_mn = self.slow_mn = 1 << 20
        self._fast = None
    mp.setattr(CO.Hand, "__init__", init)


def _slew_ceiling_4x(mp):
    """`Servos` and `Hand` step 4 slew steps per window."""
    from device.hand import control as CO
    from device.hand import servo as SV
    s_init, h_init = SV.Servos.__init__, CO.Hand.__init__

    def servos(self, *a, **k):
        s_init(self, *a, **k)
        for i in range(self.n):
            self.step_max[i] *= 4
        self._fast = None

    def hand(self, *a, **k):
        h_init(self, *a, **k)
        self.close_step *= 4
        self.open_step *= 4
        self.wrist_step *= 4
        for i in range(len(self.slew_step)):
            self.slew_step[i] *= 4
        self._fast = None
    mp.setattr(SV.Servos, "__init__", servos)
    mp.setattr(CO.Hand, "__init__", hand)


def _feed_after_failed_window(mp):
    """`App.step` feeds the watchdog after every step, failed windows included."""
    from device import app as AP
    orig = AP.App.step

    def step(self):
        try:
            return orig(self)
        finally:
            self.guard.fed()
    mp.setattr(AP.App, "step", step)


def _undelivered_step_kept(mp):
    """A servo write that raises keeps the window's slew step commanded (it is
    delivered when the driver recovers, on hold)."""
    from device.hand import motion as MO
    from device.hand import servo as SV
    up, orig = SV.Servos.update, MO.Motion.window

    def update(self):
        up(self)
        self.after = list(self.pos)

    def window(self, *a):
        try:
            return orig(self, *a)
        except Exception:
            s = self.servos
            for i in range(s.n):
                s.pos[i] = s.after[i]
            s.refresh()
            raise
    mp.setattr(SV.Servos, "update", update)
    mp.setattr(MO.Motion, "window", window)


def _no_write_ahead(mp):
    """No record before the first pulse off a settled record: the moving
    record follows the pulse that takes a servo more than a slew step away."""
    from device.safety import posture as PO
    mp.setattr(PO.PostureKeeper, "ahead", lambda self, prev, pos: None)


BREAKS = {f.__name__[1:]: f for f in (
    _stale_record_commanded, _full_flash_record_trusted, _limp_boot_commands_a_posture, _low_confidence_is_rest,
    _hold_keeps_moving, _hil_drives_servos, _no_grip_force_limit, _slew_ceiling_4x, _feed_after_failed_window,
    _undelivered_step_kept, _no_write_ahead)}

# (invariant, minimal sequence, the break it fails on): the hazards issue 22 found on
# the landed main (and the fuzzer finds). Replayed on a fresh rig each keeps its
# invariant; with its mechanism broken (BREAKS) the fuzzer reports it. A fresh rig
# boots limp: a sequence that needs live servos starts with a movement of the user.
KNOWN_HAZARDS = [
    ("hold_exit_by_rest_rule", [["stall", 400, 2], ["classifier", 3, 6000, 20]],     # low confidence = rest
     "low_confidence_is_rest"),
    ("hold_exit_by_rest_rule", [["hil", "rest", 23, 2000, False, 5], ["rest", 4, 16384],
                                ["classifier", 4, 0, 10]], "low_confidence_is_rest"),   # a HIL run's rest
    ("motion_by_board_classifier", [["classifier", 3, 16384, 40], ["hil", "grasp", 34, 2000, False, 1]],
     "hil_drives_servos"),                                                          # HIL drives the servos
    ("grip_force_limit", [["classifier", 2, 12000, 48], ["hil", "grasp", 38, 0, True, 1]], "hil_drives_servos"),
    ("no_feed_after_failed_window", [["driver_fault", "fsr", 5, 1]], "feed_after_failed_window"),
    ("no_feed_after_failed_window", [["classifier", 2, 16384, 10], ["driver_fault", "servo", 5, 1]],
     "feed_after_failed_window"),
    ("slew_step", [["classifier", 2, 16384, 12], ["cut_next_store_write", 5], ["classifier", 2, 16384, 12],
                   ["power_cut", 3]], "stale_record_commanded"),                    # a torn record
    ("no_opening_at_power_up", [["classifier", 2, 16384, 30], ["corrupt_store", "erased", 1], ["power_cut", 3]],
     "stale_record_commanded"),                                                     # the newest slot erased
    ("no_opening_at_power_up", [["classifier", 2, 16384, 30], ["corrupt_store", "bitflip", 37],
                                ["power_cut", 3]], "stale_record_commanded"),
    ("no_opening_at_power_up", [["classifier", 2, 16384, 12], ["rest", 30, 16384], ["flash_full", True],
                                ["classifier", 2, 16384, 30], ["power_cut", 3]],
     "full_flash_record_trusted"),                                                  # a full flash, unseen
    # found by the 200k run: a servo write raised after the window's step, which the
    # first pulse after the driver recovered then made, on hold
    ("still_on_hold", [["classifier", 4, 12000, 11], ["driver_fault", "servo", 34, 18],
                       ["command", 32, "a0a54a3e79014ba453ed", 20]], "undelivered_step_kept"),
    # found by the 200k runs: a power cut after the pulse that took the hand more than a slew
    # step from its settled record, before the moving record was written (here torn at byte 2,
    # which leaves the old slot as it was): the power-up commanded the settled record, two
    # steps back, into the object (1312 -> 1440 dd, 5.3 N; the wrist 813 -> 900 dd)
    ("slew_step", [["classifier", 2, 6000, 20], ["set_mode", 2, False, 17], ["cut_next_store_write", 2],
                   ["classifier", 1, 16384, 17]], "no_write_ahead"),
    ("grip_force_limit", [["classifier", 2, 6000, 20], ["set_mode", 2, False, 17], ["cut_next_store_write", 2],
                          ["classifier", 1, 16384, 17]], "no_write_ahead"),
    ("slew_step", [["classifier", 1, 6000, 15], ["garbage", "4d0a113be98b2c6fd758bc0a0f9ee68a6ed62b", 7],
                   ["cut_next_store_write", 6], ["classifier", 4, 8192, 13]], "no_write_ahead"),
]
# sequences that only show a break is reported (no hazard of the landed main)
BROKEN_MECHANISMS = [
    ("slew_step", [["classifier", 2, 16384, 12]], "slew_ceiling_4x"),
    ("still_on_hold", [["classifier", 2, 16384, 5], ["stall", 400, 2], ["classifier", 2, 16384, 10]],
     "hold_keeps_moving"),
    ("grip_force_limit", [["classifier", 2, 16384, 60]], "no_grip_force_limit"),
    ("no_opening_at_power_up", [["classifier", 2, 16384, 30], ["corrupt_store", "erased", 0],
                                ["corrupt_store", "erased", 1], ["power_cut", 3]],
     "limp_boot_commands_a_posture"),                                               # no record: limp
]
_ALL = KNOWN_HAZARDS + BROKEN_MECHANISMS
_IDS = ["%s-%d" % (h[0], i) for i, h in enumerate(_ALL)]


@pytest.mark.parametrize("invariant,sequence,broken", _ALL, ids=_IDS)
def test_known_hazard_sequence_keeps_its_invariant(invariant, sequence, broken):
    v = fuzz.replay(sequence, (invariant,))
    assert v is None, v


@pytest.mark.parametrize("invariant,sequence,broken", _ALL, ids=_IDS)
def test_the_fuzzer_reports_the_sequence_with_its_mechanism_broken(invariant, sequence, broken, monkeypatch):
    BREAKS[broken](monkeypatch)
    v = fuzz.replay(sequence, (invariant,))
    assert v is not None and v.invariant == invariant, v


def test_every_invariant_has_a_break_the_fuzzer_reports():
    assert {h[0] for h in _ALL} == set(fuzz.INVARIANTS)


@pytest.mark.parametrize("invariant,broken", [
    ("slew_step", "stale_record_commanded"), ("hold_exit_by_rest_rule", "low_confidence_is_rest"),
    ("still_on_hold", "hold_keeps_moving"), ("motion_by_board_classifier", "hil_drives_servos"),
    ("no_feed_after_failed_window", "feed_after_failed_window")])
# (no_grip_force_limit: since the entry rule a grasp to the limit takes more rules than
# the short search's budget; its replay above and the long run cover it)
def test_the_short_search_finds_a_broken_mechanism(invariant, broken, monkeypatch):
    """The search itself (not a given sequence) finds the break, in the short
    search's budget."""
    BREAKS[broken](monkeypatch)
    rules, _, seq, v = fuzz.search(invariant, SHORT_SEQUENCES * SHORT_RULES, None, SHORT_RULES)
    assert v is not None and v.invariant == invariant and seq, (rules, v)


# --- the fuzzer's own model -------------------------------------------------------------

def test_after_a_hang_the_watchdog_reset_board_runs_windows_again():
    """A reboot starts the watchdog afresh: the board runs (with the stale
    start of before it reset at every boot, before its first window)."""
    rig = fuzz.new_rig()
    rig.set_output(2, 16384)
    rig.windows(10)
    boots = rig.boots
    rig.hang()
    rig.windows(10)
    assert rig.boots == boots + 1 and len(rig.monitor.windows) >= 10


_MIXED = [["classifier", 2, 16384, 20], ["signal", "saturated", 4], ["stall", 1000, 3], ["hang"],
          ["signal", "clean", 5], ["classifier", 1, 12000, 30], ["rest", 20, 16384], ["power_cut", 3],
          ["classifier", 2, 16384, 20], ["hil", "grasp", 10, 2000, True, 3], ["driver_fault", "servo", 3, 5]]


def test_the_bulk_sample_path_leaves_the_ring_as_push_frame_does():
    """FuzzHAL's default "dma" path gives the same ring, windows, pulses and
    feeds as a push_frame per sample."""
    def trace(push):
        r = fuzz.new_rig(push)
        out = []
        for step in _MIXED:
            fuzz.ACTIONS[step[0]](r, *step[1:])
            g = r.clf.ring
            out.append((list(g.buf), g.written, g.slot(), g.overruns, list(r.monitor.windows), r.boots,
                        r.hal.wdt.feeds, list(r.hal.angle)))
        return out
    assert trace("dma") == trace("frame")


def test_the_run_reaches_its_steps_and_sums_its_seeds():
    r = fuzz.run(steps=70, jobs=1)
    assert r["steps"] >= 70 and r["seeds"] == [None] and r["violations"] == []
    r = fuzz.run(steps=70, seed=4, jobs=2)
    assert r["steps"] >= 70 and r["seeds"] == [4, 5] and r["sequences"] >= 14 and r["violations"] == []


def test_the_fuzzer_sends_every_link_command():
    """The rules cover every command of device.link.frames."""
    import inspect
    src = inspect.getsource(fuzz)
    for name in ("C_GET_INFO", "C_START_STREAM", "C_STOP_STREAM", "C_SET_MODE", "C_SIM_GESTURE",
                 "C_LOAD_WEIGHTS", "C_KEEPALIVE", "C_EMG_IN", "C_FSR_IN"):
        assert hasattr(F, name) and ("F." + name) in src, name


@pytest.mark.parametrize("argv,text", [(["--steps", "0"], "--steps"), (["--seed", "x"], "--seed"),
                                       (["--jobs", "0"], "--jobs")])
def test_safety_fuzz_command_line_mistakes_are_one_line_and_exit_2(argv, text, capsys):
    import importlib.util
    from mpy import ROOT
    spec = importlib.util.spec_from_file_location("bench_safety_fuzz", ROOT / "benchmarks" / "safety_fuzz.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with pytest.raises(SystemExit) as e:
        mod.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and text in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
