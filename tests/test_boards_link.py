"""Each board's main.py on the serial link, under the real MicroPython with the
stand-in machine / analogio / pwmio modules (tests/standins) and a scripted
byte stream standing in for USB CDC (tests/standins/linkwire.py): no host ->
the hand follows the App exactly as app.run(); a host streams raw samples
(hand held still) and HIL; garbage on the line; faults hold the hand; the
REPL escape; heap_lock around the per-window and per-frame paths."""

import os
import random
import subprocess
import sys
import tty

import pytest

from host import protocol as P
from linkwire import PySerial, Wire, decode_frames
import mpy
from mpy import ROOT, micropython_exe, mpy_env, run_micropython

STANDINS = ROOT / "tests" / "standins"
BOARDS = ("pico", "esp32", "circuitpython")
HOP = 64                        # FakeModel hop: samples per window

# --- per-board prelude: stand-in setup with traceable ADC counts ---------------
# EMG channel c reads (n + 100 c) & 4095 at its n-th conversion, so streamed
# samples prove they are the board's own, consecutive, full-rate conversions.

PRE = {
    "pico": r"""
import machine
FSRV = (0, 2600, 3900)
def mcp(ch):
    return FSRV[ch] if ch < 3 else 4095
def adc(g, n):
    return ((n + 100 * (g - 26)) & 4095) << 4
def setup():
    machine.configure("rp2")
    machine.mcp_source = mcp
    machine.adc_source = adc
setup()
import boards.pico.main as m
from boards.pico import pins
from boards.pico.hal import PicoHAL as HALCLASS
FS = 2000
def clock():
    a = machine.adcs.get(26)
    return a.n if a is not None else 0
def out(p):
    return machine.pwms[p]
def duty(o):
    return o.d
""",
    "esp32": r"""
import machine
EMG = {36: 0, 39: 1, 34: 2}
FSRV = {35: 0, 32: 40000, 33: 60000}
def adc(g, n):
    c = EMG.get(g, -1)
    if c < 0:
        return FSRV.get(g, 0)
    return ((n + 100 * c) & 4095) << 4
def setup():
    machine.configure("esp32")
    machine.adc_source = adc
setup()
import boards.esp32.main as m
from boards.esp32 import pins
from boards.esp32.hal import Esp32HAL as HALCLASS
FS = 1000
def clock():
    a = machine.adcs.get(36)
    return a.n if a is not None else 0
def out(p):
    return machine.pwms[p]
def duty(o):
    return o.d
""",
    "circuitpython": r"""
import analogio, pwmio, usb_cdc
FSRV = (0, 0, 0, 0, 40000, 60000)
def src(key, n):
    if key >= 3:
        return FSRV[key]
    return ((n + 100 * key) & 4095) << 4
def setup():
    analogio.inputs.clear()
    pwmio.outputs.clear()
    analogio.source = src
setup()
import boards.circuitpython.main as m
from boards.circuitpython import pins
from boards.circuitpython.hal import CircuitPythonHAL as HALCLASS
FS = 1000
def clock():
    a = analogio.inputs.get("A0")
    return a.n if a is not None else 0
def out(p):
    return pwmio.outputs[p]
def duty(o):
    return o._d
""",
}

