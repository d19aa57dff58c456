"""A simulated board on a pseudo-terminal: `python -m hal_sim --board-pty`.

Prints the pty's path (e.g. /dev/pts/5) as the first line of stdout, then
serves the link protocol on it until interrupted (Ctrl-C or SIGTERM):

    python -m hal_sim --board-pty &                # -> /dev/pts/5
    trainer record --port /dev/pts/5 --reps 2 --seconds 2 --out /tmp/rec

It runs the device's own board loop (`device.link.board_loop.Board`, with
`device.link.stream_mode` for streaming) on a `SimHAL` over a simulated `World`
paced to the wall clock (`--speed`, default real time). The simulated
subject rests until told otherwise and follows the prompts of
`trainer record`: the recorder sends C_SIM_GESTURE with the prompted
gesture's name, as "name@INDEX" with the stream sample index at which the
prompt starts (sent ahead, so the subject follows the prompts by sample time
whatever the load on the desktop), or as a plain name meaning "now"; this
board calls `world.schedule_gesture` / `world.set_gesture(name)` (an empty
name returns to the scenario: the built-in script, repeated for
SCRIPT_REPEAT_S, so a `trainer monitor` after a recording still shows
movement), while a real board's `Board.on_sim_gesture`
ignores the command. INFO flags carry
IF_SIMULATED so the desktop can tell.

Output for a host that does not read is queued up to OUT_LIMIT bytes; beyond
that whole frames are dropped (the host sees the gap in the sequence and
sample indices). `--drop-every N` drops every N-th sample frame on purpose,
to exercise gap reporting.
"""

import argparse
import errno
import os
import select
import signal
import sys
import tty

from device import config
from host import protocol as P
from device.link.board_loop import Board

DEFAULT_BLOCK = 16          # samples per simulation step (8 ms at 2 kHz): the command latency
SCRIPT_REPEAT_S = 6 * 3600  # the default script repeats for this long (s of board time), then rest
OUT_LIMIT = 1 << 16         # bytes queued for a host that does not read


class PtyLink:
    """The pty master as a link (`device.link.links` link contract)."""

    def __init__(self, fd):
        self.fd = fd
        os.set_blocking(fd, False)
        self.q = bytearray()
        self.dropped_frames = 0
        self.drop_every = 0
        self._samples = 0

    def write(self, buf, n):
        if self.drop_every and buf[P.H_TYPE] == P.T_SAMPLES:
            self._samples += 1
            if self._samples % self.drop_every == 0:
                self.dropped_frames += 1
                return
        if len(self.q) + n > OUT_LIMIT:
            self.dropped_frames += 1
            return
        self.q += buf[:n]
        self.flush()

    def flush(self):
        while self.q:
            try:
                k = os.write(self.fd, self.q)
            except BlockingIOError:
                return
            except OSError as e:
                if e.errno in (errno.EIO, errno.EAGAIN):
                    return
                raise
            del self.q[:k]

    def read_available(self, buf):
        try:
            data = os.read(self.fd, len(buf))
        except BlockingIOError:
            return 0
        except OSError as e:
            if e.errno == errno.EIO:        # no host has the pty open
                return 0
            raise
        buf[:len(data)] = data
        return len(data)

    def readinto(self, buf, n):
        while True:
            self.flush()
            select.select([self.fd], [self.fd] if self.q else [], [], 0.05)
            got = self.read_available(memoryview(buf)[:n])
            if got:
                return got


