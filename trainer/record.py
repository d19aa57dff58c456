"""`trainer record --port PORT`: a guided recording session from a board.

    trainer record --port /dev/ttyACM0 --reps 5 --seconds 3 --out day1.npz
    trainer record --port /dev/pts/5 --reps 2 --seconds 2 --out /tmp/rec   # python -m hal_sim --board-pty
    trainer record --port /dev/ttyACM0 --protocol refit --out today.npz   # 29 s, for `trainer refit`

Like the screen-guided training of research toolkits: the board streams raw
EMG (`device.link.stream_mode`, the hand held still) while the screen prompts each
gesture in turn: for every repetition, every gesture once for `--seconds`;
`--direct N` of them (default `host.prompts.DIRECT`, at most one fewer than
the gestures) follow the gesture before directly ("then change directly to
X"), the others come after REST for `--rest-seconds` (with a countdown to the
next gesture); a final rest closes the session. The gesture order is shuffled
per repetition (the same shuffle every session), so the direct changes differ;
`--direct 0` prompts rest before every gesture in the same order every
repetition (the protocol before direct changes were prompted; recordings of
either kind load and fit alike). A progress bar
(tqdm) runs over the whole session. Timing follows the board's samples, not
the desktop clock, so a segment is exactly `seconds * fs` samples of board
time; every sample is labelled with the prompt it arrived under (the user's
reaction time lands in the first few hundred ms of each segment, which
`trainer fit` trims). Each prompted segment is one recording segment whose
repetition is the cycle index, so `trainer fit` validates on the last cycle.

Prompts also go to the board as C_SIM_GESTURE: a simulated board
(`python -m hal_sim --board-pty`, INFO flag IF_SIMULATED) gets all of them
when streaming starts, each as "name@index" with the stream sample index
where its segment starts, so its subject performs the prompted gesture at
exactly the labelled samples whatever the load on the desktop; a real board
ignores the command.

Lost frames are never filled in: the recording's `sample_counter` jumps over
them (so no window straddles a gap) and the report lists every gap. The file
is written atomically (`trainer.recording.save_recording`). Ctrl-C, or a port
that goes away mid-session, keeps and saves everything recorded so far (the
last segment is cut short) and exits 130 (Ctrl-C) or 1 (link lost).
"""

import datetime
import sys
import time

import numpy as np

from device import config
from host import protocol as P
from host import prompts
from host.recording import COUNTER_MOD, Recording, save_recording

REST = config.CLASS_NAMES[config.REST]
SAMPLES_PER_FRAME = 32          # see the bandwidth budget in host/protocol.py
COUNTDOWN_S = 3                 # the rest before a gesture counts down its last seconds
EXIT_OK, EXIT_LINK, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class RecordError(Exception):
    """Bad options or a board that cannot be recorded from (message says which)."""


class Segment:
    __slots__ = ("name", "label", "rep", "n", "start", "rows", "filled")

    def __init__(self, name, label, rep, n):
        self.name, self.label, self.rep, self.n = name, label, rep, n
        self.start = 0      # first row of the recording in this segment
        self.rows = 0       # rows received in it
        self.filled = 0     # board samples elapsed in it (rows + lost samples)


def make_plan(gestures, reps, seconds, rest_seconds, fs, class_names, direct=0):
    """Segments of a session: per repetition, the gestures (in a fixed shuffle
    per repetition when `direct` > 0) cut into chains (`host.prompts.chains`):
    rest, then the chain's gestures one after the other; then a final rest.
    Sample counts are whole samples of `fs`."""
    n = int(round(seconds * fs))
    nr = int(round(rest_seconds * fs))
    rest = class_names.index(REST)
    plan = []
    for r in range(reps):
        order = list(gestures)
        if direct:          # a fixed shuffle per repetition, so the direct changes differ
            order = [gestures[i] for i in np.random.default_rng([0x7EC, r]).permutation(len(gestures))]
        for chain in prompts.chains(order, direct):
            if nr:
                plan.append(Segment(REST, rest, r, nr))
            for g in chain:
                plan.append(Segment(g, class_names.index(g), r, n))
    if nr:
        plan.append(Segment(REST, rest, reps - 1, nr))
    return plan