COMMON = r"""
import micropython, time
from handfakes import ScriptedClassifier, FakeModel
from host import protocol as P
from device import board_main
from device.app import App
from device.link.link_main import StdioLink
from linkwire import Wire, Stdin, Stdout, Serial, FastPoll
CP = BOARD == "circuitpython"
class M(FakeModel):
    fs = FS
SCRIPT = bytes([0] * 4 + [2] * 40 + [0] * 6 + [3] * 40 + [1] * 30)
APPS = []
def new_app(hal, *args):
    app = App(hal, classifier=ScriptedClassifier(SCRIPT, model=M()))
    APPS.append(app)
    return app
board_main.App = new_app
from device.safety import posture as PO
from device import hand_config as HC
def live_stores(hal):
    # no posture file here: a RAM record at SAFE_POSTURE_DD, so every build starts
    # live there (a build without any record stays limp: tests/test_motion.py)
    from hal_sim.flash import MemStore
    hal.posture_store = MemStore()
    PO.PostureKeeper(3, HC, 32000, hal.posture_store).begin(HC.SAFE_POSTURE_DD)
board_main._stores = live_stores
enc = P.Encoder()
def frame(t, payload=b"", version=P.VERSION):
    enc.version = version
    n = enc.frame(t, payload)
    enc.version = P.VERSION
    return bytes(enc.buf[:n])
CLOSED = []
def attach(script, escape=False, cap=1 << 18, timeout_ms=100, fast=True):
    # the host's side of the USB CDC port for the next m.build()/m.main();
    # fast: FastPoll instead of the unix port's select.poll (1 ms per call here)
    w = Wire(clock, script, cap)
    if CP:
        usb_cdc.data = None if escape else Serial(w)
        usb_cdc.console = Serial(w) if escape else None
        return w
    def open_link():
        stdin = Stdin(w)
        link = StdioLink(timeout_ms=timeout_ms, stdin=stdin, stdout=Stdout(w))
        if fast:
            link._poll = FastPoll(stdin)
        link.repl_escape = escape       # what StdioLink sets on a real board
        link.close = lambda: CLOSED.append(1)
        return link
    m.open_link = open_link
    return w
def locked(f, a):
    micropython.heap_lock()
    try:
        return f(a)
    finally:
        micropython.heap_unlock()
SERVOS = pins.SERVO_PINS
MOTORS = pins.MOTOR_PINS
def servo_duty():
    return [duty(out(p)) for p in SERVOS]
def motor_duty():
    return [duty(out(p)) for p in MOTORS]
def reset_minmax():
    for p in SERVOS + MOTORS:
        o = out(p)
        o.dmin = 65536
        o.dmax = -1
def servo_range():
    return [(out(p).dmin, out(p).dmax) for p in SERVOS]
def motor_max():
    return max([out(p).dmax for p in MOTORS])
def state(app):
    return "%d %s %s" % (app.windows, list(app.angles), list(app.pulses))
def reference(windows):
    # the same hand under plain app.run(), no link at all
    setup()
    hal = HALCLASS()
    live_stores(hal)
    app = new_app(hal)
    app.start()
    app.run(windows)
    s = state(app)
    app.stop()
    setup()
    return s
def until(cond, cap=200000):
    # the board's main loop (Board.run: exceptions are link faults) until cond()
    k = 0
    while not cond():
        board.run(None, 1)
        k += 1
        if k > cap:
            raise RuntimeError("condition not reached in %d steps" % cap)
def run_frames(k):
    end = board.stream.frames + k
    while board.stream.frames < end:
        board.step()
"""


# The board main loops with their link run on the unix ports (x86-64 and
# 32-bit i386) only: the scripted host wire keeps up to 256 KB of what the
# board sent, and the link + stand-in modules + App from source do not fit
# the emulated boards' 143 KB heap beside it (measured: MemoryError even with a
# 32 KB wire). The boards run the link codec and decoder (test_protocol) and
# the HIL device loop (test_hil) instead.
LINK_TARGETS = mpy.UNIX


def mp(board, body, timeout=120):
    code = "BOARD = %r\n" % board + PRE[board] + COMMON + body
    return run_micropython(code, extra_path=[STANDINS], timeout=timeout)


def lines(out, key):
    return [x.split(" ", 1)[1] if " " in x else "" for x in out.splitlines() if x.startswith(key + " ") or x == key]


def one(out, key):
    got = lines(out, key)
    assert len(got) == 1, "%s: %r in\n%s" % (key, got, out)
    return got[0]


def parse_state(s):
    """"windows [angles] [pulses]" -> (int, list, list)."""
    w, rest = s.split(" ", 1)
    a, b = rest.split("] [")
    return int(w), [int(v) for v in a.strip("[]").split(",")], [int(v) for v in b.strip("[]").split(",")]


def decode(data):
    """Board output -> (frames [(type, seq, payload)], decoder)."""
    dec = P.Decoder()
    return decode_frames(data, dec=dec, seq=True), dec


def desktop_chunks(data, channels=3):
    """What `trainer.link.Link` makes of the board's output."""
    from trainer.link import Link
    link = Link("captured", ser=PySerial(Wire(script=data)))
    link.channels = channels
    chunks = []
    while True:
        got = link.poll()
        if not got and not link.ser.in_waiting:
            break
        chunks.extend(got)
    return link, chunks


