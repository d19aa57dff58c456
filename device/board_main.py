"""What every board's main.py does once it has its HAL and its link.

    board = build(MyHAL(), open_link)     # app started in MODE_RUN, sampling on
    run(board)                            # hand + link until the loop ends

`build` makes the application (default weights `device/trained/weights.py`, default
configuration `device/hand_config.py`) with the posture store of the HAL
(`hal.posture_store`, else the slot files POSTURE_FILE.0/.1; `hal.posture_fast` if the
port has reset-surviving RAM) and the hardware watchdog (`hal.watchdog(ms)`
if the HAL has one), and the `device.link.board_loop.Board` that serves the link
in MODE_RUN: with no host the hand runs exactly as `app.run()`. The
application starts in the saved posture (a reset keeps the grip).

Boot failure (bad or missing weights, a configuration the HAL cannot run):
one line on the console naming the module and the problem
(`myohand: cannot start: device/trained/weights.py: SyntaxError: ...`), motors off,
servos commanded to the saved posture (the grip is kept; with nothing
saved they stay limp: nothing is commanded that the hand was not already
doing), the status LED blinks STATUS_BOOT_ERROR (three short blinks every
2 s), and the link still answers GET_INFO with IF_BOOT_ERROR and the error
text (every other command gets NAK ERR_BOOT), so `trainer` can tell the user.
The watchdog is not started then (a reset would not help).

Boot memory (device/ compiled from .py on the board, as after `mpremote cp`):
the classifier's machine code is compiled first (at import); `build` then
loads the weights while the heap is young (compiled after the App's code,
the validator hit MemoryError with 44 KB free) and forgets the boot-only
modules (`forget`: `device.board_boot`, the validator, the weights module,
`device.hand_config_check`, `device.app_init`, after the Board
`device.link.board_init`), and only then compiles `device.link.board_loop`
and `device.app` (`App` and `Board` are None until the first `build`); a
BOOT_ROOM_BYTES block held meanwhile keeps room in one piece for the App's
buffers. Imports and build run `packed` (frequent collections, no line-number tables). README,
"The App from .py on the emulated boards"; figures in docs/heap.md.

`run` stops the motors and closes the link on any exit (the servos keep
their last position). The hardware watchdog cannot be stopped once it runs:
after Enter + Ctrl-C (mpremote) the board resets WDT_TIMEOUT_MS later. To
work at the REPL, create the file NO_WATCHDOG_FILE on the board
(`mpremote fs touch :nowdt`) and reset; delete it for use.
"""

import gc
import sys

try:
    import micropython
except ImportError:     # CPython
    micropython = None

BOOT_GC_BYTES = 2048    # while booting: a collection every 2 KB allocated (`packed`)
BOOT_OPT_LEVEL = 3      # while booting: the compiler keeps no line-number tables (`packed`)
BOOT_ROOM_BYTES = 3072  # held in one block while the weights and the App's code compile (`build`),
                        # freed for the App's buffers (its EMG ring: one 3 KB block)


_saved = []             # (gc threshold, opt level) before each packed(True); None: the port has none


def packed(on):
    """`packed(True)` while device/ compiles (from .py) and the App is built,
    `packed(False)` after (the port's own settings back): meanwhile the
    GC collects every BOOT_GC_BYTES allocated (`gc.threshold`, where the port
    has it), so the compiler's garbage is freed before the next module's code
    is placed beyond it and the free heap stays in one large block (a 143 KB
    board needs ~9 KB in one block when its qstr table grows to 1280 entries);
    and the compiler runs at BOOT_OPT_LEVEL (`micropython.opt_level`, where
    the port has it): the code it compiles carries no line-number table, so
    a traceback from it names the file and function but not the line (2.8 KB
    more heap for the App on microbit-py, docs/heap.md; a .mpy build keeps
    the lines)."""
    thr = getattr(gc, "threshold", None)
    opt = getattr(micropython, "opt_level", None)
    if on:
        _saved.append((thr() if thr else None, opt() if opt else None))
        if thr:
            thr(BOOT_GC_BYTES)
        if opt:
            opt(BOOT_OPT_LEVEL)
    elif _saved:
        t, o = _saved.pop()
        if t is not None:
            thr(t)
        if o is not None:
            opt(o)


packed(True)
# first, while the heap is young: the classifier's kernels (device.dsp.kernels
# imports the default set's inline-assembler and viper code, each function one
# contiguous block of machine code); compiled from .py after the rest, a
# 143 KB heap can have 50 KB free and no 1.2 KB block left for them
from device.dsp import pipeline  # noqa: F401,E402
from device.link import frames  # noqa: E402
from device import hand_config  # noqa: E402
packed(False)
# device.app and device.link.board_loop: imported by `build` after the weights are
# loaded (the validator compiles while the heap is young, then is forgotten)
App = None
Board = None

