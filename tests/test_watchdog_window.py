"""The watchdog is fed only after a window that completed without an
exception (device/app.py `App.step`): a driver or classifier that raises
every window starves the hardware watchdog, the software deadline counts
those windows as missed (it trips: motors off), and the simulated board's
watchdog then resets it into its saved posture."""

import pytest

from device import hand_config as hc
from device.app import App, FAULT_EXCEPTION
from handfakes import FakeHAL, ScriptedClassifier

REST, OPEN, GRASP, CW, CCW = range(5)


class WDT:
    def __init__(self):
        self.feeds = 0

    def feed(self):
        self.feeds += 1


class Boom(Exception):
    pass


def run_windows(app, n):
    end = app.windows + n
    while app.windows < end:
        app.step()


def run_hops(app, hal, n):
    """Loop for n hops of sampling time (a raising classifier makes every
    step a failed window, so windows are not a measure of time)."""
    end = hal.t_us + n * 32000
    while hal.t_us < end:
        app.step()


@pytest.mark.parametrize("part", ["servo", "fsr", "classifier"])
def test_a_window_path_that_raises_for_200_hops_gets_no_feed_and_trips_the_deadline(part):
    hal = FakeHAL(tick_guard=True)             # sampling ticks the deadline, as a board's IRQ does
    clf = ScriptedClassifier(bytes([REST] * 5 + [GRASP] * 400))
    app = App(hal, classifier=clf)
    app.guard.wdt = w = WDT()
    app.start()
    run_windows(app, 10)
    fed = w.feeds
    assert fed == 10 and app.guard.trips == 0

    def boom(*a):
        raise Boom(part)
    if part == "servo":
        hal.servo_pulse_us = boom
    elif part == "fsr":
        hal.fsr_read = boom
    else:
        clf.step = boom
    run_hops(app, hal, 200)
    assert w.feeds == fed                       # 200 hops of failed windows, not one feed
    assert app.hold and app.hold_reason == FAULT_EXCEPTION and isinstance(app.last_error, Boom)
    assert app.guard.trips >= 1                 # the failed windows counted as missed: deadline
    assert list(hal.duty) == [0, 0, 0]


def test_the_simulated_watchdog_resets_a_board_whose_servo_driver_keeps_raising():
    from hal_sim.faults import BOOT_S, SimBoard
    from hal_sim.session import load_weights
    from hal_sim.world import World
    world = World(seed=3)
    world.set_gesture("rest")
    sb = SimBoard(world, load_weights())
    from device.safety import posture as PO
    # a record from an earlier session: the App boots live (with none the servos stay
    # limp until the user's first movement and the servo driver is never called)
    PO.PostureKeeper(3, hc, 32000, sb.hal.posture_store).begin(hc.SAFE_POSTURE_DD)
    sb.boot()
    sb.run_windows(40)
    assert sb.app.servos.started
    hal = sb.hal
    real = hal.servo_pulse_us
    before = list(sb.app.angles)

    def boom(i, p):
        raise Boom("servo")
    hal.servo_pulse_us = boom
    wdt = sb.app.guard.wdt
    t0 = world.t_us
    limit_us = (hc.WDT_TIMEOUT_MS + 1000) * 1000
    while not wdt.expired() and world.t_us - t0 < limit_us:
        sb.step()
    assert wdt.expired(), "the watchdog was fed %d times while every window failed" % wdt.feeds
    assert sb.app.hold and sb.app.guard.trips >= 1
    hal.servo_pulse_us = real                   # the reset clears the driver fault
    sb.reset(BOOT_S)
    assert sb.resets == 1 and list(sb.app.angles) == before and sb.app.posture.source == "fast"
