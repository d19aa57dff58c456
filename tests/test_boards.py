"""Board HALs under the real MicroPython against stand-in machine / analogio /
pwmio modules (tests/standins) that check pins, frequencies and duty ranges."""

from pathlib import Path

import pytest

from mpy import ROOT, run_micropython

STANDINS = ROOT / "tests" / "standins"
BOARDS = ("pico", "esp32", "circuitpython")


# device.app (the largest compile) first, on a clean heap, as board_main.build orders
# the boot: from .py on the 143 KB boards a HAL compiled first leaves no block for it
APP_FIRST = "import gc\nfrom device.app import App\ngc.collect()\n"


def mp(code):
    return run_micropython(APP_FIRST + code, extra_path=[STANDINS])


# A loop under heap_lock: IRQ / scheduled sampling (stand-in Timer.fire locks too),
# classify (scripted), smooth, control, servo refresh, FSR reads, motor PWM.
LOOP = r"""
from handfakes import ScriptedClassifier, FakeModel, run_locked
from device.app import App
class M(FakeModel):
    fs = FS
hal = HALCLASS()
clf = ScriptedClassifier(bytes([0] * 4 + [2] * 40 + [0] * 6 + [3] * 40 + [1] * 30), model=M())
app = App(hal, classifier=clf)
app.start()
run_locked(app, 2)
run_locked(app, WINDOWS)
print("RESULT", app.windows, app.hold, app.faults, list(app.angles), list(app.forces), app.last_error)
"""


def result(out):
    line = [x for x in out.splitlines() if x.startswith("RESULT")][-1]
    return line.split(" ", 1)[1]


PICO = r"""
import machine
machine.configure("rp2")
FSRV = (0, 2600, 3900)
machine.mcp_source = lambda ch: FSRV[ch] if ch < 3 else 4095
from boards.pico.hal import PicoHAL
HALCLASS = PicoHAL
FS = 2000
"""


@pytest.mark.mcu
def test_pico_hal_runs_the_loop_with_hard_irq():
    code = PICO + LOOP.replace("WINDOWS", "120") + r"""
t = machine.timers[0]
print("TIMER", t.id, t.f, t.hard, t.running, t.fired)
for g in sorted(machine.pwms):
    p = machine.pwms[g]
    print("PWM", g, p.f, p.dmin, p.dmax, (g >> 1) & 7)
print("ADC", sorted(machine.adcs))
print("SPI", machine.spis[0].id, machine.spis[0].transfers)
app.stop()
print("STOPPED", t.running)
"""
    out = mp(code)
    r = result(out)
    assert r.startswith("120 False 0"), out
    timer = [x.split() for x in out.splitlines() if x.startswith("TIMER")][0]
    assert timer[1:5] == ["-1", "2000", "True", "True"]
    assert int(timer[5]) >= 120 * 64                    # one frame per IRQ, hop 64
    pwm = {int(x.split()[1]): list(map(int, x.split()[2:])) for x in out.splitlines() if x.startswith("PWM")}
    assert sorted(pwm) == [0, 1, 2, 6, 7, 8]
    servo_slices = {pwm[g][3] for g in (0, 1, 2)}
    motor_slices = {pwm[g][3] for g in (6, 7, 8)}
    assert not servo_slices & motor_slices
    for g in (0, 1, 2):
        f, dmin, dmax, _ = pwm[g]
        assert f == 50
        # duty of 500..2500 us in a 20 ms frame (duty 0 only before start)
        assert 500 * 65535 // 20000 <= dmax <= 2500 * 65535 // 20000
    for g in (6, 7, 8):
        f, dmin, dmax, _ = pwm[g]
        assert f == 20000 and dmin == 0 and dmax <= 2500 * 65535 // 3300
    assert pwm[6][2] == 0                               # region 0 reads 0 counts: never vibrates
    assert pwm[8][2] > 0                                # region 2 is pressed
    assert "ADC [26, 27, 28]" in out
    assert "SPI 0 " in out and int(out.split("SPI 0 ")[1].split()[0]) >= 3 * 120
    assert "STOPPED False" in out


@pytest.mark.mcu
def test_pico_irq_values_always_in_ring_range():
    # full-scale and zero ADC readings: read_u16() >> 4 stays inside 0..4095
    code = PICO + r"""
machine.adc_source = lambda g, n: 65535 if n % 2 else 0
from device.ringbuf import RingBuffer
hal = HALCLASS()
ring = RingBuffer(3, 128, 64, 0, 4095)
hal.start_emg(ring)
machine.timers[0].fire(300)
print("OK", ring.written, ring.overruns, max(ring.buf), min(ring.buf))
"""
    out = mp(code)
    assert "OK 300 0 4095 0" in out


