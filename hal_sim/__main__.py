"""`python -m hal_sim`: a scripted session through the unchanged device code.

    python -m hal_sim [--fast] [--seed N] [--seconds S] [--plot FILE.png] [--json]
                      [--replay FILE [--replay-channels 0,1,2] [--replay-offset N]]
                      [--interpreter cpython|micropython] [--board-pty] [--fault TYPE:chN@T+D ...]
                      [--live [--snapshot FILE.png]]
                      [--subject N|easy|legacyN] [--shift-mm MM] [--drift-hours H] [--fatigue F]
                      [--arm side|front|up] [--day N] [--gain 250|500|1000|2000]

Prints live progress (stderr), then a summary (stdout); with --json the last
line of stdout is one JSON object. `--live` shows the session in the live
view `trainer monitor` shows for a board (`hal_sim.live`); `--snapshot
FILE.png` runs it headless and writes the view. The simulated board's
front-end gain is the one the weights were trained at (set at fitting:
`python -m hal_sim.fitting`); `--gain N` sets another (a warning line says
the classifier then sees a scaled signal). Exit status 0 after a
completed run, 2 on bad input (one line naming the problem, checked before
the session starts: `hal_sim.cli_checks`), 130 on Ctrl-C.
"""

import argparse
import json
import os
import sys
import time


EXIT_BAD_INPUT = 2


def build_parser():
    from hal_sim import hal as simhal
    from hal_sim import signal_faults
    from hal_sim.subjects import DEFAULT_SUBJECT
    from host.checks import Parser
    p = Parser(prog="python -m hal_sim", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=1, help="session seed: noise, effort, artefacts (default 1)")
    p.add_argument("--subject", default=str(DEFAULT_SUBJECT),
                   help="simulated subject: a seed (calibrated to 3DC; default %(default)s, the one the shipped "
                        "weights were trained on), 'easy' (the same person, clean steady contractions) or legacyN")
    p.add_argument("--seconds", type=float, default=None,
                   help="simulated seconds (default: one pass of the script; a longer run repeats it)")
    p.add_argument("--script", default=None, metavar="STEPS",
                   help='gesture script, e.g. "rest:1.5,grasp:2,rest:1" (default: the built-in session)')
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--fast", action="store_true", help="run as fast as possible (default: real time)")
    speed.add_argument("--speed", type=float, default=1.0, help="real-time factor when not --fast (default 1)")
    p.add_argument("--replay", metavar="FILE", help="replay a recording (.npz: trainer format or shared layout)")
    p.add_argument("--replay-channels", metavar="LIST", help="electrodes to replay, e.g. 0,4,8 or names")
    p.add_argument("--replay-offset", type=int, default=0, metavar="COUNTS",
                   help="add COUNTS to every replayed sample (e.g. 2048 for signed data)")
    p.add_argument("--no-object", action="store_true", help="nothing between the fingers")
    p.add_argument("--object-closure", type=float, default=None, metavar="FRAC",
                   help="closure (0..1) at which the fingers meet the object (default 0.55)")
    p.add_argument("--weights", metavar="FILE", help="weights module to load instead of device/trained/weights.py")
    from hal_sim.emg import GAIN, GAIN_STEPS
    p.add_argument("--gain", type=int, default=None, metavar="N",
                   help="front-end gain of the simulated board, V/V: %s (default: the weights' GAIN, the one "
                        "set at fitting; %d for weights without one)" % (", ".join(map(str, GAIN_STEPS)), GAIN))
    p.add_argument("--interpreter", choices=("cpython", "micropython"), default="cpython",
                   help="where the device code runs (default cpython, in this process)")
    p.add_argument("--board-pty", action="store_true",
                   help="act as a board on a pseudo-terminal (hal_sim.board_pty)")
    p.add_argument("--block", type=int, default=None, metavar="N",
                   help="samples per simulation step (default: the weights' hop)")
    p.add_argument("--push", choices=simhal.PUSH_MODES, default="dma",
                   help="how samples enter the ring: dma (block write) or frame (push_frame per sample)")
    p.add_argument("--fault", action="append", default=[], metavar="TYPE:chN@T+D",
                   help="inject an electrode fault, e.g. liftoff-mains50:ch1@3.0s+1.3s (repeatable; "
                        "TYPE one of: %s; hal_sim/signal_faults.py says what each does)"
                        % ", ".join(signal_faults.TYPES))
    p.add_argument("--plot", metavar="FILE.png", help="write a timeline plot (matplotlib)")
    p.add_argument("--json", action="store_true", help="last stdout line: one JSON object of the figures")
    p.add_argument("--quiet", action="store_true", help="no live progress line")
    p.add_argument("--live", action="store_true",
                   help="show the session in a live window (EMG, probabilities, decision, angles, forces)")
    p.add_argument("--snapshot", metavar="FILE.png", default=None,
                   help="with --live: no window, write the live view at the end to FILE.png")
    p.add_argument("--any-electrodes", action="store_true",
                   help="allow --replay-channels other than the electrodes the weights were trained on")
    from hal_sim import changes
    changes.add_arguments(p)
    return p


