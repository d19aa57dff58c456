"""The boot-only half of `device.board_main`: loading the weights (validated,
then the validator and the weights module forgotten) and the safe state after
a failed start (`boot_failure`). `board_main` imports it when it needs it and
forgets it after `load_weights`: compiled from .py, its bytecode would
otherwise stay on a 143 KB board's heap (docs/heap.md)."""

import sys

from device import hand_config
from device.board_main import STATUS_BOOT_ERROR, _board_class, _forget_validator, forget
from device.link import frames


def weights_path(name):
    return name.replace(".", "/") + ".py"


def load_weights(name="device.trained.weights"):
    """Import and validate a weights module; any failure is a ValueError whose
    one-line text names the module file and the problem. On MicroPython the
    validator (`device.model` and its VALIDATOR modules) and the weights module are then forgotten
    (`forget`): the `Model` holds what the App needs."""
    from device import model as _model
    try:
        mod = __import__(name)
        for part in name.split(".")[1:]:
            mod = getattr(mod, part)
    except Exception as e:          # SyntaxError has no file name on MicroPython
        _forget_validator()
        raise ValueError("%s: %s: %s" % (weights_path(name), type(e).__name__, e))
    try:
        return _model.load_model(mod)
    except Exception as e:
        raise ValueError("%s: %s: %s" % (weights_path(name), type(e).__name__, e))
    finally:
        _forget_validator()
        forget(name)


class _NoModel:
    """What INFO needs when no weights could be loaded."""
    window = 0
    hop = 0
    class_names = ()


def boot_failure(hal, open_link, err, cfg=None):
    """Safe state after a failed start (`device.board_main`'s docstring); returns the Board."""
    from device.hand.motion import Motion, stop
    from device.safety.posture import PostureKeeper
    c = cfg if cfg is not None else hand_config
    msg = "myohand: cannot start: %s" % (err,)
    msg = msg.split("\n")[0]
    try:
        sys.stderr.write(msg + "\n")
    except Exception:
        pass
    stop(hal, hal.regions)
    posture = None
    try:
        motion = Motion(hal, c, 32000, 0)
        keeper = PostureKeeper(motion.n, c, 32000, getattr(hal, "posture_store", None),
                               getattr(hal, "posture_fast", None))
        posture = keeper.restore()
        if posture is not None:
            motion.start(posture)       # PWM keeps the pulses: the grip is held
    except Exception:
        pass
    hal.status(STATUS_BOOT_ERROR)
    Board = _board_class()
    link = open_link()
    m = _NoModel()
    m.channels = hal.channels
    m.fs = hal.fs
    m.adc_min = hal.adc_min
    m.adc_max = hal.adc_max
    board = Board(link, m, hal=hal, app=None, mode=frames.MODE_IDLE, cfg=cfg, boot_error=msg)
    forget("device.link.board_init")
    board.restored = posture
    return board
