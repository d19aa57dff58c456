"""Hardware-in-the-loop / `--interpreter micropython`: the device firmware over
the link (device/link/link_main.py, device/link/hal_stream.py) in lockstep with the
simulator (hal_sim/bridge.py) gives the in-process decisions; the streaming
mode holds the hand; the device-side link code allocates nothing."""

import os
import shutil
import subprocess
import tty
from collections import Counter

import pytest

from host import protocol as P
from hal_sim import bridge
from linkwire import Wire, decode_frames
from hal_sim.world import World
import mpy
from mpy import ROOT, micropython_exe, mpy_env, run_micropython

STANDINS = ROOT / "tests" / "standins"

FIELDS = ("t", "windows", "decision", "raw_class", "confidence", "angles", "duty", "hold", "forces")


def _same(ref, got):
    assert len(got) == len(ref)
    for i, (a, b) in enumerate(zip(ref, got)):
        for k in FIELDS:
            assert a[k] == b[k], "window %d field %s: in-process %r, bridge %r" % (i, k, a[k], b[k])


@pytest.fixture(scope="module")
def reference():
    """In-process run of the default scenario (25.5 s, all five gestures)."""
    return bridge.run_in_process(World(seed=5))


def test_reference_run_is_not_trivial(reference):
    # equality below only means something if the run exercises the hand
    assert len(reference) > 700
    assert len(Counter(r["decision"] for r in reference)) >= 3
    assert any(any(r["duty"]) for r in reference)                # tactile feedback ran
    assert len({tuple(r["angles"]) for r in reference}) > 20     # servos moved


def test_micropython_subprocess_gives_in_process_decisions(reference):
    _same(reference, bridge.run(World(seed=5), interpreter="micropython"))


def test_cpython_subprocess_gives_in_process_decisions(reference):
    _same(reference, bridge.run(World(seed=5), interpreter="cpython"))


def test_weights_module_from_a_file(tmp_path):
    src = os.path.join(ROOT, "device", "trained", "weights.py")
    path = tmp_path / "myweights.py"
    shutil.copy(src, path)
    ref = bridge.run_in_process(World(seed=2), model_path=str(path), max_windows=120)
    _same(ref, bridge.run(World(seed=2), model_path=str(path), max_windows=120))


def test_hil_over_a_pty_with_micropython_on_the_far_end():
    """The board side of a real HIL run: device.link.link_main under micropython on
    one end of a pseudo-terminal, the bridge on the other end through pyserial."""
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    proc = subprocess.Popen([micropython_exe(), "-m", "device.link.link_main"], stdin=master,
                            stdout=master, stderr=subprocess.PIPE, cwd=ROOT, env=mpy_env())
    try:
        ref = bridge.run_in_process(World(seed=9), max_windows=250)
        got = bridge.run(World(seed=9), port=path, max_windows=250)
        _same(ref, got)
    finally:
        proc.kill()
        proc.wait()
        os.close(master)
        os.close(slave)


def test_session_log_matches_run_inprocess():
    """`python -m hal_sim --interpreter micropython` path: same WindowLog rows."""
    from hal_sim import session
    w1, w2 = World(seed=4), World(seed=4)
    _, log_ref = session.run_inprocess(w1, 4.0)
    log = bridge.run_session(w2, 4.0)
    a, b = log_ref.arrays(), log.arrays()
    for k in ("t", "truth", "decision", "raw", "conf", "hold", "cmd_deg", "duty"):
        assert (a[k] == b[k]).all(), k


def test_bridge_reports_a_far_end_that_dies():
    world = World(seed=1)
    with pytest.raises(bridge.BridgeError, match="weights|no_such_module|ImportError"):
        bridge.run(world, model_path="no_such_module", max_windows=5)


# --- the board loop in this interpreter, on a fake link ---

def _command(link, enc, t, payload=b""):
    link.feed(enc.buf[:enc.frame(t, payload)])


def _grasping_board():
    """A link Board on a SimHAL (16-sample blocks) whose world grasps; its
    fake link and the host's encoder."""
    from device.link.link_main import Board
    from hal_sim.hal import SimHAL
    world = World(seed=3)
    world.set_gesture("grasp")
    link = Wire()
    return world, link, P.Encoder(), Board(link, hal=SimHAL(world, block=16))


