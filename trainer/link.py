"""Desktop end of the board link: pyserial port, framing from `host.protocol`.

    link = Link("/dev/ttyACM0")            # or any pyserial URL: "loop://", "socket://..."
    info = link.hello()                    # INFO, version checked (VersionError if not ours)
    link.start_stream()                    # raw samples at full rate, the hand held still
    for chunk in link.poll():              # SampleChunk(counter, counts [n, C] int)
        ...
    link.stop_stream(); link.close()

The frame format, CRC and sample packing are `host.protocol`'s (the same
file the board runs). The reader resynchronises after garbage or half
frames, never returns a frame that fails its CRC, and counts what was lost:
`stats()` gives frames lost (sequence gaps), samples lost (sample-index
gaps, each also listed in `gaps` as (samples received before it, samples
missing)), CRC errors and bytes skipped. Lost samples are never filled in:
each chunk carries the board's sample counter, so a gap shows as a jump.

A port that disappears (USB unplugged, pty closed) raises `LinkLost`; every
sample delivered before it stays delivered. While reading (`pump`), a
KEEPALIVE frame goes out whenever nothing was sent for KEEPALIVE_S: a board
whose host is silent for HOST_TIMEOUT_MS (2 s) while streaming ends the
stream and runs the hand again from where it is.
"""

import time

import numpy as np

from host import protocol as P
from host.protocol import ProtocolError, VersionError  # noqa: F401  (re-exported)

DEFAULT_BAUD = 921600       # ignored by USB CDC and ptys; matters for a plain UART
READ_TIMEOUT_S = 0.02       # one pyserial read waits at most this long
IDLE_FLUSH_S = 0.5          # a half frame older than this is given up (bytes counted as skipped)
REPLY_TIMEOUT_S = 2.0       # how long a command waits for its ACK/INFO
KEEPALIVE_S = 0.5           # the board gives a silent host up after 2 s (hand_config.HOST_TIMEOUT_MS)


class LinkError(RuntimeError):
    """The board did not answer, refused a command, or sent something invalid."""


class LinkLost(LinkError):
    """The port went away (unplugged, closed by the other end)."""


class SampleChunk:
    """`counts` int32 [n, C] raw ADC counts; `counter` the board's index of the
    first sample, unwrapped (0, 1, 2, ... since streaming started; a jump is a gap)."""

    __slots__ = ("counter", "counts")

    def __init__(self, counter, counts):
        self.counter = counter
        self.counts = counts


def open_port(port, baudrate=DEFAULT_BAUD, timeout=READ_TIMEOUT_S):
    """pyserial port for a device path or URL; LinkError naming it if it cannot be opened."""
    import serial
    try:
        return serial.serial_for_url(port, baudrate=baudrate, timeout=timeout)
    except (serial.SerialException, OSError, ValueError) as e:
        raise LinkError("cannot open port %s: %s" % (port, e)) from None