class Session:
    """Accumulates sample chunks into the plan's segments; `on_segment(seg, i)`
    is called when segment i starts (prompt it)."""

    def __init__(self, plan, fs, channels, on_segment=None):
        self.plan = plan
        self.fs = fs
        self.channels = channels
        self.on_segment = on_segment
        self.i = 0
        self.rows = 0
        self.emg = []
        self.labels = []
        self.counters = []
        self.next_counter = None
        self.gaps = []              # (row, samples lost, segment index)
        self.total = sum(s.n for s in plan)
        self.elapsed = 0            # board samples since the start (rows + lost)
        self._started = False

    @property
    def done(self):
        return self.i >= len(self.plan)

    def begin(self):
        if not self._started and not self.done:
            self._started = True
            self._enter()

    def _enter(self):
        seg = self.plan[self.i]
        seg.start = self.rows
        if self.on_segment is not None:
            self.on_segment(seg, self.i)

    def _advance(self):
        self.i += 1
        if not self.done:
            self._enter()

    def _skip(self, k):
        """k board samples were lost: time passes, no rows."""
        while k > 0 and not self.done:
            seg = self.plan[self.i]
            take = min(k, seg.n - seg.filled)
            seg.filled += take
            self.elapsed += take
            k -= take
            if seg.filled == seg.n:
                self._advance()

    def feed(self, counter, counts):
        """Add a chunk: `counts` [n, C] whose first sample has board counter `counter`."""
        self.begin()
        if self.next_counter is not None and counter != self.next_counter:
            lost = counter - self.next_counter
            self.gaps.append((self.rows, lost, self.i))
            if lost > 0:
                self._skip(lost)
        self.next_counter = counter + len(counts)
        pos = 0
        n = len(counts)
        while pos < n and not self.done:
            seg = self.plan[self.i]
            take = min(n - pos, seg.n - seg.filled)
            self.emg.append(counts[pos:pos + take])
            self.labels.append(np.full(take, seg.label, dtype=np.int8))
            self.counters.append(np.arange(counter + pos, counter + pos + take, dtype=np.int64))
            seg.filled += take
            seg.rows += take
            self.rows += take
            self.elapsed += take
            pos += take
            if seg.filled == seg.n:
                self._advance()
        return pos                  # rows used (the rest arrived after the session ended)

    def recording(self, class_names, adc_min, adc_max, **kw):
        """The Recording of what was received (None if nothing)."""
        if not self.rows:
            return None
        segs = [s for s in self.plan if s.rows > 0]
        emg = np.concatenate(self.emg).astype(np.int64)
        bits = max(1, int(adc_max - adc_min).bit_length())
        return Recording(emg, self.fs, np.concatenate(self.labels), path=kw.pop("path", None),
                         segment_starts=[s.start for s in segs],
                         segment_lengths=[s.rows for s in segs],
                         segment_repetition=[s.rep for s in segs],
                         class_names=class_names, adc_bits=bits, adc_min=adc_min, adc_max=adc_max,
                         sample_counter=np.concatenate(self.counters) % COUNTER_MOD, **kw)