def test_streaming_holds_the_hand_still():
    world, link, enc, board = _grasping_board()
    _command(link, enc, P.C_SET_MODE, bytes([P.MODE_RUN, P.SF_STATE]))
    while world.t < 2 * world.fs:                   # the hand closes under RUN
        board.step()
    moved = [s.pulse_us for s in world.hand.servos]
    states = [p for t, p in link.frames() if t == P.T_STATE]
    assert len(states) > 40
    _command(link, enc, P.C_START_STREAM, bytes([32, 1, 0]))
    board.step()
    pulses = [s.pulse_us for s in world.hand.servos]
    world.set_gesture("open")                       # would open the hand under RUN
    t0 = world.t
    while world.t < t0 + world.fs:                  # the servos settle on the held pulses
        board.step()
    angles = list(world.angles)
    while world.t < t0 + 3 * world.fs:
        board.step()
    frames = link.frames()
    assert frames[0][0] == P.T_ACK and P.parse_reply(*frames[0])[0] == P.C_START_STREAM
    samples = [p for t, p in frames if t == P.T_SAMPLES]
    assert not [t for t, _ in frames if t == P.T_STATE]      # no classification by default
    # full rate, contiguous indices, nothing lost
    idx = [P.get_u32(p, 0) for p in samples]
    assert idx == list(range(0, 32 * len(samples), 32)) and 32 * len(samples) >= 3 * world.fs - 64
    # the hand did not move: same pulses, same physical angles, motors off
    assert [s.pulse_us for s in world.hand.servos] == pulses
    assert list(world.angles) == pytest.approx(angles, abs=0.5)
    assert all(m.duty == 0 for m in world.motors)
    assert moved == pulses                          # held where RUN left it
    # stop, then the board answers INFO in idle mode
    _command(link, enc, P.C_STOP_STREAM)
    _command(link, enc, P.C_GET_INFO)
    board.step()
    tail = link.frames()
    info = [p for t, p in tail if t == P.T_INFO][0]
    assert P.parse_info(info, 0, len(info))["mode"] == P.MODE_IDLE
    # and RUN again: the app gets windows again and the hand follows "open"
    _command(link, enc, P.C_SET_MODE, bytes([P.MODE_RUN, P.SF_STATE]))
    t1 = world.t
    while world.t < t1 + 2 * world.fs:
        board.step()
    assert len([t for t, _ in link.frames() if t == P.T_STATE]) > 40


def test_streaming_with_classification_reports_but_never_moves():
    from device.link.stream_mode import SF_CLASSIFY
    world, link, enc, board = _grasping_board()
    _command(link, enc, P.C_SET_MODE, bytes([P.MODE_RUN]))
    board.step()
    pulses = [s.pulse_us for s in world.hand.servos]
    link.frames()
    _command(link, enc, P.C_START_STREAM, bytes([32, 1, P.SF_STATE | SF_CLASSIFY]))
    while world.t < 3 * world.fs:
        board.step()
    frames = link.frames()
    states = [P.parse_state(p, 0, len(p)) for t, p in frames if t == P.T_STATE]
    assert len(states) > 60 and all(s["flags"] & 2 for s in states)
    assert all(s["decision"] == -1 for s in states)                              # not acted on
    assert [s.pulse_us for s in world.hand.servos] == pulses
    # the classes reported are the classifier's on exactly the streamed samples
    from device.dsp.pipeline import Classifier
    clf = Classifier(board.model)
    want = []
    for t, p in frames:
        if t == P.T_SAMPLES:
            n = P.check_samples(p, 0, len(p), 3)
            for k in range(n):
                clf.ring.push_frame([P.get_value(p, P.SAMPLE_HEADER, 3 * k + c, P.ENC_12) for c in range(3)])
                c = clf.step()
                if c >= 0:
                    want.append((c, clf.confidence))
    assert [(s["raw_class"], s["confidence"]) for s in states] == want


def test_board_refuses_other_versions_and_unknown_commands():
    from device.link.link_main import Board
    from hal_sim.hal import SimHAL
    link = Wire()
    board = Board(link, hal=SimHAL(World(seed=1)))
    enc = P.Encoder()
    enc.version = P.VERSION + 1
    _command(link, enc, P.C_GET_INFO)
    enc2 = P.Encoder()
    enc2.seq = 7
    _command(link, enc2, P.C_LOAD_WEIGHTS, b"xx")
    _command(link, enc2, P.C_START_STREAM, bytes([250, 1, 0]))     # 250 x 3 ch does not fit
    board.step()
    out = link.frames()
    naks = [P.parse_reply(t, p) for t, p in out if t == P.T_NAK]
    assert naks == [(P.C_GET_INFO, 0, P.ERR_VERSION, P.VERSION),
                    (P.C_LOAD_WEIGHTS, 7, P.ERR_UNSUPPORTED, P.VERSION),
                    (P.C_START_STREAM, 8, P.ERR_BAD_ARG, P.VERSION)]