def check_own_adc_samples(chunks):
    """Consecutive counters, and every sample is the next conversion of the
    stand-in ADC ((n + 100 c) & 4095): full rate, nothing lost or repeated."""
    import numpy as np
    assert chunks
    counter = chunks[0].counter
    x = np.concatenate([c.counts for c in chunks])
    for c in chunks:
        assert c.counter == counter
        counter += len(c.counts)
    assert ((x[:, 1] - x[:, 0]) % 4096 == 100).all() and ((x[:, 2] - x[:, 0]) % 4096 == 200).all()
    assert ((np.diff(x[:, 0]) % 4096) == 1).all()
    return len(x)


# --- (1) no host: the hand follows the App, nothing is written ------------------

@pytest.mark.mcu(targets=LINK_TARGETS)
@pytest.mark.parametrize("board", BOARDS)
def test_no_host_runs_the_hand_like_app_run(board):
    out = mp(board, r"""
N = 120
print("REF", reference(N))
w = attach([])
app = m.main(max_windows=N)
print("MAIN", state(app))
print("MAINOUT", w.nout, app.started, motor_duty(), len(CLOSED) if not CP else -1)
# (4) the same loop with the heap locked: build, warm up two windows, lock
setup()
w = attach([])
board = m.build()
app = board.app
board.run(2)
steps = locked(board.run, N - 2)
print("LOCKED", state(app))
print("LOCKEDOUT", w.nout, board.mode, board.link_faults, app.faults, app.hold, steps)
""")
    ref = one(out, "REF")
    assert one(out, "MAIN") == ref and one(out, "LOCKED") == ref
    windows, angles, pulses = parse_state(ref)
    assert windows == 120 and angles != [600, 600, 900]        # the hand moved (grasp, wrist)
    assert one(out, "MAINOUT") in ("0 False [0, 0, 0] 1", "0 False [0, 0, 0] -1")
    # nothing written; main's exit: app stopped, motors off, link closed (Ctrl-C back on)
    nout, mode, faults, app_faults, hold, steps = one(out, "LOCKEDOUT").split()
    assert (nout, mode, faults, app_faults, hold) == ("0", str(P.MODE_RUN), "0", "0", "False")
    assert int(steps) >= (118 if board == "circuitpython" else 118 * HOP)


# --- (2) a host streams: decodable frames, consecutive, hand held still ------------

STREAM_BODY = r"""
T1 = 70 * 64
# the host keeps the stream alive (a silent host for HOST_TIMEOUT_MS ends it)
w = attach([(T1, frame(P.C_GET_INFO) + frame(P.C_START_STREAM, bytes([32, 1, 0])))]
           + [(T1 + k * 64 * 8, frame(P.C_KEEPALIVE)) for k in range(1, 12)]
           + [(T1 + 90 * 64, frame(P.C_STOP_STREAM))])
board = m.build()
app = board.app
board.run(2)
locked(board.run, 58)                     # RUN, no host yet: heap locked
until(lambda: board.mode == P.MODE_STREAM)
held = servo_duty()
held_pulses = list(app.pulses)
windows = app.windows
reset_minmax()
run_frames(2)
locked(run_frames, 40)                    # streaming: heap locked per frame
print("STREAMED", board.stream.frames, board.stream.lost, app.windows == windows)
until(lambda: board.mode == P.MODE_RUN)
print("HELD", ",".join([str(d) for d in held]), servo_range() == [(d, d) for d in held], motor_max(),
      held_pulses == list(app.pulses))
board.run(30)
print("AFTER", app.windows - windows, servo_duty() != held, board.link_faults, app.hold)
print("HEX", w.hexout())
"""