POSTURE_FILE = "posture"            # slot files posture.0, posture.1 in the board's working directory
NO_WATCHDOG_FILE = "nowdt"          # if this file exists the hardware watchdog is not started
STATUS_BOOT_ERROR = 3               # hal.status code: LED on phase of the boot-error blink
BLINK_PERIOD_US = 2000000           # three 150 ms blinks, 150 ms apart, every 2 s
BLINK_ON_US = 150000
# the weights validator's modules (boot-only: `load_weights` forgets them)
VALIDATOR = ("model", "model_fields", "model_check", "model_quality", "model_blocks", "model_plausible")


def load_weights(name="device.trained.weights"):
    """Import and validate a weights module (`device.board_boot.load_weights`:
    any failure is a ValueError whose one-line text names the module file and
    the problem); the boot-only module is forgotten after."""
    from device import board_boot
    try:
        return board_boot.load_weights(name)
    finally:
        forget("device.board_boot")


def _forget_validator():
    for n in VALIDATOR:
        forget("device." + n)


def forget(name):
    """Drop the boot-only module `name` from sys.modules and its package
    (MicroPython only): compiled from .py its bytecode stays on the heap as
    long as it is imported, so the next collection frees it for the App's
    buffers; importing it again compiles it again. Each entry is set to None
    before it is deleted: a deleted slot of a MicroPython dict keeps its
    value, which the collector would still follow."""
    if sys.implementation.name != "micropython":
        return
    if name in sys.modules:
        sys.modules[name] = None
        sys.modules.pop(name)
    i = name.rfind(".")
    pkg = sys.modules.get(name[:i]) if i > 0 else None
    if pkg is not None and name[i + 1:] in pkg.__dict__:
        setattr(pkg, name[i + 1:], None)
        delattr(pkg, name[i + 1:])


def _exists(path):
    import os
    try:
        os.stat(path)
        return True
    except OSError:
        return False


def _stores(hal):
    if getattr(hal, "posture_store", None) is None:
        from device.safety.posture import FileStore
        hal.posture_store = FileStore(POSTURE_FILE)


def build(hal, open_link, weights="device.trained.weights", cfg=None, wdt=True):
    """HAL -> started App and link Board in MODE_RUN; `open_link()` makes the
    link. On a boot failure: a `Board` in boot-error state (see above)."""
    global App
    _stores(hal)
    packed(True)
    try:
        room = bytearray(BOOT_ROOM_BYTES)   # kept in one block for the App's buffers
        model = load_weights(weights) if isinstance(weights, str) else weights
        _board_class()          # the largest module first, then device.app
        if App is None:
            from device.app import App
        room = None
        gc.collect()            # the compiler's garbage and the room freed before the App allocates
        app = App(hal, model, cfg)
    except Exception as e:
        from device import board_boot
        return board_boot.boot_failure(hal, open_link, e, cfg)
    finally:
        forget("device.hand_config_check")
        forget("device.app_init")
        forget("device.safety.plausible_layout")   # device.safety.plausible keeps the few codes it imported
        packed(False)
    if wdt and hasattr(hal, "watchdog") and not _exists(NO_WATCHDOG_FILE):
        c = cfg if cfg is not None else hand_config
        app.guard.wdt = hal.watchdog(c.WDT_TIMEOUT_MS)
    link = open_link()
    try:
        board = Board(link, app.model, hal=hal, app=app, mode=frames.MODE_RUN, cfg=cfg)
    except BaseException:
        link.close()
        raise
    finally:
        forget("device.link.board_init")
    gc.collect()                # the loop allocates nothing from here on
    return board


def _board_class():
    global Board
    if Board is None:
        from device.link.board_loop import Board
    return Board


def blink(board):
    """One boot-error loop step's LED phase."""
    hal = board.hal
    t = hal.ticks_us() % BLINK_PERIOD_US
    on = t < 6 * BLINK_ON_US and (t // BLINK_ON_US) % 2 == 0
    hal.status(STATUS_BOOT_ERROR if on else 0)


def run(board, max_windows=None, max_steps=None):
    """Serve until the loop ends (or for `max_windows` / `max_steps`); returns the App."""
    app = board.app
    if app is None:                 # boot failure: answer the link, blink, hold still
        n = 0
        try:
            while not board.done and (max_steps is None or n < max_steps):
                board.step()
                blink(board)
                n += 1
        finally:
            board.link.close()
        return None
    try:
        board.run(max_windows, max_steps)
    except KeyboardInterrupt:
        if app.guard.wdt is not None:
            sys.stderr.write("myohand: stopped; the watchdog resets the board in %d ms "
                             "(create '%s' to keep the REPL)\n" % (hand_config.WDT_TIMEOUT_MS,
                                                                  NO_WATCHDOG_FILE))
        raise
    finally:
        app.stop()
        board.link.close()
    return app