# --- allocation-free device side under the real interpreter ---

_ALLOC_SCRIPT = r"""
import micropython
from array import array
from host import protocol as P
from device.ringbuf import RingBuffer
from device.link.hal_stream import StreamHAL
from device.link.stream_mode import StreamMode
from handfakes import FakeHAL
from linkwire import Wire

def value(k, c):
    return (k * 7 + c * 1000) & 4095

# desktop side, built before the lock: 12 blocks of FSR_IN + EMG_IN
enc = P.Encoder()
eb = memoryview(enc.buf)
data = bytearray(12 * 400)          # preallocated: growing a bytearray fragments a board's heap
nd = 0
for blk in range(12):
    n = P.put_counts(enc.buf, P.HEADER, [blk, 2 * blk, 3 * blk])
    k = enc.finish(P.C_FSR_IN, n)
    data[nd:nd + k] = eb[:k]
    nd += k
    length = P.put_samples_header(enc.buf, P.HEADER, blk * 64, 3, 64, P.ENC_12)
    for s in range(64):
        for c in range(3):
            P.put_value(enc.buf, P.HEADER + P.SAMPLE_HEADER, s * 3 + c, value(blk * 64 + s, c), P.ENC_12)
    k = enc.finish(P.C_EMG_IN, length)
    data[nd:nd + k] = eb[:k]
    nd += k
data = memoryview(data)[:nd]
link = Wire(script=data, cap=2000)  # output: 11 T_ACTUATORS frames
hal = StreamHAL(link)
ring = RingBuffer(3, 128, 64)
hal.start_emg(ring)
res = array('i', [0, 0, 0])
slink = Wire(cap=4000)              # output: 12 T_SAMPLES frames of 32 x 3 ENC_12
sm = StreamMode(FakeHAL(), slink, P.Encoder())
sm.start(32, 1, 0)
frame = array('H', [0, 0, 0])

def hil_steps():
    for i in range(10):
        hal.servo_pulse_us(i % 3, 1000 + i)
        hal.motor_duty(1, 100 * i)
        hal.poll()
        while ring.next_window() >= 0:
            res[0] += 1
    res[1] = hal.consumed

def stream_steps():
    k = 0
    for blk in range(6):
        for s in range(64):
            for c in range(3):
                frame[c] = value(k, c)
            sm.ring.push_frame(frame)
            k += 1
        res[2] += sm.poll()

hal.poll()                 # warm-up: first block outside the lock
micropython.heap_lock()
try:
    hil_steps()
    stream_steps()
finally:
    micropython.heap_unlock()
print(res[0], res[1], hal.fsr[0], hal.fsr[2], hal.ticks_us(), res[2])
print(link.hexout())
print(slink.hexout())
"""


@pytest.mark.mcu
def test_device_link_code_allocates_nothing_under_micropython():
    lines = run_micropython(_ALLOC_SCRIPT, extra_path=[STANDINS]).split("\n")
    windows, consumed, fsr0, fsr2, ticks, sent = map(int, lines[0].split())
    assert consumed == 11 * 64 and (fsr0, fsr2) == (10, 30) and ticks == 11 * 64 * 500
    assert windows == 10                 # windows end at 128, 192, ..., 704 samples
    assert sent == 12                    # 6 x 64 samples in frames of 32
    # what the StreamHAL sent: one ACTUATORS per poll, commands as given
    dec_frames = decode_frames(bytes.fromhex(lines[1]))
    acts = [P.parse_actuators(p, 0, len(p)) for t, p in dec_frames]
    assert len(acts) == 11 and acts[-1][0] == 10 * 64
    assert acts[-1][1] == {9 % 3: 1009} and acts[-1][2] == {1: 900}
    # what the stream mode sent: contiguous sample frames with the pushed counts
    k = 0
    for t, p in decode_frames(bytes.fromhex(lines[2])):
        assert t == P.T_SAMPLES and P.get_u32(p, 0) == k
        n = P.check_samples(p, 0, len(p), 3)
        vals = [P.get_value(p, P.SAMPLE_HEADER, j, P.ENC_12) for j in range(3 * n)]
        assert vals == [(s * 7 + c * 1000) & 4095 for s in range(k, k + n) for c in range(3)]
        k += n
    assert k == 6 * 64