@pytest.mark.mcu(targets=LINK_TARGETS)
@pytest.mark.parametrize("board", BOARDS)
def test_stream_mode_frames_decode_and_the_hand_holds_still(board):
    out = mp(board, STREAM_BODY)
    frames_sent, lost, no_windows = one(out, "STREAMED").split()
    assert int(frames_sent) >= 42 and lost == "0" and no_windows == "True"
    held, still, motors, kept = one(out, "HELD").split()
    assert (still, motors, kept) == ("True", "0", "True")      # every refresh at the held pulse, motors off
    assert one(out, "AFTER") == "30 True 0 False"              # back to RUN: the hand follows again
    data = bytes.fromhex(one(out, "HEX"))
    frames, dec = decode(data)
    assert dec.crc_errors == 0 and dec.lost == 0 and dec.dups == 0 and dec.skipped == 0
    assert [s for _, s, _ in frames] == list(range(len(frames)))          # consecutive sequence numbers
    kinds = [t for t, _, _ in frames]
    assert kinds[0] == P.T_INFO and kinds[1] == P.T_ACK and kinds[-1] == P.T_ACK
    info = P.parse_info(frames[0][2], 0, len(frames[0][2]))
    assert info["mode"] == P.MODE_RUN and info["channels"] == 3
    assert info["fs"] == (2000 if board == "pico" else 1000)
    assert P.parse_reply(P.T_ACK, frames[1][2])[:2] == (P.C_START_STREAM, 1)     # the host's 2nd frame
    assert P.parse_reply(P.T_ACK, frames[-1][2])[0] == P.C_STOP_STREAM
    samples = [p for t, _, p in frames if t == P.T_SAMPLES]
    assert len(samples) == len(frames) - 3 >= 42
    link, chunks = desktop_chunks(data)
    st = link.stats()
    assert st["lost_frames"] == st["lost_samples"] == st["crc_errors"] == 0
    assert chunks[0].counter == 0 and check_own_adc_samples(chunks) == 32 * len(samples)


# --- (3) garbage on the line ------------------------------------------------------

def _garbage(seed, n):
    g = random.Random(seed).randbytes(n) + bytes([3, 3, 0x0D, 0x0A, 0xA5, 3])
    return g.replace(b"\r\x03", b"\r\x04")     # Enter+Ctrl-C is the REPL escape (tested below)


def test_garbage_helper_contains_what_it_should():
    g = _garbage(1, 300)
    assert b"\x03" in g and b"\r" in g and b"\r\x03" not in g and b"\xa5" in g


def _garbage_script():
    enc = P.Encoder()
    enc.seq = 500
    n = enc.frame(P.C_START_STREAM, bytes([32, 2, 0]))
    bad_crc = bytearray(enc.buf[:n])
    bad_crc[-1] ^= 0x55                                     # decim 2 would be a different stream
    fake = bytes([0xA5, 0x5A, P.VERSION, P.C_GET_INFO, 0, 0, 0xFF, 0x03, 1, 2, 3])   # 1023 bytes announced
    a = _garbage(7, 200).hex()
    b = (_garbage(8, 300) + bytes(bad_crc) + fake).hex()
    return a, b


@pytest.mark.mcu(targets=LINK_TARGETS)
@pytest.mark.parametrize("board", BOARDS)
def test_garbage_on_the_line_no_crash_no_motion_frames_still_decode(board):
    a, b = _garbage_script()
    out = mp(board, r"""
GA = bytes.fromhex(%r)
GB = bytes.fromhex(%r)
N = 60
print("REF", reference(N))
T1 = 70 * 64
w = attach([(10 * 64, GA), (20 * 64, frame(P.C_GET_INFO)),
            (T1, frame(P.C_START_STREAM, bytes([32, 1, 0]))),
            (T1 + 10 * 64, GB + frame(P.C_GET_INFO, version=P.VERSION + 1)),
            (T1 + 20 * 64, frame(P.C_GET_INFO)),
            (T1 + 40 * 64, frame(P.C_STOP_STREAM))])
board = m.build()
board.stale_us = 20000
board.host_timeout_us = 600 * 1000000   # not about silence: no keepalives needed here
app = board.app
board.run(N)
print("RUN", state(app))
until(lambda: board.mode == P.MODE_STREAM)
held = servo_duty()
reset_minmax()
until(lambda: w.finished())
t0 = time.ticks_ms()
while board.mode != P.MODE_RUN and time.ticks_diff(time.ticks_ms(), t0) < 5000:
    board.step()
print("END", board.mode, board.link_faults, app.hold, app.faults, servo_range() == [(d, d) for d in held], motor_max())
d = board.dec
print("DEC", d.crc_errors, d.skipped, d.version_errors, d.bad_headers)
print("HEX", w.hexout())
""" % (a, b))
    assert one(out, "RUN") == one(out, "REF")                  # garbage in RUN changed nothing
    assert one(out, "END") == "%d 0 False 0 True 0" % P.MODE_RUN
    crc, skipped, verr, _ = map(int, one(out, "DEC").split())
    assert crc >= 1 and skipped > 500 and verr == 1            # the board saw the damage
    data = bytes.fromhex(one(out, "HEX"))
    frames, dec = decode(data)
    assert dec.crc_errors == 0 and dec.lost == 0 and dec.skipped == 0
    assert [s for _, s, _ in frames] == list(range(len(frames)))
    kinds = [t for t, _, _ in frames]
    assert kinds.count(P.T_INFO) == 2                          # answered after each burst of garbage
    naks = [P.parse_reply(t, p) for t, _, p in frames if t == P.T_NAK]
    assert naks == [(P.C_GET_INFO, 2, P.ERR_VERSION, P.VERSION)]        # the host's 3rd frame
    acks = [P.parse_reply(t, p)[0] for t, _, p in frames if t == P.T_ACK]
    assert acks == [P.C_START_STREAM, P.C_STOP_STREAM]        # the corrupted START_STREAM was ignored
    link, chunks = desktop_chunks(data)
    assert link.stats()["lost_samples"] == 0
    assert check_own_adc_samples(chunks) >= 38 * 32


