"""Argument checks of `python -m hal_sim`, run before any session starts
(the same `host.checks` rules `trainer` uses). `check_args(args)` needs
nothing loaded; `check_model(args, model)` compares with the weights. Both
raise `host.checks.UsageError` with the one line to print (exit 2).
"""

from host import checks
from host.checks import UsageError


def _check_subject(spec):
    """--subject: an integer seed >= 0, easy, easyN or legacyN."""
    from hal_sim.subjects import named
    try:
        named(spec)
    except ValueError as e:
        checks.fail("--subject: %s" % e)


def check_args(args):
    gain = getattr(args, "gain", None)
    if gain is not None:
        from hal_sim.emg import GAIN_STEPS
        if gain not in GAIN_STEPS:
            checks.fail("--gain must be one of %s (the board's front-end gain steps, V/V), got %r"
                        % (", ".join(map(str, GAIN_STEPS)), gain))
        if args.replay is not None:
            checks.fail("--gain sets the simulated board's front end; a --replay plays its recording "
                        "as it was recorded")
    checks.positive(args.seconds, "--seconds")
    if args.speed is not None:
        checks.positive(args.speed, "--speed")
    checks.at_least(args.seed, 0, "--seed")
    _check_subject(args.subject)
    if args.block is not None:
        checks.at_least(args.block, 1, "--block")
    if args.object_closure is not None and not 0 < args.object_closure < 1:
        checks.fail("--object-closure must be between 0 and 1 (fraction of full closure), got %r"
                    % args.object_closure)
    if args.object_closure is not None and args.no_object:
        checks.fail("--object-closure and --no-object contradict each other")
    if args.script is not None:
        if not args.script.strip():
            checks.fail("--script is empty; give steps like rest:1,grasp:2,rest:1")
        if args.replay:
            checks.fail("--script and --replay exclude each other (a replay follows its recording)")
    if args.weights is not None:
        checks.weights_file(args.weights, "--weights")
    if args.replay is not None:
        checks.in_file(args.replay, "--replay", "recording")
    elif args.replay_channels is not None or args.replay_offset:
        checks.fail("--replay-channels and --replay-offset need --replay FILE")
    if args.replay_channels is not None:
        items = [t.strip() for t in args.replay_channels.split(",")]
        if not args.replay_channels.strip() or any(not t for t in items):
            checks.fail("--replay-channels %r: give comma-separated indices or names, e.g. 0,4,8"
                        % args.replay_channels)
        if len(set(items)) != len(items):
            checks.fail("--replay-channels %r names a channel twice" % args.replay_channels)
    checks.plot_file(args.plot)
    live = getattr(args, "live", False)
    snapshot = getattr(args, "snapshot", None)
    if snapshot is not None:
        checks.plot_file(snapshot, "--snapshot")
    if live or snapshot:
        if args.interpreter != "cpython":
            checks.fail("--live shows the in-process session; it cannot watch --interpreter %s"
                        % args.interpreter)
        if args.board_pty:
            checks.fail("--live and --board-pty exclude each other (watch the pty with "
                        "`trainer monitor --port PTY`)")
        from host.liveview import NoDisplay, check_display
        try:
            check_display(snapshot is not None)
        except ImportError as e:
            checks.fail("--live needs matplotlib (pip install -e '.[sim]'): %s" % e)
        except NoDisplay as e:
            checks.fail(str(e))


def check_model(args, model, world_adc=None):
    """Options against the loaded weights (`device.model.Model`)."""
    if args.block is not None and not 1 <= args.block <= model.hop:
        checks.fail("--block must be 1..%d (the weights' hop), got %d" % (model.hop, args.block))
    if args.replay is None and world_adc is not None:
        lo, hi = world_adc
        if (model.adc_min, model.adc_max) != (lo, hi):
            checks.fail("the weights expect ADC counts %d..%d but the simulated front end gives "
                        "%d..%d: they were trained on other hardware; replay one of their "
                        "recordings with --replay FILE" % (model.adc_min, model.adc_max, lo, hi))
    if args.replay_channels is not None:
        el = tuple(getattr(model, "electrodes", ()))
        items = [t.strip() for t in args.replay_channels.split(",")]
        if all(t.isdigit() for t in items) and len(el) == len(items) and \
                tuple(int(t) for t in items) != el and not getattr(args, "any_electrodes", False):
            checks.fail("--replay-channels %s, but the weights were trained on electrodes %s: give "
                        "--replay-channels %s (or leave it out)"
                        % (args.replay_channels, ",".join(map(str, el)), ",".join(map(str, el))))


def board_gain(model, requested=None):
    """(gain, warning or None) of the simulated board: `requested` (--gain,
    checked by check_args), else the gain the weights were trained at (the
    jumper was set when the user was fitted and trained); weights of unknown
    gain (0) run at the paper's GAIN. The warning is one line for stderr when
    the board's gain is not the weights' (the classifier sees a scaled signal)."""
    from hal_sim.emg import GAIN, GAIN_STEPS
    trained = getattr(model, "gain", 0)
    if requested is not None:
        if trained and requested != trained:
            return requested, ("--gain %d but the weights were trained at gain %d: the classifier sees the "
                               "signal scaled x%.3g" % (requested, trained, requested / trained))
        return requested, None
    if trained in GAIN_STEPS:
        return trained, None
    if trained:
        return GAIN, ("the weights were trained at gain %d, which is not a step of the simulated board (%s): "
                      "running at %d" % (trained, ", ".join(map(str, GAIN_STEPS)), GAIN))
    return GAIN, None


__all__ = ["check_args", "check_model", "board_gain", "UsageError"]