_HIL_LOOP_SCRIPT = r"""
import micropython
from array import array
from device.link import frames as P, payloads as S      # what a board imports (not the desktop parsers)
from linkwire import Wire

enc = P.Encoder()
eb = memoryview(enc.buf)
data = bytearray(26 * 330)          # preallocated before the App's imports: a board's heap is small
nd = 0
seed = 1
for blk in range(26):                # the 48 steps below consume 25 blocks
    n = S.put_counts(enc.buf, P.HEADER, [100 * (blk % 5), 200, 300])
    k = enc.finish(P.C_FSR_IN, n)
    data[nd:nd + k] = eb[:k]
    nd += k
    length = S.put_samples_header(enc.buf, P.HEADER, blk * 64, 3, 64, S.ENC_12)
    for j in range(192):
        seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
        amp = 200 + 300 * ((blk // 8) % 3)
        S.put_value(enc.buf, P.HEADER + P.SAMPLE_HEADER, j, 2048 + (seed >> 12) % (2 * amp) - amp, S.ENC_12)
    k = enc.finish(P.C_EMG_IN, length)
    data[nd:nd + k] = eb[:k]
    nd += k
import gc
gc.collect()
from device.link.hal_stream import StreamHAL
from device.link.stream_mode import send_state
from device.app import App
link = Wire(script=memoryview(data)[:nd], keep=False)   # output only counted
hal = StreamHAL(link)
app = App(hal)
app.start()
res = array('i', [0, 0])
def steps(k):
    for i in range(k):
        if app.step():
            send_state(link, enc, app, 4, app.decision)
            res[0] += 1
steps(8)
micropython.heap_lock()
try:
    steps(40)
finally:
    micropython.heap_unlock()
print(res[0], app.windows, link.writes, hal.consumed)
"""


# Not from .py on the boards: compiling the App, the link and the stream mode
# from source takes ~90 KB of the 143 KB heap (a board runs them precompiled).
@pytest.mark.mcu(targets=mpy.UNIX + mpy.MPY_BOARDS)
def test_hil_device_loop_allocates_nothing_under_micropython():
    """App + StreamHAL + T_STATE, the device side of every HIL window, under heap_lock."""
    windows, app_windows, frames, consumed = map(int, run_micropython(_HIL_LOOP_SCRIPT, extra_path=[STANDINS]).split())
    assert windows == app_windows and windows >= 20
    assert consumed == 64 * (windows + 2)          # the first window needs two blocks
    assert frames == windows + consumed // 64     # one T_STATE per window, one T_ACTUATORS per block


def test_small_blocks_give_the_same_decisions():
    ref = bridge.run_in_process(World(seed=6), max_windows=150, block=16)
    _same(ref, bridge.run(World(seed=6), max_windows=150, block=16))


def test_malformed_hil_frame_ends_the_run_with_a_nak_and_the_board_goes_on():
    from device.link.link_main import Board
    link = Wire()
    board = Board(link)                       # no board HAL: the micropython-subprocess case
    enc = P.Encoder()
    _command(link, enc, P.C_SET_MODE, bytes([P.MODE_HIL]))
    length = P.put_samples_header(enc.buf, P.HEADER, 0, 2, 4, P.ENC_12)   # 2 channels, not 3
    link.feed(enc.buf[:enc.finish(P.C_EMG_IN, length)])
    _command(link, enc, P.C_GET_INFO)
    _command(link, enc, P.C_SIM_GESTURE, b"\xff\xfe")                      # not text
    board.step()                              # SET_MODE -> HIL run -> bad frame
    assert board.mode == P.MODE_IDLE and "2 channels, expected 3" in str(board.last_error)
    board.step()
    board.step()
    out = link.frames()
    kinds = [t for t, _ in out]
    assert kinds[0] == P.T_ACK and P.T_ACTUATORS in kinds and P.T_INFO in kinds
    naks = [P.parse_reply(t, p)[::2] for t, p in out if t == P.T_NAK]
    assert naks == [(P.C_EMG_IN, P.ERR_BAD_ARG), (P.C_SIM_GESTURE, P.ERR_BAD_ARG)]