# --- faults in the link path hold the hand ---------------------------------------

@pytest.mark.mcu(targets=LINK_TARGETS)
@pytest.mark.parametrize("board", BOARDS)
def test_link_faults_hold_the_hand_and_it_runs_on_standalone(board):
    out = mp(board, r"""
T1 = 70 * 64
# the host stops reading: the board's writes fail after ~2 kB (the sink is full)
w = attach([(T1, frame(P.C_START_STREAM, bytes([32, 1, 0])))], cap=2000)
board = m.build()
app = board.app
board.run(60)
until(lambda: board.mode == P.MODE_STREAM)
held = servo_duty()
reset_minmax()
until(lambda: board.link_faults > 0)
windows = app.windows
board.run(8)
print("WRITE", board.mode, app.hold, app.hold_reason, board.stream.active, app.windows - windows,
      servo_range() == [(d, d) for d in held], motor_max(), type(board.last_error).__name__)
# a malformed command (SIM_GESTURE that is not text): NAK, counted, not a link fault
setup()
w = attach([(30 * 64, frame(P.C_SIM_GESTURE, b"\xff\xfe"))])
board = m.build()
app = board.app
until(lambda: board.malformed > 0)
board.run(8)
print("CMD", board.mode, app.hold, board.link_faults, board.malformed, board.offline)
print("HEX", w.hexout())
""")
    mode, hold, reason, active, windows, still, motors, err = one(out, "WRITE").split()
    assert (mode, hold, reason, active, windows, still, motors) == (
        str(P.MODE_RUN), "True", "3", "False", "8", "True", "0")
    assert err == "OSError"
    assert one(out, "CMD") == "%d False 0 1 False" % P.MODE_RUN
    frames, _ = decode(bytes.fromhex(one(out, "HEX")))
    assert [(t, P.parse_reply(t, p)[2]) for t, _, p in frames] == [(P.T_NAK, P.ERR_BAD_ARG)]


# --- the REPL escape: Enter then Ctrl-C outside a frame ----------------------------

