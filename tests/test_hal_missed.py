"""Every board HAL counts the samples it could not take (`missed`), so
App._losses sees them: the Pico's hard timer IRQ held off (interrupts
disabled by a flash write), the ESP32's soft timer, CircuitPython's polled
bursts held up for more than GAP_HOPS hops. Under the real MicroPython with the
stand-in modules (tests/standins: simulated IRQ clock `machine.delay_us`,
stand-in `supervisor.ticks_ms`)."""

import pytest

from mpy import ROOT, run_micropython

STANDINS = ROOT / "tests" / "standins"


def mp(code):
    return run_micropython(code, extra_path=[STANDINS])


PICO_LATE = r"""
import machine, micropython
machine.configure("rp2")
from boards.pico.hal import PicoHAL
from device.ringbuf import RingBuffer
hal = PicoHAL()
ring = RingBuffer(3, 128, 64, 0, 4095)
hal.start_emg(ring)
t = machine.timers[0]
t.fire(10)
print("ONTIME", hal.missed, ring.written)
machine.delay_us(20000)                     # interrupts off for 20 ms: 40 samples at 2 kHz
micropython.heap_lock()
try:
    t.fire(1)
finally:
    micropython.heap_unlock()
t.fire(10)
print("LATE", hal.missed, ring.written, hal.late_max_us)
"""


@pytest.mark.mcu
def test_pico_counts_the_samples_a_late_timer_irq_could_not_take():
    out = mp(PICO_LATE)
    assert "ONTIME 0 10" in out
    missed, written, late_max = (int(x) for x in out.split("LATE ")[1].split()[:3])
    assert missed == 40 and written == 21 and late_max == 0


PICO_APP = r"""
import machine
machine.configure("rp2")
from handfakes import ScriptedClassifier, FakeModel
from boards.pico.hal import PicoHAL
from device.app import App, FAULT_OVERRUN
class M(FakeModel):
    fs = 2000
hal = PicoHAL()
app = App(hal, classifier=ScriptedClassifier(bytes([0] * 400), model=M()))
app.start()
while app.windows < 20:
    app.step()
print("CLEAN", app.lost_windows, app.hold)
for k in range(6):                         # a flash write every window: 40 ms without IRQs each
    machine.delay_us(40000)
    w = app.windows
    while app.windows == w:
        app.step()
print("LATE", hal.missed, app.lost_windows, app.hold, app.hold_reason == FAULT_OVERRUN)
"""


@pytest.mark.mcu(targets=("unix-x64",))
def test_pico_late_irqs_reach_the_app_as_lost_windows_and_hold_it():
    out = mp(PICO_APP)
    assert "CLEAN 0 False" in out
    missed, lost, hold, overrun = out.split("LATE ")[1].split()[:4]
    assert int(missed) == 6 * 80 and int(lost) >= 6 and hold == "True" and overrun == "True"


CP_GAP = r"""
import supervisor
from boards.circuitpython.hal import CircuitPythonHAL
from device.ringbuf import RingBuffer
now = [1000]
supervisor.ticks_ms = lambda: now[0]
hal = CircuitPythonHAL(fs=1000)
ring = RingBuffer(3, 128, 64, 0, 4095)
hal.start_emg(ring)
hal.poll()
ring.next_window()
now[0] += 200                               # 200 ms of window and link work: within GAP_HOPS (256 ms)
hal.poll()
ring.next_window()
print("NORMAL", hal.missed)
now[0] += 256 + 100                         # held up 100 ms beyond GAP_HOPS hops (GC, nvm write, link)
hal.poll()
print("STALL", hal.missed)
"""


@pytest.mark.mcu(targets=("unix-x64",))
def test_circuitpython_counts_the_samples_of_a_gap_longer_than_gap_hops():
    out = mp(CP_GAP)
    assert "NORMAL 0" in out
    assert "STALL 100" in out
