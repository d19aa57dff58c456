"""The 2**30 counter wrap on a real 32-bit MicroPython (mcu-emu: an emulated
Cortex-M0, 31-bit small ints): the ring's `written` / window end, the bulk
`commit` path and the whole App loop run across the wrap with the heap
locked (a long int there is a MemoryError, as in a board's hard IRQ).
Runs on every `mcu` target (x86-64 and i386 unix, both emulated boards, .py
and .mpy)."""

import pytest

from mpy import ROOT, run_micropython

SCRIPT = r'''
import micropython
from array import array
from device.ringbuf import RingBuffer
from handfakes import FakeHAL, RamStore, ScriptedClassifier
from device.app import App

START = (1 << 30) - 700          # counters start just below their wrap at 2**30

def ring_push():
    r = RingBuffer(3, 128, 64, 0, 4095)
    r.start_at(START)
    f = array("H", [2048, 2000, 2100])
    got = 0
    micropython.heap_lock()
    try:
        for i in range(3000):
            f[0] = i & 4095
            r.push_frame(f)
            if r.next_window() >= 0:
                got += 1 if r.intact() else 0
    finally:
        micropython.heap_unlock()
    return got, r.written, r.overruns

def ring_commit():
    r = RingBuffer(3, 128, 64, 0, 4095)
    r.start_at(START)
    got = 0
    micropython.heap_lock()
    try:
        for i in range(100):
            r.commit(32)
            while r.next_window() >= 0:
                got += 1
    finally:
        micropython.heap_unlock()
    return got, r.written, r.take_lost()

def app_loop():
    hal = FakeHAL(posture_fast=RamStore(15))    # reset-surviving RAM, written whenever the posture changes
    app = App(hal, classifier=ScriptedClassifier(bytes([0] * 5 + [2] * 40 + [0] * 20 + [3] * 30)))
    app.start(app.cfg.SAFE_POSTURE_DD)  # live from the start (a limp boot: tests/test_motion.py)
    app.clf.ring.start_at(START)
    n = app.windows
    micropython.heap_lock()
    try:
        while app.windows < n + 60:
            app.step()
    finally:
        micropython.heap_unlock()
    return (app.windows - n, app.hold, app.faults, app.lost_windows, app.clf.ring.written,
            hal.posture_fast.writes > 10, app.guard.feeds >= 60)

print("PUSH", *ring_push())
print("COMMIT", *ring_commit())
print("APP", *app_loop())
'''



@pytest.mark.mcu
def test_counters_wrap_at_2_30_on_a_32_bit_port_under_heap_lock():
    out = run_micropython(SCRIPT, extra_path=[ROOT / "tests" / "standins"])
    out = dict((ln.split(" ", 1)[0], ln.split()[1:]) for ln in out.splitlines() if " " in ln)
    # 3000 frames from 2**30 - 700: 45 intact windows, written wrapped to 2300, nothing lost
    assert out["PUSH"] == ["45", "2300", "0"]
    assert out["COMMIT"] == ["49", "2500", "0"]
    windows, hold, faults, lost, written, fast, fed = out["APP"]
    assert (windows, hold, faults, lost, fast, fed) == ("60", "False", "0", "0", "True", "True")
    assert int(written) < 700 * 8          # the App's ring wrapped past 2**30 too