@pytest.mark.mcu(targets=LINK_TARGETS)
@pytest.mark.parametrize("board", BOARDS)
def test_enter_ctrl_c_outside_a_frame_stops_the_loop_for_the_repl(board):
    out = mp(board, r"""
w = attach([(10 * 64, frame(P.C_SIM_GESTURE, b"\r\x03") + b"\x03\x03"),   # data, not the escape
            (20 * 64, frame(P.C_GET_INFO)),
            (30 * 64, b"\r\x03" + frame(P.C_GET_INFO))], escape=True, fast=False)
try:
    m.main()
    print("RETURNED")
except KeyboardInterrupt:
    app = APPS[-1]
    print("KBI", app.started, motor_duty(), clock() >= 30 * 64, w.pos < len(w.data))
if not CP:
    print("KBD", len(CLOSED))       # CircuitPython's close: test_circuitpython_console_fallback...
print("HEX", w.hexout())
""")
    assert one(out, "KBI") == "False [0, 0, 0] True True"      # stopped, motors off, rest left for the REPL
    frames, _ = decode(bytes.fromhex(one(out, "HEX")))
    # the in-frame 0D 03 was a payload: a SIM_GESTURE that is not text, NAKed as malformed
    assert [t for t, _, _ in frames] == [P.T_NAK, P.T_INFO]
    assert P.parse_reply(P.T_NAK, frames[0][2])[::2] == (P.C_SIM_GESTURE, P.ERR_BAD_ARG)
    if board != "circuitpython":
        assert one(out, "KBD") == "1"                           # link closed: Ctrl-C back on


@pytest.mark.mcu(targets=LINK_TARGETS)
def test_circuitpython_console_fallback_turns_ctrl_c_off_and_back_on():
    out = mp("circuitpython", r"""
w = attach([], escape=True)           # no usb_cdc.data (no boot.py): the console carries the link
board = m.build()
link = board.link
print("LINK", type(link).__name__, link.repl_escape, link._kbd is not None, link.s.timeout, link.s.write_timeout)
link.close()
print("CLOSED", link._kbd is None)
usb_cdc.console = None
setup()
board = m.build()
print("NONE", type(board.link).__name__)
board.run(5)
print("RAN", board.app.windows)
""")
    assert one(out, "LINK") == "CdcLink True True 0 0.05"
    assert one(out, "CLOSED") == "True"
    assert one(out, "NONE") == "NullLink" and one(out, "RAN") == "5"


@pytest.mark.mcu(targets=LINK_TARGETS)
def test_circuitpython_boot_enables_the_data_port():
    out = run_micropython("import usb_cdc\nimport boards.circuitpython.boot\nprint('EN', usb_cdc.enabled)",
                          extra_path=[STANDINS])
    assert "EN (True, True)" in out


# --- HIL on the board: EMG from the link, commands reported and driven -------------

HIL_BODY = r"""
import machine
HC.HIL_DRIVES_SERVOS = DRIVES
board_main.App = App              # the real classifier (device.trained.weights, 2000 Hz)
seed = [1]
def emg_block(index, n, amp):
    length = P.put_samples_header(enc.buf, P.HEADER, index, 3, n, P.ENC_12)
    for j in range(3 * n):
        seed[0] = (seed[0] * 1103515245 + 12345) & 0x3FFFFFFF
        P.put_value(enc.buf, P.HEADER + P.SAMPLE_HEADER, j, 2048 + (seed[0] >> 12) % (2 * amp) - amp, P.ENC_12)
    return bytes(enc.buf[:enc.finish(P.C_EMG_IN, length)])
def fsr_block(counts):
    return bytes(enc.buf[:enc.finish(P.C_FSR_IN, P.put_counts(enc.buf, P.HEADER, counts))])
host = frame(P.C_GET_INFO) + frame(P.C_SET_MODE, bytes([P.MODE_HIL]))
for k in range(40):
    host += fsr_block([0, 1500 * (k // 20), 3000]) + emg_block(64 * k, 64, 150 + 40 * k)
w = attach([(10 * 64, host)], timeout_ms=100)
board = m.build()
app = board.app
print("BEFORE", servo_duty())
until(lambda: board.link_faults > 0)       # HIL, then the host goes silent
# the board's ADC was off during HIL: no conversion since the host's bytes came (at 640)
print("HIL", board.mode, app.hold, app.hold_reason, 640 <= clock() < 640 + 64, type(board.last_error).__name__)
print("OUT", servo_duty(), motor_duty())
reset_minmax()
windows = app.windows
board.run(10)
print("AFTER", app.windows - windows, servo_range(), motor_max())
print("HEX", w.hexout())
"""