class Screen:
    """Prompts (stdout) and one tqdm progress bar over the session (stderr)."""

    def __init__(self, session, reps, quiet=False, out=sys.stdout):
        self.session = session
        self.reps = reps
        self.out = out
        self.bar = None
        self._desc = None
        if not quiet:
            from tqdm import tqdm
            self.bar = tqdm(total=round(session.total / session.fs, 2), unit="s", leave=True,
                            bar_format="{desc} |{bar}| {n:.1f}/{total:.1f} s", file=sys.stderr)
        self._shown = 0.0

    def say(self, text):
        if self.bar is not None:
            self.bar.write(text, file=self.out)
        else:
            print(text, file=self.out, flush=True)

    def prompt(self, seg, i):
        plan = self.session.plan
        sec = seg.n / self.session.fs
        if seg.name == REST:
            nxt = plan[i + 1].name if i + 1 < len(plan) else None
            self.say("[rep %d/%d] rest %.1f s%s" % (seg.rep + 1, self.reps, sec,
                                                     " -- next: %s" % nxt.upper() if nxt else " (last)"))
        else:
            nxt = plan[i + 1].name if i + 1 < len(plan) else REST
            self.say("[rep %d/%d] >>> %s <<< hold for %.1f s%s" % (
                seg.rep + 1, self.reps, seg.name.upper(), sec,
                "" if nxt == REST else ", then change directly to %s (no rest)" % nxt.upper()))

    def update(self):
        s = self.session
        if self.bar is None:
            return
        if not s.done:
            seg = s.plan[s.i]
            left = (seg.n - seg.filled) / s.fs
            if seg.name == REST:
                nxt = s.plan[s.i + 1].name if s.i + 1 < len(s.plan) else None
                if nxt and left <= COUNTDOWN_S:
                    desc = "rest   %s in %d" % (nxt.upper(), int(left) + 1)
                else:
                    desc = "rest   %s" % ("next " + nxt.upper() if nxt else "last")
            else:
                nxt = s.plan[s.i + 1].name if s.i + 1 < len(s.plan) else REST
                desc = "%-6s %.0f s left%s" % (seg.name.upper(), left + 0.49,
                                               "" if nxt == REST else ", then " + nxt.upper())
            if desc != self._desc:
                self._desc = desc
                self.bar.set_description_str(desc, refresh=False)
        t = round(s.elapsed / s.fs, 2)
        if t > self._shown:
            self.bar.update(t - self._shown)
            self._shown = t

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _protocol(args):
    """Fill --reps/--seconds/--rest-seconds not given from --protocol (`host.prompts.PROTOCOLS`)."""
    reps, seconds, rest = prompts.PROTOCOLS[getattr(args, "protocol", None) or prompts.PROTOCOL]
    if args.reps is None:
        args.reps = reps
    if args.seconds is None:
        args.seconds = seconds
    if args.rest_seconds is None and rest is not None:
        args.rest_seconds = rest


def _check_args(args):
    """Every option checked before the port is opened (RecordError naming it)."""
    from host import checks
    _protocol(args)
    try:
        checks.at_least(args.reps, 1, "--reps")
        checks.positive(args.seconds, "--seconds")
        checks.int_range(args.samples_per_frame, 1, 255, "--samples-per-frame")
        checks.at_least(args.rest_seconds, 0, "--rest-seconds")
        checks.positive(args.baud, "--baud")
        checks.out_file(args.out, "--out", force=args.force)
        if not args.port:
            checks.fail("--port is empty (e.g. /dev/ttyACM0, COM3, or a pty of hal_sim --board-pty)")
        if getattr(args, "direct", None) is not None:
            checks.at_least(args.direct, 0, "--direct")
    except checks.UsageError as e:
        raise RecordError(str(e)) from None
    if args.gestures is not None:
        names = _gesture_list(args.gestures)
        try:
            prompts.direct_count(len(names), getattr(args, "direct", None))
        except ValueError as e:
            raise RecordError("--direct: %s" % e) from None


def _gesture_list(text):
    names = [g.strip() for g in text.split(",")]
    if not text.strip() or any(not g for g in names):
        raise RecordError("--gestures %r: give comma-separated gesture names, e.g. open,grasp" % text)
    if REST in names:
        raise RecordError("--gestures must not list %r: rest is recorded between gestures" % REST)
    if len(set(names)) != len(names):
        raise RecordError("--gestures lists a gesture twice: %s" % ",".join(names))
    return names


