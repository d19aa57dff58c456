"""`trainer monitor --port PORT`: a live view of a board (`host.liveview`).

    trainer monitor --port /dev/ttyACM0                      # window, until closed or Ctrl-C
    trainer monitor --port /dev/pts/5 --seconds 6 --snapshot monitor.png   # headless

Two ways to watch, neither changes what the board would do on its own:
- `--mode stream` (default): the board's streaming mode (`device.link.stream_mode`,
  as `trainer record` uses it) with SF_CLASSIFY | SF_STATE: every raw EMG
  sample, and per window the classifier's class and confidence; the hand is
  held still while streaming (servos refreshed, motors off) and runs again
  from where it is when the monitor stops.
- `--mode run`: the hand keeps running (SET_MODE RUN with SF_STATE): per
  window the decision, confidence, servo angles, forces and vibration; no EMG
  (the link carries no samples in RUN). Entering it re-enters RUN, which
  stops motion for one window (no posture change).
The view is redrawn 10 times a second from the frames decoded by
`trainer.link` (the host side of `host.protocol`). `--sim-script` makes a
simulated board's subject (`python -m hal_sim --board-pty`) follow its
built-in script (a real board ignores it).
"""

import sys
import time

from host import protocol as P
from host import checks

MODES = ("stream", "run")


class MonitorError(Exception):
    """The board cannot be monitored (message says why)."""


def _check(args):
    checks.positive(args.seconds, "--seconds")
    checks.positive(args.span, "--span")
    checks.int_range(args.samples_per_frame, 1, 255, "--samples-per-frame")
    checks.positive(args.baud, "--baud")
    if args.snapshot is not None:
        checks.plot_file(args.snapshot, "--snapshot")
    if not args.port:
        checks.fail("--port is empty (e.g. /dev/ttyACM0, or the pty of python -m hal_sim --board-pty)")
    from host.liveview import NoDisplay, check_display
    try:
        check_display(args.snapshot is not None)
    except ImportError as e:
        checks.fail("the live view needs matplotlib (pip install -e '.[sim]'): %s" % e)
    except NoDisplay as e:
        checks.fail(str(e))


def run_monitor(args, out=None):
    out = out or sys.stdout
    from host.liveview import LiveData, LiveView, NoDisplay
    from trainer.link import Link, LinkError
    _check(args)
    headless = args.snapshot is not None
    try:
        link = Link(args.port, args.baud)
        info = link.hello()
    except LinkError as e:
        raise MonitorError(str(e)) from None
    fs, hop = info["fs"], info["hop"]
    simulated = bool(info["flags"] & P.IF_SIMULATED)
    if args.mode == "stream" and not info["flags"] & P.IF_CLASSIFY_STREAM:
        link.close()
        raise MonitorError("the board on %s cannot stream (no ADC behind it); try --mode run" % args.port)
    data = LiveData(info["class_names"], info["channels"], fs, span_s=args.span)
    print("board on %s: %s, %d channels at %d Hz, mode %s%s" % (
        args.port, info["firmware"], info["channels"], fs, args.mode,
        " (simulated)" if simulated else ""), file=out)
    if simulated and not args.sim_script:
        print("note: the simulated board's subject rests unless prompted: add --sim-script to watch "
              "it follow the built-in script", file=out)
    try:
        view = LiveView(data, title="trainer monitor  %s  (%s mode)" % (args.port, args.mode),
                        headless=headless,
                        note="hand held still (streaming)" if args.mode == "stream" else "hand running",
                        prob_title="probability of the board's class\n(its confidence; the rest unsent)")
    except ImportError as e:
        link.close()
        raise MonitorError("the live view needs matplotlib (pip install -e '.[sim]'): %s" % e) from None
    except NoDisplay as e:
        link.close()
        raise MonitorError(str(e)) from None
    seconds = args.seconds if args.seconds is not None else (5.0 if headless else None)
    status = 0
    t_wall = time.monotonic()
    try:
        if simulated and args.sim_script:
            link.sim_gesture("")
        if args.mode == "stream":
            link.start_stream(args.samples_per_frame, state=True, classify=True)
        else:
            link.request(P.C_SET_MODE, bytes([P.MODE_RUN, P.SF_STATE]))
        while True:
            for chunk in link.poll():
                data.add_emg(chunk.counter, chunk.counts)
            states, link.states[:] = link.states[:], []
            for i, s in enumerate(states):
                if args.mode == "stream":       # windows of one read end one hop apart
                    t = data.t - (len(states) - 1 - i) * hop / fs
                else:
                    t = (s["windows"] * hop) / fs
                data.add_window(t, s["decision"] if s["decision"] >= 0 else s["raw_class"],
                                s["raw_class"], s["confidence"] / 16384.0, hold=s["hold"],
                                angles=[a / 10.0 for a in s["angles"]],
                                forces=[f / 1000.0 for f in s["forces"]],
                                vibration=[v / 65535.0 for v in s["duty"]])
            view.update()
            if view.closed():
                break
            if seconds is not None and data.t >= seconds and (data.n_windows or data.emg_samples):
                break
            if seconds is not None and time.monotonic() - t_wall > 30 + 10 * seconds and not data.t:
                raise MonitorError("no frames from the board on %s" % args.port)
    except KeyboardInterrupt:
        status = checks.EXIT_INTERRUPTED
        print("trainer monitor: interrupted (Ctrl-C)", file=sys.stderr)
    except LinkError as e:
        print("trainer monitor: link lost: %s" % e, file=sys.stderr)
        status = 1
    finally:
        try:
            if args.mode == "stream":
                link.stop_stream()
            elif info["mode"] == P.MODE_RUN:
                link.request(P.C_SET_MODE, bytes([P.MODE_RUN, 0]))
            else:
                link.request(P.C_SET_MODE, bytes([info["mode"]]))
        except (LinkError, KeyboardInterrupt):
            pass
        link.close()
    if headless:
        view.save(args.snapshot)
        print("snapshot written to %s" % args.snapshot, file=out)
    print("monitor: %.1f s of board time, %d EMG samples, %d windows; %d redraws, %.1f ms each"
          % (data.t, data.emg_samples, data.n_windows, view.redraws,
             1000 * view.draw_s / max(1, view.redraws)), file=out)
    view.close()
    return status


def _cmd(args):
    return run_monitor(args)


def add_parser(subparsers):
    p = subparsers.add_parser("monitor", help="live view of a board: EMG, decision, angles, forces, vibration",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--port", required=True, help="serial port or pyserial URL (or the pty of hal_sim --board-pty)")
    p.add_argument("--mode", choices=MODES, default="stream",
                   help="stream: EMG + classifier, hand held still (default); run: hand running, no EMG")
    p.add_argument("--seconds", type=float, default=None,
                   help="stop after this many seconds of board time (default: until closed; 5 with --snapshot)")
    p.add_argument("--snapshot", metavar="FILE.png", default=None,
                   help="no window: run headless and write the view to FILE.png at the end")
    p.add_argument("--span", type=float, default=5.0, help="seconds of history shown (default %(default)s)")
    p.add_argument("--samples-per-frame", type=int, default=32, help="samples per link frame (stream mode)")
    p.add_argument("--baud", type=int, default=921600, help="baud rate of a plain UART (default %(default)s)")
    p.add_argument("--sim-script", action="store_true",
                   help="a simulated board's subject follows its built-in script (a real board ignores it)")
    p.set_defaults(func=_cmd)