class Link:
    def __init__(self, port, baudrate=DEFAULT_BAUD, ser=None):
        self.port = port
        self.ser = ser if ser is not None else open_port(port, baudrate)
        self.enc = P.Encoder()
        self.dec = P.Decoder()
        self.info = None
        self.channels = None
        self._next = None           # unwrapped counter expected next
        self._expect_index = None   # protocol index (mod 2**30) expected next
        self.samples = 0            # samples delivered
        self.lost_samples = 0
        self.gaps = []              # (samples delivered before the gap, samples missing)
        self.restarts = 0           # sample index went backwards (board restarted streaming)
        self.states = []            # STATE frames seen (dicts), newest last
        self.replies = []           # ACK/NAK/INFO frames not yet claimed: (type, payload bytes)
        self.other = []             # any other frame: (type, payload bytes)
        self.pending = []           # sample chunks that arrived while waiting for a reply
        self._gate = None           # seq of a START_STREAM whose ACK has not arrived yet
        self.discarded = 0          # samples of an earlier stream, received before that ACK
        self._last_rx = time.monotonic()
        self._last_tx = time.monotonic()

    # --- bytes ---
    def _lost(self, e):
        return LinkLost("port %s: link lost (unplugged or closed by the board?): %s" % (self.port, e))

    def send(self, ftype, payload=b""):
        n = self.enc.frame(ftype, payload)
        try:
            self.ser.write(bytes(self.enc.buf[:n]))
            self.ser.flush()
            self._last_tx = time.monotonic()
        except Exception as e:
            if _is_serial_error(e):
                raise self._lost(e) from None
            raise

    def _read(self):
        try:
            waiting = self.ser.in_waiting
            data = self.ser.read(max(1, min(waiting, 65536)))
        except Exception as e:
            if _is_serial_error(e):
                raise self._lost(e) from None
            raise
        return data

    def pump(self, on_samples):
        """Read what the port has (waits up to READ_TIMEOUT_S), decode every
        complete frame; `on_samples(chunk)` gets each sample chunk. Returns the
        number of bytes read."""
        if time.monotonic() - self._last_tx > KEEPALIVE_S:
            self.send(P.C_KEEPALIVE)
        data = self._read()
        dec = self.dec
        now = time.monotonic()
        if data:
            self._last_rx = now
        elif now - self._last_rx > IDLE_FLUSH_S:
            while dec.flush():          # a half frame that will not complete
                self._drain(on_samples)
        i = 0
        while True:
            self._drain(on_samples)
            if i >= len(data):
                break
            i = dec.feed(data, i, len(data))
        return len(data)

    def _drain(self, on_samples):
        dec = self.dec
        while True:
            t = dec.poll()
            if t == P.NONE:
                return
            if t == P.BAD_VERSION:
                raise VersionError(P.version_message(dec.peer_version, "the board on %s" % self.port))
            b, pos, n = dec.buf, dec.pos, dec.length
            if t == P.T_SAMPLES:
                chunk = self._samples(b, pos, n)
                if chunk is not None:
                    on_samples(chunk)
            elif t == P.T_STATE:
                self.states.append(P.parse_state(b, pos, n))
                del self.states[:-1000]
            elif t in (P.T_ACK, P.T_NAK, P.T_INFO):
                if t == P.T_ACK and self._gate is not None and \
                        P.parse_reply(t, bytes(b[pos:pos + n]))[:2] == (P.C_START_STREAM, self._gate):
                    self._gate = None           # samples from here on belong to the new stream
                    self._expect_index = None
                self.replies.append((t, bytes(b[pos:pos + n])))
            else:
                self.other.append((t, bytes(b[pos:pos + n])))
                del self.other[:-1000]

    def _samples(self, b, pos, length):
        if self._gate is not None:
            self.discarded += b[pos + P.S_COUNT] if length > P.S_COUNT else 0
            return None
        try:
            n = P.check_samples(b, pos, length, self.channels or 0)
        except ProtocolError as e:
            raise LinkError("port %s: %s" % (self.port, e)) from None
        c = b[pos + P.S_CHANNELS]
        enc = b[pos + P.S_ENC]
        index = P.get_u32(b, pos)
        if self._expect_index is None:
            self._next = index
        else:
            gap = P.sample_gap(index, self._expect_index)
            if gap > 0:
                self.lost_samples += gap
                self.gaps.append((self.samples, gap))
                self._next += gap
            elif gap < 0:
                self.restarts += 1
                self.gaps.append((self.samples, 0))
                self._next += 1             # keep the counter moving: a restart is a gap too
        self._expect_index = (index + n) & P.INDEX_MASK
        data = pos + P.SAMPLE_HEADER
        vals = [P.get_value(b, data, j, enc) for j in range(c * n)]
        counts = np.asarray(vals, dtype=np.int32).reshape(n, c)
        chunk = SampleChunk(self._next, counts)
        self._next += n
        self.samples += n
        return chunk

    # --- commands ---
    def request(self, cmd, payload=b"", timeout=REPLY_TIMEOUT_S, on_samples=None):
        """Send `cmd`, wait for its ACK (-> value) or INFO (-> payload bytes);
        NAK -> LinkError naming the error. Samples arriving meanwhile go to
        `on_samples` (or are kept in `pending`)."""
        seq = self.enc.seq
        self.send(cmd, payload)
        sink = on_samples or self.pending.append
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            self.pump(sink)
            for k, (t, p) in enumerate(self.replies):
                if t == P.T_INFO:
                    if cmd == P.C_GET_INFO:
                        del self.replies[k]
                        return p
                    continue
                try:
                    rcmd, rseq, value, peer = P.parse_reply(t, p)
                except ProtocolError as e:
                    raise LinkError("port %s: %s" % (self.port, e)) from None
                if rcmd != cmd or rseq != seq:
                    continue
                del self.replies[k]
                if t == P.T_ACK:
                    return value
                if value == P.ERR_VERSION:
                    raise VersionError(P.version_message(peer, "the board on %s" % self.port))
                raise LinkError("port %s: board refused %s: %s (code %d)"
                                % (self.port, P.TYPE_NAMES.get(cmd, cmd),
                                   P.ERR_NAMES.get(value, "error"), value))
        raise LinkError("port %s: no reply to %s within %.1f s (is a myohand board there, "
                        "running the link firmware?)" % (self.port, P.TYPE_NAMES.get(cmd, cmd), timeout))

    def hello(self, timeout=REPLY_TIMEOUT_S, tries=3):
        """GET_INFO -> dict (see `host.protocol.parse_info`); checks the version.
        A board whose application did not start (IF_BOOT_ERROR) raises
        LinkError with the board's own error text."""
        last = None
        for _ in range(tries):
            try:
                p = self.request(P.C_GET_INFO, timeout=timeout / tries)
                break
            except LinkLost:
                raise
            except VersionError:
                raise
            except LinkError as e:
                last = e
        else:
            raise last
        info = P.parse_info(p, 0, len(p))
        if info["version"] != P.VERSION:
            raise VersionError(P.version_message(info["version"], "the board on %s" % self.port))
        if info["flags"] & P.IF_BOOT_ERROR:
            raise LinkError("the board on %s did not start: %s (fix its weights/configuration and reset it)"
                            % (self.port, info.get("error") or "no reason given"))
        self.info = info
        self.channels = info["channels"]
        return info

    def start_stream(self, samples_per_packet=32, decim=1, state=False, classify=False):
        """Board -> MODE_STREAM; returns the index its first sample will carry.
        `state`: a T_STATE frame per classified window; `classify`: the board
        keeps classifying the streamed samples (reported, never acted on)."""
        payload = bytes([samples_per_packet, decim,
                         (P.SF_STATE if state else 0) | (P.SF_CLASSIFY if classify else 0)])
        self._gate = self.enc.seq
        del self.pending[:]
        try:
            return self.request(P.C_START_STREAM, payload)
        finally:
            self._gate = None

    def stop_stream(self):
        return self.request(P.C_STOP_STREAM)

    def set_mode(self, mode):
        return self.request(P.C_SET_MODE, bytes([mode]))

    def sim_gesture(self, name):
        """Tell a simulated board which gesture its subject makes now (no reply;
        a real board ignores it)."""
        self.send(P.C_SIM_GESTURE, name.encode("ascii"))

    def poll(self):
        """Sample chunks that arrived (reads for up to READ_TIMEOUT_S)."""
        out = self.pending[:]
        del self.pending[:]
        self.pump(out.append)
        return out

    def stats(self):
        d = self.dec
        return {"frames": d.frames, "lost_frames": d.lost, "duplicate_frames": d.dups,
                "crc_errors": d.crc_errors, "bad_headers": d.bad_headers,
                "bytes_skipped": d.skipped, "samples": self.samples,
                "lost_samples": self.lost_samples, "gaps": len(self.gaps),
                "restarts": self.restarts}

    def close(self):
        try:
            self.ser.close()
        except Exception:
            pass


def _is_serial_error(e):
    try:
        import serial
        if isinstance(e, serial.SerialException):
            return True
    except ImportError:
        pass
    return isinstance(e, OSError)