@pytest.mark.mcu
def test_pico_pin_map_rejects_shared_slice_and_bad_adc():
    out = mp(r"""
import machine
machine.configure("rp2")
from boards.pico import pins
pins.MOTOR_PINS = (3, 7, 8)
try:
    pins.check()
except ValueError as e:
    print("E1", e)
pins.MOTOR_PINS = (6, 7, 8)
pins.EMG_ADC_PINS = (25, 27, 28)
try:
    pins.check()
except ValueError as e:
    print("E2", e)
""")
    assert "E1 pins.py: motor GP3 shares PWM slice 1 with a servo" in out
    assert "E2 pins.py: EMG pin GP25 is not an ADC input" in out


ESP32 = r"""
import machine
machine.configure("esp32")
FSRV = {35: 0, 32: 40000, 33: 60000}
machine.adc_source = lambda g, n: FSRV.get(g, 32768 + ((n * 37) % 4000) - 2000)
from boards.esp32.hal import Esp32HAL
HALCLASS = Esp32HAL
FS = 1000
"""


@pytest.mark.mcu
def test_esp32_hal_runs_the_loop_with_soft_timer():
    code = ESP32 + LOOP.replace("WINDOWS", "100") + r"""
t = machine.timers[0]
print("TIMER", t.id, t.f, t.hard, t.fired, hal.missed, hal.frames)
for g in sorted(machine.pwms):
    p = machine.pwms[g]
    print("PWM", g, p.f, p.dmin, p.dmax)
print("ADC", sorted(machine.adcs), [machine.adcs[g].attn for g in sorted(machine.adcs)])
"""
    out = mp(code)
    r = result(out)
    assert r.startswith("100 False 0"), out
    timer = [x.split() for x in out.splitlines() if x.startswith("TIMER")][0]
    assert timer[1:4] == ["0", "1000", "False"]
    assert int(timer[4]) == int(timer[6]) >= 100 * 64
    pwm = {int(x.split()[1]): list(map(int, x.split()[2:])) for x in out.splitlines() if x.startswith("PWM")}
    assert sorted(pwm) == [21, 22, 23, 25, 26, 27]
    assert all(pwm[g][0] == 50 and pwm[g][2] <= 2500 * 65535 // 20000 for g in (25, 26, 27))
    assert all(pwm[g][0] == 20000 and pwm[g][2] <= 2500 * 65535 // 3300 for g in (21, 22, 23))
    assert pwm[21][2] == 0 and pwm[23][2] > 0
    adc = out.split("ADC ")[1]
    assert adc.startswith("[32, 33, 34, 35, 36, 39]") and "[3, 3, 3, 3, 3, 3]" in adc


@pytest.mark.mcu
def test_esp32_rejects_hard_timer_and_adc2_pins():
    out = mp(r"""
import machine
machine.configure("esp32")
try:
    machine.Timer(0, mode=machine.Timer.PERIODIC, freq=2000, callback=print, hard=True)
except ValueError as e:
    print("E1", e)
from boards.esp32 import pins
pins.FSR_ADC_PINS = (35, 32, 4)
try:
    pins.check()
except ValueError as e:
    print("E2", e)
""")
    assert "E1 hard Timers are not implemented" in out
    assert "E2 pins.py: GPIO4 is not an ADC1 input" in out


@pytest.mark.mcu
def test_esp32_counts_missed_frames():
    out = mp(ESP32 + r"""
import time
from device.ringbuf import RingBuffer
hal = HALCLASS()
ring = RingBuffer(3, 128, 64, 0, 4095)
hal.start_emg(ring)
machine.timers[0].fire(5)
machine.delay_us(20000)                                # IRQs held off 20 ms: 20 frames lost at 1 kHz
machine.timers[0].fire(1)
print("MISSED", hal.missed, ring.written)
""")
    missed = int(out.split("MISSED ")[1].split()[0])
    assert 19 <= missed <= 22


CP = r"""
from boards.circuitpython.hal import CircuitPythonHAL
import analogio, pwmio
FSRV = (0, 0, 0, 0, 40000, 60000)
analogio.source = lambda key, n: FSRV[key] if key >= 3 else 32768 + ((n * 53) % 6000) - 3000
HALCLASS = CircuitPythonHAL
FS = 1000
"""


@pytest.mark.mcu
def test_circuitpython_hal_runs_the_loop_polling():
    code = CP + LOOP.replace("WINDOWS", "60") + r"""
for name in sorted(pwmio.outputs):
    p = pwmio.outputs[name]
    print("PWM", name, p.frequency, p.dmin, p.dmax)
print("AIN", sorted(analogio.inputs))
print("SPIN", hal.spin)
"""
    out = mp(code)
    r = result(out)
    assert r.startswith("60 False 0"), out
    pwm = {x.split()[1]: list(map(int, x.split()[2:])) for x in out.splitlines() if x.startswith("PWM")}
    assert sorted(pwm) == ["D10", "D11", "D12", "D5", "D6", "D9"]
    assert all(pwm[p][0] == 50 and pwm[p][2] <= 2500 * 65535 // 20000 for p in ("D5", "D6", "D9"))
    assert all(pwm[p][0] == 20000 and pwm[p][2] <= 2500 * 65535 // 3300 for p in ("D10", "D11", "D12"))
    assert pwm["D10"][2] == 0 and pwm["D12"][2] > 0
    assert "AIN ['A0', 'A1', 'A2', 'A3', 'A4', 'A5']" in out


@pytest.mark.mcu
def test_circuitpython_poll_fills_exactly_one_window():
    out = mp(CP + r"""
from device.ringbuf import RingBuffer
hal = HALCLASS()
ring = RingBuffer(3, 128, 64, 0, 4095)
hal.start_emg(ring)
hal.poll()
a = ring.written
s1 = ring.next_window()
hal.poll()
print("FRAMES", a, ring.written, s1, ring.next_window() >= 0, ring.next_window())
""")
    assert "FRAMES 64 128 -1 True -1" in out


@pytest.mark.mcu
def test_circuitpython_spin_calibration_converges_direction():
    out = mp(CP + r"""
hal = HALCLASS()
hal.spin = 100
hal._cal_frames = 1000; hal._cal_ms = 2000; hal._calibrate()      # twice too slow
a = hal.spin
hal._cal_frames = 1000; hal._cal_ms = 500; hal._calibrate()       # twice too fast
print("SPIN", a, hal.spin)
""")
    a, b = map(int, out.split("SPIN ")[1].split())
    assert a < 100 and b > a


@pytest.mark.mcu
def test_circuitpython_calibration_after_a_long_stall_allocates_nothing():
    # spin at its maximum, then bursts that took 20 s (a stall): spin x ms
    # would pass 2**30 (a long int, MemoryError under heap_lock on 32 bits)
    out = mp(CP + r"""
import micropython
hal = HALCLASS()
a = 0
micropython.heap_lock()
try:
    hal.spin = 100000
    hal._cal_frames = 1024; hal._cal_ms = 20000; hal._calibrate()
    a = hal.spin
finally:
    micropython.heap_unlock()
print("SPIN", a)
""")
    a = int(out.split("SPIN ")[1].split()[0])
    assert 50000 <= a < 100000                  # slowed down by at most half, as for any slow round


@pytest.mark.mcu
@pytest.mark.parametrize("board", BOARDS)
def test_main_entry_point_imports_and_names_its_hal(board):
    src = (ROOT / "boards" / board / "main.py").read_text()
    assert "build, main = entry(" in src
    entry = (ROOT / "boards" / "board_entry.py").read_text()
    assert "board_main.build(" in entry and "board_main.run(" in entry
    common = (ROOT / "device" / "board_main.py").read_text()
    assert "App(hal, model, cfg)" in common and "app.stop()" in common
    prefix = {"pico": 'import machine\nmachine.configure("rp2")\n',
              "esp32": 'import machine\nmachine.configure("esp32")\n', "circuitpython": ""}[board]
    out = mp(prefix + "import boards.%s.main as m\nprint('MAIN', callable(m.main))" % board)
    assert "MAIN True" in out


def test_package_json_is_current():
    from boards import build
    for board in BOARDS:
        got = (ROOT / "boards" / board / "package.json").read_text()
        assert got == build.package_json(board), "run: python -m boards.build package-json"


class _DirTransport:
    """What mpremote's mip needs from a board, on a local folder."""

    def __init__(self, root):
        self.root = Path(root)

    def _p(self, path):
        return self.root / path.lstrip("/")

    def fs_exists(self, path):
        return self._p(path).exists()

    def fs_mkdir(self, path):
        self._p(path).mkdir()

    def fs_writefile(self, path, data, progress_callback=None):
        self._p(path).write_bytes(data)

    def fs_hashfile(self, path, algo):
        raise FileNotFoundError(path)


@pytest.mark.parametrize("board", BOARDS)
def test_mip_install_from_package_json_gives_a_working_tree(board, tmp_path, capsys):
    from mpremote import mip
    mip._install_json(_DirTransport(tmp_path), str(ROOT / "boards" / board / "package.json"),
                      mip._PACKAGE_INDEX, "/lib", None, False)
    lib = tmp_path / "lib"
    assert (lib / "device" / "app.py").read_text() == (ROOT / "device" / "app.py").read_text()
    assert (lib / "boards" / board / "hal.py").is_file() and not (lib / "main.py").exists()
    assert not (lib / "host" / "protocol.py").exists()        # desktop-only parsers stay home
    prefix = {"pico": 'import machine\nmachine.configure("rp2")\n',
              "esp32": 'import machine\nmachine.configure("esp32")\n', "circuitpython": ""}[board]
    code = prefix + ("import boards.%s.hal, device.app, device.dsp.pipeline, device.board_main, device.link.hil\n"
                     "print(device.app.__file__)" % board)
    import subprocess
    from mpy import micropython_exe
    env = {"MICROPYPATH": "%s:%s" % (STANDINS, lib), "PATH": "/usr/bin:/bin"}
    r = subprocess.run([micropython_exe(), "-c", code], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().startswith(str(lib))