def _gestures(args, info):
    board = [c for c in info["class_names"] if c != REST]
    names = _gesture_list(args.gestures) if args.gestures else board
    if not names:
        raise RecordError("no gestures to prompt (the board names none; give --gestures)")
    if info["flags"] & P.IF_SIMULATED:
        unknown = [g for g in names if g not in board]
        if unknown:
            raise RecordError("the simulated board knows %s; it cannot perform %s"
                              % (", ".join(board), ", ".join(unknown)))
    return names


def _gap_report(session, link, fs):
    st = link.stats()
    lines = ["link: %d frames, %d lost (sequence gaps), %d CRC errors, %d bytes skipped; "
             "%d samples received, %d lost in %d gaps"
             % (st["frames"], st["lost_frames"], st["crc_errors"], st["bytes_skipped"],
                session.rows, sum(k for _, k, _ in session.gaps if k > 0), len(session.gaps))]
    for row, lost, i in session.gaps[:10]:
        where = session.plan[min(i, len(session.plan) - 1)]
        lines.append("  gap: %d samples missing after %.3f s (during %s, rep %d)"
                     % (lost, row / fs, where.name, where.rep + 1))
    if len(session.gaps) > 10:
        lines.append("  ... %d more gaps" % (len(session.gaps) - 10))
    return lines


def schedule_prompts(link, plan, first):
    """Tell a simulated board every prompt ahead, as "name@index" (the stream
    sample index where its segment starts), so the subject follows the
    prompts by board sample time, however late the desktop reads."""
    at = first
    for seg in plan:
        link.sim_gesture("%s@%d" % (seg.name, at))
        at += seg.n


def run_record(args, out=sys.stdout):
    """The session; returns the exit status (see the module docstring)."""
    from trainer.link import Link, LinkError, LinkLost, VersionError
    _check_args(args)
    try:
        link = Link(args.port, args.baud)
        info = link.hello()
    except VersionError as e:
        raise RecordError(str(e)) from None
    except LinkError as e:
        raise RecordError(str(e)) from None
    fs = info["fs"]
    rest_s = args.seconds if args.rest_seconds is None else args.rest_seconds
    gestures = _gestures(args, info)
    class_names = [REST] + gestures
    try:
        direct = prompts.direct_count(len(gestures), getattr(args, "direct", None))
    except ValueError as e:
        raise RecordError("--direct: %s" % e) from None
    plan = make_plan(gestures, args.reps, args.seconds, rest_s, fs, class_names, direct)
    print("board on %s: %s, protocol v%d, %d channels at %d Hz, ADC %d..%d%s"
          % (args.port, info["firmware"], info["version"], info["channels"], fs, info["adc_min"],
             info["adc_max"], " (simulated)" if info["flags"] & P.IF_SIMULATED else ""), file=out)
    print("session: %d repetitions of %s, %.1f s each, %.1f s rest between, %d direct changes "
          "per repetition; %.0f s in all"
          % (args.reps, ", ".join(gestures), args.seconds, rest_s, direct, sum(s.n for s in plan) / fs),
          file=out)
    session = Session(plan, fs, info["channels"])
    screen = Screen(session, args.reps, quiet=args.quiet, out=out)

    simulated = bool(info["flags"] & P.IF_SIMULATED)

    def on_segment(seg, i):
        screen.prompt(seg, i)
        if not simulated:
            link.sim_gesture(seg.name)      # a real board ignores it

    session.on_segment = on_segment
    status = EXIT_OK
    reason = "complete"
    t0 = time.monotonic()
    try:
        first = link.start_stream(args.samples_per_frame)
        if simulated:
            schedule_prompts(link, plan, first)
        session.begin()
        while not session.done:
            for chunk in link.poll():
                session.feed(chunk.counter, chunk.counts)
                if session.done:
                    break
            screen.update()
    except KeyboardInterrupt:
        status, reason = EXIT_INTERRUPTED, "interrupted (Ctrl-C)"
    except LinkLost as e:
        status, reason = EXIT_LINK, str(e)
    except LinkError as e:
        status, reason = EXIT_LINK, str(e)
    finally:
        screen.update()
        screen.close()
    if status != EXIT_LINK:
        try:
            link.sim_gesture(REST)
            link.stop_stream()
        except (LinkError, KeyboardInterrupt):
            pass
    link.close()
    if status != EXIT_OK:
        print("session %s after %.1f s of board time" % (reason, session.elapsed / fs), file=out)
    for line in _gap_report(session, link, fs):
        print(line, file=out)
    notes = "; ".join(_gap_report(session, link, fs)[:1] + ["session %s" % reason])
    rec = session.recording(class_names, info["adc_min"], info["adc_max"], path=args.out,
                            subject=args.subject, session=args.session,
                            extra={"notes": notes,
                                   "created": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                                   "source": "trainer record --port %s (%s, %.1f s wall)"
                                             % (args.port, info["firmware"], time.monotonic() - t0)})
    if rec is None:
        print("nothing recorded; %s not written" % args.out, file=out)
        return status if status != EXIT_OK else EXIT_LINK
    save_recording(args.out, rec)
    print("saved %s: %s" % (args.out, rec.describe()), file=out)
    return status