def _fail(msg):
    print("python -m hal_sim: error: %s" % msg, file=sys.stderr)
    return EXIT_BAD_INPUT


def _optional(module, what):
    import importlib
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name == module:
            raise RuntimeError("%s is not available yet (%s is missing)" % (what, module)) from None
        raise


def make_world(args, model):
    from hal_sim.hand import GraspObject
    from hal_sim.scenario import Scenario
    from hal_sim.world import World
    if args.no_object:
        obj = None
    else:
        obj = GraspObject() if args.object_closure is None else GraspObject(closure=args.object_closure)
    if args.replay:
        from hal_sim.replay import open_replay
        chans = args.replay_channels.split(",") if args.replay_channels else None
        src = open_replay(args.replay, model, channels=chans, offset=args.replay_offset)
        world = World(seed=args.seed, emg=src, obj=obj, record_emg=bool(args.plot))
        seconds = src.seconds if args.seconds is None else min(args.seconds, src.seconds)
        # whole hops only, so the replay never runs past the file
        block = args.block or model.hop
        seconds = (int(seconds * src.fs) // block) * block / src.fs
        return world, seconds
    sc = Scenario.parse(args.script, fs=model.fs) if args.script else Scenario(fs=model.fs)
    if args.seconds is not None:
        if not args.seconds > 0:
            raise ValueError("--seconds must be > 0, got %r" % args.seconds)
        sc = sc.fitted(args.seconds)
    from hal_sim import changes, cli_checks, subjects
    world = World(seed=args.seed, scenario=sc, fs=model.fs, subject=subjects.named(args.subject), obj=obj,
                  record_emg=bool(args.plot), changes=changes.from_args(args), prompted=True,
                  gain=getattr(args, "board_gain", None) or cli_checks.board_gain(model, args.gain)[0])
    from hal_sim import signal_faults
    world.signal_faults = signal_faults.apply(world, args.fault, seed=args.seed)
    if world.channels != model.channels:
        raise ValueError("the simulated subject has %d EMG channels but the weights need %d"
                         % (world.channels, model.channels))
    return world, sc.seconds


def main(argv=None):
    from host.checks import EXIT_INTERRUPTED, UsageError
    try:
        return _main(argv)
    except UsageError as e:
        return _fail(str(e))
    except KeyboardInterrupt:
        print("python -m hal_sim: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_INTERRUPTED


def _main(argv=None):
    from hal_sim import cli_checks
    from hal_sim import emg as sim_emg
    args = build_parser().parse_args(argv)
    cli_checks.check_args(args)
    from hal_sim import session
    from hal_sim.clock import Pacer
    try:
        model = session.load_weights(args.weights)
    except Exception as e:           # WeightsError, FileNotFoundError, syntax errors in the file
        return _fail("cannot load weights%s: %s" % (" " + args.weights if args.weights else "", e))
    cli_checks.check_model(args, model, world_adc=(sim_emg.ADC_MIN, sim_emg.ADC_MAX))
    args.board_gain, warning = cli_checks.board_gain(model, args.gain)
    if warning and not args.replay:
        print("python -m hal_sim: warning: %s" % warning, file=sys.stderr)
    if args.board_pty:
        try:
            board_pty = _optional("hal_sim.board_pty", "--board-pty")
        except RuntimeError as e:
            return _fail(str(e))
        return board_pty.main(args)
    try:
        world, seconds = make_world(args, model)
    except (ValueError, FileNotFoundError) as e:
        return _fail(str(e))
    if args.speed is not None and not args.speed > 0:
        return _fail("--speed must be > 0, got %r" % args.speed)
    pacer = None if args.fast else Pacer(args.speed)
    progress = None
    if not (args.quiet or args.json):
        progress = session.Progress(sys.stderr, model.class_names, world.fs, seconds)
    block = args.block or model.hop
    t0 = time.perf_counter()
    app_state = {}
    try:
        if args.live or args.snapshot:
            from hal_sim import live
            from host.liveview import NoDisplay
            if progress:
                progress.close()
            progress = None
            try:
                _, log, _ = live.run_live(world, seconds, model, block=block, pacer=pacer,
                                          snapshot=args.snapshot)
            except ImportError as e:
                return _fail("--live needs matplotlib (pip install -e '.[sim]'): %s" % e)
            except NoDisplay as e:
                return _fail(str(e))
            if args.snapshot:
                print("live view snapshot written to %s" % args.snapshot)
        elif args.interpreter == "micropython":
            try:
                bridge = _optional("hal_sim.bridge", "--interpreter micropython")
            except RuntimeError as e:
                return _fail(str(e))
            log = bridge.run_session(world, seconds, weights=args.weights, block=block,
                                     pacer=pacer, progress=progress)
        else:
            app_state["app"], log = session.run_inprocess(world, seconds, model=model, block=block, pacer=pacer,
                                           progress=progress, push=args.push)
    except KeyboardInterrupt:
        if progress:
            progress.close()
        print("interrupted at t = %.2f s" % world.seconds, file=sys.stderr)
        return 130
    wall = time.perf_counter() - t0
    if progress:
        progress.close()
    res = session.summarize(world, log, model.class_names, wall)
    faults = getattr(world, "signal_faults", [])
    if faults:
        from hal_sim import signal_faults
        a = log.arrays()
        rows = [(int(t), bool(h), None, None) for t, h in zip(a["t"], a["hold"])]
        res["faults"] = signal_faults.detection(faults, rows, world.fs, model.hop)
        for f in res["faults"]:
            del f["bad_channel"], f["reason"]
    if app_state.get("app") is not None:
        from device.safety.plausible_layout import REASON_NAMES
        app = app_state["app"]
        res["bad_channel"] = app.bad_channel
        res["bad_reason"] = REASON_NAMES[app.bad_reason]
    ch = getattr(world, "changes", None)
    res.update({"seed": args.seed, "subject": None if args.replay else args.subject,
                "changes": ch.as_dict() if ch is not None and ch.active else None,
                "interpreter": args.interpreter, "replay": args.replay,
                "weights": args.weights or "device/trained/weights.py", "fast": bool(args.fast),
                "gain": None if args.replay else args.board_gain, "weights_gain": model.gain})
    if args.replay:
        res["unscored_classes"] = list(world.emg.unmapped)
    from hal_sim import typical
    from hal_sim.subjects import DEFAULT_SUBJECT
    print(typical.header(res))
    print(session.format_summary(res, model.class_names))
    for f in res.get("faults", []):
        print("injected fault %s (%s on channel %d from %.1f s for %.1f s): %s"
              % (f["spec"], f["fault"], f["channel"], f["start_s"], f["seconds"],
                 "the hand held after %d window(s)" % f["windows_to_hold"]
                 if f["windows_to_hold"] is not None else "the hand never held"))
    if res.get("bad_reason") not in (None, "ok"):
        print("the device's own diagnosis of the last signal fault it saw: channel %d, %s "
              "(device.safety.quality's reason: it names what the signal looked like, not the injected type)"
              % (res["bad_channel"], res["bad_reason"]))
    for line in typical.lines(res, DEFAULT_SUBJECT, default_script=not args.script and args.seconds is None):
        print(line)
    if args.plot:
        import numpy as np
        from hal_sim import timeline
        emg = np.concatenate(world.emg_blocks) if world.emg_blocks else None
        who = ("replay %s" % os.path.basename(args.replay)) if args.replay else \
            "seed %d  subject %s%s" % (args.seed, args.subject,
                                       "  [%s]" % ch.describe() if ch is not None and ch.active else "")
        title = ("hal_sim  %s  %s  decision accuracy %.1f %%  median onset delay %s ms"
                 % (who, args.interpreter, 100 * res["decision_accuracy"], res["median_onset_delay_ms"]))
        try:
            timeline.plot(args.plot, log, world.fs, model.class_names, emg=emg,
                          transitions=world.transitions, title=title,
                          emg_names=getattr(world.emg, "channel_names", None),
                          servo_names=world.hand.cfg.SERVO_NAMES, region_names=world.hand.cfg.REGION_NAMES,
                          faults=[(f.start_s, f.seconds, f.spec) for f in faults])
        except ImportError as e:
            return _fail("--plot needs matplotlib (pip install -e '.[sim]'): %s" % e)
        except OSError as e:
            return _fail("cannot write plot %s: %s" % (args.plot, e))
        print("plot written to %s" % args.plot)
        res["plot"] = os.path.abspath(args.plot)
    if args.json:
        print(json.dumps(res, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
