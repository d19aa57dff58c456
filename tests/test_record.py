"""`trainer record` over a simulated board on a pty (hal_sim/board_pty.py),
the desktop link (trainer/link.py), and `trainer fit` on the result."""

import os
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from host import protocol as P
from trainer import link as L
from trainer.record import Session, make_plan
from host.recording import load_recording
from linkwire import PySerial, Wire

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV = dict(os.environ, PYTHONUNBUFFERED="1")
CLASSES = ("rest", "open", "grasp", "wrist_cw", "wrist_ccw")


def start_board(*extra, module=("-m", "hal_sim", "--board-pty")):
    proc = subprocess.Popen([sys.executable, *module, *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=ENV)
    r, _, _ = select.select([proc.stdout], [], [], 60)
    if not r:
        proc.kill()
        raise AssertionError("board_pty printed no pty path within 60 s")
    path = proc.stdout.readline().strip()
    assert path.startswith("/dev/"), path
    return proc, path


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def record_cmd(port, out, *extra):
    return [sys.executable, "-m", "trainer.cli", "record", "--port", port, "--out", str(out),
            "--quiet", *extra]


def wait_for_line(proc, text, timeout=60):
    """Read the recorder's stdout until a line containing `text`; returns lines
    read. Reads the pipe's bytes itself (os.read), so no line waits unseen in a
    file object's buffer while select() says the pipe is empty (lines would
    then be seen late, and a Ctrl-C meant mid-session could land after it)."""
    fd = proc.stdout.fileno()
    buf, lines = b"", []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            lines.append(line.decode(errors="replace") + "\n")
            if text in lines[-1]:
                return lines
        r, _, _ = select.select([fd], [], [], 0.5)
        if r:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            buf += chunk
    raise AssertionError("no line with %r from the recorder; got:\n%s" % (text, "".join(lines)))


def test_record_over_pty_then_fit(tmp_path):
    board, pty = start_board("--speed", "10", "--subject", "legacy1")   # the clean pre-calibration subject: labels, not realism
    out = tmp_path / "rec"
    try:
        proc = subprocess.run(record_cmd(pty, out, "--reps", "2", "--seconds", "2"), cwd=ROOT,
                              env=ENV, capture_output=True, text=True, timeout=180)
    finally:
        stop(board)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 lost (sequence gaps)" in proc.stdout and "0 lost in 0 gaps" in proc.stdout
    assert proc.stdout.count(">>> ") == 8            # 4 gestures x 2 repetitions prompted
    # 2 of the 4 gestures of a repetition follow the one before directly (host.prompts)
    assert proc.stdout.count("then change directly to") == 4
    rec = load_recording(out)
    # 2 x (2 x 2 s rest + 4 x 2 s gesture) + 2 s final rest, at 2000 Hz
    assert rec.n_samples == 26 * 2000 and rec.fs == 2000 and rec.class_names == CLASSES
    assert len(rec.gaps()) == 0 and (rec.emg.max() <= 4095)
    assert list(rec.segment_lengths) == [4000] * 13
    assert list(rec.segment_repetition) == [0] * 6 + [1] * 7
    seg_labels = [int(rec.labels[s]) for s in rec.segment_starts]
    # a fixed shuffle per repetition (trainer.record.make_plan), so the direct changes differ
    assert seg_labels == [0, 1, 3, 0, 4, 2] + [0, 4, 3, 0, 2, 1] + [0]
    for s, n in zip(rec.segment_starts, rec.segment_lengths):
        assert len(set(rec.labels[s:s + n].tolist())) == 1
    # the simulated subject followed the prompts: gestures are louder than rest
    act = [np.abs(rec.emg[s:s + n] - rec.emg[s:s + n].mean(0)).mean()
           for s, n in zip(rec.segment_starts, rec.segment_lengths)]
    assert min(a for a, g in zip(act, seg_labels) if g) > 1.5 * max(a for a, g in zip(act, seg_labels) if not g)

    from trainer.fit import run_fit
    res = run_fit([str(out)], out=str(tmp_path / "w.py"), max_epochs=60)
    assert os.path.isfile(tmp_path / "w.py")
    assert res["class_names"] == list(CLASSES)
    assert res["validation_accuracy_device"] > 0.9       # labels match what the EMG shows


def test_gaps_are_reported_and_never_filled(tmp_path):
    board, pty = start_board("--speed", "10", "--drop-every", "25",
                             module=("-m", "hal_sim.board_pty"))
    out = tmp_path / "gappy.npz"
    try:
        proc = subprocess.run(record_cmd(pty, out, "--reps", "1", "--seconds", "1", "--rest-seconds",
                                         "0.5", "--gestures", "open,grasp"),
                              cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    finally:
        stop(board)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rec = load_recording(out)
    gaps = rec.gaps()
    lost = int(((rec.sample_counter[gaps].astype(np.int64) - rec.sample_counter[gaps - 1]) - 1).sum())
    assert len(gaps) >= 5 and lost == 32 * len(gaps)         # whole frames of 32 samples
    assert rec.n_samples + lost == 6000       # board time: rest 0.5, open 1, grasp 1 (direct), rest 0.5 s
    # the link counts every dropped frame it saw, also those after the session's last sample
    # (still streaming until STOP_STREAM is answered): at least the session's gaps
    seq_lost = int(proc.stdout.split(" lost (sequence gaps)")[0].rsplit(" ", 1)[1])
    assert seq_lost >= len(gaps)
    assert "%d samples received, %d lost in %d gaps" % (rec.n_samples, lost, len(gaps)) in proc.stdout
    assert proc.stdout.count("  gap: 32 samples missing") == min(10, len(gaps))
    assert rec.class_names == ("rest", "open", "grasp")


def _sigint_default():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_keeps_what_was_recorded(tmp_path):
    board, pty = start_board("--speed", "2")
    out = tmp_path / "partial.npz"
    try:
        # 6 repetitions (about 80 s of session): the Ctrl-C lands mid-session however
        # slowly a loaded machine runs the board
        # the recorder as a terminal starts it: Ctrl-C not ignored (a job started in the
        # background of a script inherits SIGINT ignored, and Python then keeps it so)
        proc = subprocess.Popen(record_cmd(pty, out, "--reps", "6", "--seconds", "2"), cwd=ROOT,
                                env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_sigint_default)
        wait_for_line(proc, ">>> OPEN")
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        stop(board)
    assert proc.returncode == 130, stdout + stderr
    assert "interrupted (Ctrl-C)" in stdout and "saved" in stdout
    rec = load_recording(out)
    assert 2 * 2000 < rec.n_samples < 28 * 2000
    assert 0 <= int(rec.labels[-1]) < len(CLASSES) and len(rec.gaps()) == 0
    assert sum(rec.segment_lengths) == rec.n_samples           # last segment cut short, kept


def test_unplugged_board_is_reported_and_data_kept(tmp_path):
    board, pty = start_board("--speed", "2")
    out = tmp_path / "unplugged.npz"
    try:
        proc = subprocess.Popen(record_cmd(pty, out, "--reps", "6", "--seconds", "2"), cwd=ROOT,
                                env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for_line(proc, ">>> OPEN")
        time.sleep(1.0)
        board.kill()                                            # the pty disappears
        board.wait()
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        stop(board)
    assert proc.returncode == 1, stdout + stderr
    assert "link lost" in stdout and "saved" in stdout
    rec = load_recording(out)
    assert 2 * 2000 < rec.n_samples < 28 * 2000


def test_bad_gesture_for_the_simulated_board(tmp_path):
    board, pty = start_board("--speed", "4")
    try:
        proc = subprocess.run(record_cmd(pty, tmp_path / "x.npz", "--gestures", "open,salute"),
                              cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    finally:
        stop(board)
    assert proc.returncode == 2
    assert "cannot perform salute" in proc.stderr
    assert not os.path.exists(tmp_path / "x.npz")


def test_no_board_on_the_port(tmp_path):
    proc = subprocess.run(record_cmd("/dev/no-such-tty", tmp_path / "x.npz"), cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "cannot open port /dev/no-such-tty" in proc.stderr


# --- the session bookkeeping ---

def test_session_splits_chunks_into_segments_and_skips_lost_time():
    plan = make_plan(["open"], 2, 0.01, 0.005, 2000, ["rest", "open"])   # 10 / 20 samples
    assert [(s.name, s.rep, s.n) for s in plan] == [("rest", 0, 10), ("open", 0, 20),
                                                     ("rest", 1, 10), ("open", 1, 20), ("rest", 1, 10)]
    prompts = []
    s = Session(plan, 2000, 3, on_segment=lambda seg, i: prompts.append(i))
    x = np.arange(3 * 100).reshape(100, 3) % 4096
    s.feed(0, x[:25])
    s.feed(30, x[30:60])          # samples 25..29 lost: time passes, no rows
    s.feed(60, x[60:])
    assert s.done and prompts == [0, 1, 2, 3, 4]
    rec = s.recording(["rest", "open"], 0, 4095)
    assert rec.n_samples == 65 and list(rec.gaps()) == [25]
    assert (rec.emg == x[np.r_[0:25, 30:70]]).all()
    assert list(rec.segment_starts) == [0, 10, 25, 35, 55]
    assert list(rec.segment_lengths) == [10, 15, 10, 20, 10]       # open rep 0 lost 5 samples
    assert list(rec.labels[:12]) == [0] * 10 + [1] * 2
    assert s.gaps == [(25, 5, 1)]


# --- the desktop link on a fake port ---

def fake_serial(rx=b"", fail_empty=False):
    """A desktop port: what the board sends is `rx`, read in odd chunks
    (frames split across reads); `fail_empty`: a read with nothing there fails."""
    return PySerial(Wire(script=bytes(rx)), chunk=37, fail_empty=fail_empty)


def _samples_frame(enc, index, n=32, value=100):
    length = P.put_samples_header(enc.buf, P.HEADER, index, 3, n, P.ENC_12)
    for j in range(3 * n):
        P.put_value(enc.buf, P.HEADER + P.SAMPLE_HEADER, j, (value + index * 3 + j) & 4095, P.ENC_12)
    return bytes(enc.buf[:enc.finish(P.T_SAMPLES, length)])


def test_link_counts_sample_gaps_and_resyncs():
    enc = P.Encoder()
    stream = bytearray()
    for k in range(10):
        f = _samples_frame(enc, 32 * k)
        if k == 4:
            continue                            # lost frame
        if k == 6:
            stream += b"\x00\xa5\x5a\x01garbage" + f[:20]   # garbage, half a frame, then the rest lost
            continue
        stream += f
    ser = fake_serial(stream)
    link = L.Link("fake", ser=ser)
    link.channels = 3
    chunks = []
    for _ in range(50):
        chunks += link.poll()
    st = link.stats()
    assert [c.counter for c in chunks] == [0, 32, 64, 96, 160, 224, 256, 288]
    assert all(len(c.counts) == 32 for c in chunks)
    first = chunks[4]                           # sample index 160: values as encoded
    assert first.counts.ravel().tolist() == [(100 + 160 * 3 + j) & 4095 for j in range(96)]
    assert (st["lost_samples"], st["gaps"], st["lost_frames"]) == (64, 2, 2)
    assert st["bytes_skipped"] > 0 and st["samples"] == 8 * 32
    assert link.gaps == [(128, 32), (160, 32)]       # (samples delivered before, samples missing)


def test_link_version_mismatch_is_a_clear_error():
    board = P.Encoder()
    board.version = P.VERSION + 1
    info = P.info_payload(3, 2000, 0, 4095, 3, 3, 0, 0, 128, 64, "future", ("rest",))
    ser = fake_serial(bytes(board.buf[:board.frame(P.T_INFO, info)]))
    link = L.Link("/dev/ttyFAKE", ser=ser)
    with pytest.raises(P.VersionError) as e:
        link.hello(timeout=1.0)
    msg = str(e.value)
    assert "/dev/ttyFAKE" in msg and "v%d" % (P.VERSION + 1) in msg and "v%d" % P.VERSION in msg
    # and a board that NAKs our version
    nak = bytes([P.C_GET_INFO, 0, 0, P.ERR_VERSION, P.VERSION + 3])
    ser = fake_serial()
    e2 = P.Encoder()
    ser.w.feed(e2.buf[:e2.frame(P.T_NAK, nak)])
    with pytest.raises(P.VersionError, match="v%d" % (P.VERSION + 3)):
        L.Link("/dev/ttyFAKE", ser=ser).hello(timeout=1.0)


def test_nak_error_codes_are_distinct_and_unsupported_is_not_a_version_error():
    codes = {n: getattr(P, n) for n in dir(P) if n.startswith("ERR_") and n != "ERR_NAMES"}
    assert len(set(codes.values())) == len(codes), codes        # one meaning per code
    assert set(P.ERR_NAMES) == set(codes.values())
    # a board that refuses LOAD_WEIGHTS (ERR_UNSUPPORTED) speaks our version
    nak = bytes([P.C_LOAD_WEIGHTS, 0, 0, P.ERR_UNSUPPORTED, P.VERSION])
    e = P.Encoder()
    ser = fake_serial(bytes(e.buf[:e.frame(P.T_NAK, nak)]))
    with pytest.raises(L.LinkError, match="unsupported command") as err:
        L.Link("/dev/ttyFAKE", ser=ser).request(P.C_LOAD_WEIGHTS, timeout=1.0)
    assert not isinstance(err.value, P.VersionError)


def test_link_drops_samples_of_an_old_stream_until_the_ack():
    enc = P.Encoder()
    rx = bytearray()
    for k in range(3):
        rx += _samples_frame(enc, 5000 + 32 * k)           # still in flight from before
    ack = bytearray(7)
    ack[0] = P.C_START_STREAM                              # the link's START_STREAM has seq 0
    rx += enc.buf[:enc.frame(P.T_ACK, ack)]
    for k in range(2):
        rx += _samples_frame(enc, 32 * k)
    link = L.Link("fake", ser=fake_serial(rx))
    link.channels = 3
    assert link.start_stream() == 0
    chunks = [c for _ in range(10) for c in link.poll()]
    assert [c.counter for c in chunks][:2] == [0, 32] and len(chunks) == 2
    assert link.discarded == 96 and link.stats()["lost_samples"] == 0


def test_link_lost_port_raises_link_lost():
    link = L.Link("/dev/ttyGONE", ser=fake_serial(fail_empty=True))
    with pytest.raises(L.LinkLost, match="/dev/ttyGONE: link lost"):
        link.poll()