class SimBoard(Board):
    """`Board` whose subject follows C_SIM_GESTURE."""

    def __init__(self, link, model, hal, world, log=sys.stderr):
        super().__init__(link, model, hal=hal, flags=P.IF_SIMULATED | P.IF_HIL,
                         firmware="myohand-link 0.1 (hal_sim board on a pty)")
        self.world = world
        self.log = log
        self.prompts = []           # (world sample, gesture name)
        self.stream_t0 = 0          # world sample of stream index 0

    def handle(self, dec):
        start = dec.type == P.C_START_STREAM
        t = self.world.t
        r = super().handle(dec)
        if start and self.mode == P.MODE_STREAM:
            self.stream_t0 = t
        return r

    def on_sim_gesture(self, text):
        name, at, index = text.partition("@")
        try:
            if at:
                sample = self.stream_t0 + int(index)
                if name and self.world.subject is not None:
                    self.world.subject.gesture_index(name)     # an unknown name is refused now
                self.world.schedule_gesture(sample, name if name else None)
            else:
                sample = self.world.t
                self.world.set_gesture(name if name else None)
        except (ValueError, KeyError) as e:
            self.log.write("board_pty: ignoring gesture %r: %s\n" % (text, e))
            return
        self.prompts.append((sample, name))


def build_parser():
    p = argparse.ArgumentParser(prog="python -m hal_sim.board_pty",
                                description="simulated myohand board on a pseudo-terminal")
    p.add_argument("--seed", type=int, default=1, help="session seed (default 1)")
    p.add_argument("--subject", default=None, help="simulated subject: a seed, easy, easyN or legacyN")
    p.add_argument("--speed", type=float, default=1.0, help="real-time factor (default 1)")
    p.add_argument("--fast", action="store_true", help="no pacing (as fast as the host reads)")
    p.add_argument("--weights", metavar="FILE", help="weights module for MODE_RUN")
    p.add_argument("--block", type=int, default=None, help="samples per simulation step (default %d)"
                   % DEFAULT_BLOCK)
    p.add_argument("--drop-every", type=int, default=0, metavar="N",
                   help="drop every N-th sample frame (to test gap reporting)")
    return p


def main(args=None):
    """`args`: argv list, or the namespace of `python -m hal_sim` (seed,
    subject, speed, fast, weights, block, gain are used when present)."""
    if args is None or isinstance(args, (list, tuple)):
        args = build_parser().parse_args(args)
    from hal_sim.clock import Pacer
    from hal_sim.hal import SimHAL
    from hal_sim.session import load_weights
    from hal_sim.world import World
    speed = getattr(args, "speed", 1.0) or 1.0
    if not speed > 0:
        print("board_pty: --speed must be > 0, got %r" % speed, file=sys.stderr)
        return 2
    model = load_weights(getattr(args, "weights", None))
    from hal_sim.cli_checks import board_gain
    gain = getattr(args, "board_gain", None) or board_gain(model, getattr(args, "gain", None))[0]
    from hal_sim.scenario import Scenario
    script = Scenario(fs=model.fs).fitted(SCRIPT_REPEAT_S)      # what "follow the script" plays
    world = World(seed=getattr(args, "seed", 1), scenario=script, fs=model.fs,
                  subject=getattr(args, "subject", None), gain=gain)
    world.set_gesture(config.CLASS_NAMES[config.REST])
    block = getattr(args, "block", None) or DEFAULT_BLOCK
    pacer = None if getattr(args, "fast", False) else Pacer(speed)
    hal = SimHAL(world, block=block, pacer=pacer)

    master, slave = os.openpty()
    tty.setraw(slave)               # binary: no echo, no newline translation
    path = os.ttyname(slave)
    link = PtyLink(master)
    link.drop_every = max(0, getattr(args, "drop_every", 0) or 0)
    board = SimBoard(link, model, hal, world)
    print(path)
    sys.stdout.flush()
    print("board_pty: simulated board on %s (seed %d, %gx real time); the subject rests until a host "
          "prompts gestures (trainer record) or asks for the script (trainer monitor: the built-in "
          "script, repeated); Ctrl-C to stop" % (path, world.seed, speed), file=sys.stderr)

    def _term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    try:
        while True:
            board.step()
            link.flush()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, old)
        os.close(master)
        os.close(slave)
        if link.dropped_frames:
            print("board_pty: %d frames dropped" % link.dropped_frames, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