def _cmd_record(args):
    try:
        return run_record(args)
    except RecordError as e:
        print("trainer record: error: %s" % e, file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:                   # before the session started: nothing to keep
        print("trainer record: interrupted before recording started", file=sys.stderr)
        return EXIT_INTERRUPTED


def add_parser(subparsers):
    p = subparsers.add_parser("record", help="guided recording session from a board over serial",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--port", required=True,
                   help="serial port or pyserial URL (e.g. /dev/ttyACM0, COM3, or the pty printed "
                        "by `python -m hal_sim --board-pty`)")
    p.add_argument("--out", required=True, metavar="FILE", help="recording to write (.npz format)")
    p.add_argument("--protocol", default=prompts.PROTOCOL, choices=sorted(prompts.PROTOCOLS),
                   help="full = a training session (default); refit = every gesture once, %g s each, "
                        "%g s rest (%g s in all with 4 gestures): the recording `trainer refit` needs"
                        % (prompts.PROTOCOLS["refit"][1], prompts.PROTOCOLS["refit"][2],
                           4 * prompts.PROTOCOLS["refit"][1] + 3 * prompts.PROTOCOLS["refit"][2]))
    p.add_argument("--reps", type=int, default=None,
                   help="repetitions of every gesture (default %d; --protocol refit: %d)"
                        % (prompts.PROTOCOLS["full"][0], prompts.PROTOCOLS["refit"][0]))
    p.add_argument("--seconds", type=float, default=None,
                   help="seconds per gesture (default %g; --protocol refit: %g)"
                        % (prompts.PROTOCOLS["full"][1], prompts.PROTOCOLS["refit"][1]))
    p.add_argument("--rest-seconds", type=float, default=None,
                   help="seconds of rest before each gesture and at the end (default: --seconds; "
                        "--protocol refit: %g)" % prompts.PROTOCOLS["refit"][2])
    p.add_argument("--direct", type=int, default=None, metavar="N",
                   help="gestures per repetition that follow the one before without rest "
                        "(default %d, at most one fewer than the gestures; 0: rest before every "
                        "gesture)" % prompts.DIRECT)
    p.add_argument("--gestures", default=None, metavar="LIST",
                   help="comma-separated gestures to prompt (default: the board's classes except rest)")
    p.add_argument("--baud", type=int, default=921600,
                   help="baud rate of a plain UART (ignored by USB CDC and ptys; default %(default)s)")
    p.add_argument("--samples-per-frame", type=int, default=SAMPLES_PER_FRAME,
                   help="samples per link frame (default %(default)s)")
    p.add_argument("--subject", default="", help="subject id stored in the recording")
    p.add_argument("--session", default="", help="session id stored in the recording")
    p.add_argument("--quiet", action="store_true", help="no progress bar (prompts still printed)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists (default: refuse)")
    p.set_defaults(func=_cmd_record)