@pytest.mark.mcu(targets=LINK_TARGETS)
@pytest.mark.parametrize("drives", [0, 1])
def test_pico_hil_takes_emg_from_the_link_and_drives_the_outputs_only_if_configured(drives):
    """HIL reports its actuator commands; the board's real PWM follows them
    only with HIL_DRIVES_SERVOS = 1, else it keeps the board's own pulses."""
    out = mp("pico", HIL_BODY.replace("DRIVES", str(drives)))
    mode, hold, reason, adc_idle, err = one(out, "HIL").split()
    assert (mode, hold, reason, adc_idle, err) == (str(P.MODE_RUN), "True", "3", "True", "LinkStop")
    frames, dec = decode(bytes.fromhex(one(out, "HEX")))
    assert dec.crc_errors == 0 and dec.lost == 0
    kinds = [t for t, _, _ in frames]
    assert kinds[:2] == [P.T_INFO, P.T_ACK]
    acts = [P.parse_actuators(p, 0, len(p)) for t, _, p in frames if t == P.T_ACTUATORS]
    states = [P.parse_state(p, 0, len(p)) for t, _, p in frames if t == P.T_STATE]
    assert len(acts) == 41 and acts[-1][0] == 40 * 64          # one per EMG block, lockstep
    assert len(states) == 39 and all(s["flags"] & 4 for s in states)
    pulses, duty = {}, {}
    for _, p, d in acts:
        pulses.update(p)
        duty.update(d)
    assert sorted(pulses) == [0, 1, 2] and sorted(duty) == [0, 1, 2]
    assert any(duty.values()) or any(s["duty"] != [0, 0, 0] for s in states)   # vibration was commanded
    # the real PWM carries the last reported pulses (no jump when HIL ended), or, by
    # default, the board's own pulses from before the run; the motors are off
    servo, motors = one(out, "OUT").split("] [")
    servo = [int(v) for v in servo.strip("[]").split(",")]
    before = [int(v) for v in one(out, "BEFORE").strip("[]").split(",")]
    hil = [pulses[i] * 65535 // 20000 for i in range(3)]
    assert servo == (hil if drives else before) and min(before) > 0     # (a moving HIL: test_motion)
    assert motors == "0, 0, 0]"
    windows, rng = one(out, "AFTER").split(" ", 1)
    assert windows == "10" and rng.startswith(str([(d, d) for d in servo]))   # held, ADC windows again


def test_pico_main_under_the_hil_bridge_gives_in_process_decisions(tmp_path):
    """boards/pico/main.py (real StdioLink on a pty) with hal_sim's bridge on
    the other end: the same decisions as the in-process simulator. The HIL
    run starts from the board's posture (never its own start posture): the
    stand-in ADC here replays the shipped weights' simulated subject at rest
    (after its session has settled), so the board is still at its first-boot
    posture, which is the in-process run's start too."""
    from hal_sim import bridge
    from hal_sim.emg import REST_SETTLE_S, SimEMG
    from hal_sim.scenario import Scenario
    from hal_sim.subjects import DEFAULT_SUBJECT, Subject
    from hal_sim.world import World
    master, slave = os.openpty()
    tty.setraw(slave)
    n_rest = 4096
    sc = Scenario([("rest", REST_SETTLE_S + 4.0)], fs=2000)
    x = SimEMG(Subject.from_seed(DEFAULT_SUBJECT), sc, seed=9).read(sc.samples)[-n_rest:]
    rest = (x.astype("<u2") << 4).tobytes().hex()
    quiet = ("from array import array\nREST = array('H', bytes.fromhex('%s'))\n"
             "machine.adc_source = lambda g, n: REST[3 * (n %% %d) + g - 26]\n" % (rest, n_rest))
    code = PRE["pico"] + quiet + "m.main()\n"
    proc = subprocess.Popen([micropython_exe(), "-c", code], stdin=master, stdout=master,
                            stderr=subprocess.PIPE, cwd=tmp_path, env=mpy_env([STANDINS]))
    try:
        ref = bridge.run_in_process(World(seed=9), max_windows=200)
        got = bridge.run(World(seed=9), port=os.ttyname(slave), max_windows=200)
        assert len(got) == len(ref) == 200
        for a, b in zip(ref, got):
            for k in ("windows", "decision", "raw_class", "confidence", "angles", "duty", "hold"):
                assert a[k] == b[k], k
        assert proc.poll() is None                      # the board runs on (held in IDLE)
    finally:
        proc.kill()
        proc.wait()
        os.close(master)
        os.close(slave)


# --- the real unix stdin/stdout (select.poll on a pipe) ----------------------------

def test_pico_main_on_real_stdio_pipes_streams_to_trainer_link():
    code = "BOARD = 'pico'\n" + PRE["pico"] + COMMON + r"""
import sys
m.open_link = lambda: StdioLink(timeout_ms=100)       # the real sys.stdin/stdout.buffer
board = m.build()
board.host_timeout_us = 600 * 1000000   # this host sends no keepalives: a loaded CI machine is slow
app = board.app
board.run(2)
locked(board.run, 80)
sys.stderr.write("READY %d\n" % app.windows)
until(lambda: board.mode == P.MODE_STREAM, 10 ** 8)
held = servo_duty()
reset_minmax()
run_frames(2)
locked(run_frames, 30)
sys.stderr.write("FRAMES %d\n" % board.stream.frames)
until(lambda: board.mode == P.MODE_RUN, 10 ** 8)
sys.stderr.write("DONE %d %d\n" % (servo_range() == [(d, d) for d in held], board.link_faults))
"""
    proc = subprocess.Popen([micropython_exe(), "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT, env=mpy_env([STANDINS]))
    enc = P.Encoder()
    try:
        assert proc.stderr.readline().split() == [b"READY", b"82"]
        proc.stdin.write(bytes(enc.buf[:enc.frame(P.C_START_STREAM, bytes([32, 1, 0]))]))
        proc.stdin.flush()
        frames = int(proc.stderr.readline().split()[1])
        proc.stdin.write(bytes(enc.buf[:enc.frame(P.C_STOP_STREAM)]))
        proc.stdin.flush()
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert err.split() == [b"DONE", b"1", b"0"]
    got, dec = decode(out)
    assert dec.crc_errors == dec.lost == dec.skipped == 0
    assert [t for t, _, _ in got].count(P.T_SAMPLES) >= frames >= 32
    link, chunks = desktop_chunks(out)
    assert check_own_adc_samples(chunks) >= 32 * frames


def test_trainer_record_against_the_pico_main_over_a_pty(tmp_path):
    """`trainer record --port` end to end: boards/pico/main.py on one end of a
    pty (stand-in ADC), the recorder on the other; afterwards the board is back
    in RUN."""
    from trainer.link import Link
    from host.recording import load_recording
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    code = PRE["pico"] + "m.main()\n"
    board = subprocess.Popen([micropython_exe(), "-c", code], stdin=master, stdout=master,
                             stderr=subprocess.PIPE, cwd=tmp_path, env=mpy_env([STANDINS]))
    out = tmp_path / "rec.npz"
    try:
        rec = subprocess.run([sys.executable, "-m", "trainer.cli", "record", "--port", path, "--out", str(out),
                              "--reps", "1", "--seconds", "0.5", "--gestures", "open", "--quiet"],
                             cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert rec.returncode == 0, rec.stdout + rec.stderr
        link = Link(path)
        try:
            info = link.hello()
        finally:
            link.close()
        assert info["mode"] == P.MODE_RUN and board.poll() is None
    finally:
        board.kill()
        board.wait()
        os.close(master)
        os.close(slave)
    r = load_recording(str(out))
    assert r.n_samples == 3 * 1000 and r.fs == 2000 and len(r.gaps()) == 0
    x = r.emg.astype(int)
    assert ((x[:, 1] - x[:, 0]) % 4096 == 100).all() and ((x[:, 2] - x[:, 0]) % 4096 == 200).all()
    assert ((x[1:, 0] - x[:-1, 0]) % 4096 == 1).all()


# --- a host that reconnects (its sequence numbers restart at 0) --------------------

def test_a_host_that_reconnects_is_answered():
    from device.link.link_main import Board
    from hal_sim.hal import SimHAL
    from hal_sim.world import World
    link = Wire()
    board = Board(link, hal=SimHAL(World(seed=1)))
    for session in range(3):
        enc = P.Encoder()                       # a new host: sequence numbers from 0 again
        for _ in range(4 - session):
            link.feed(enc.buf[:enc.frame(P.C_GET_INFO)])
        board.step()
        assert [t for t, _ in link.frames()] == [P.T_INFO] * (4 - session), session
