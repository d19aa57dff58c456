"""Where one App.step() spends its instructions, per call, on the emulated boards.

    python benchmarks/mcu_app_profile.py [--kit DIR] [--heap-locked] [--target armv6m|armv7m]

Builds the App as `benchmarks/device_bench.py` does (BenchHAL, default kernels, device/
as .mpy, a fit's proportional speed and evidence onset: `bench.fitted_control`) and times each piece of `App._window` on its own, 20 windows each:
k instructions per call (1 k instr = 1 us of the kit's clock), the timing
pair's own cost included and also printed ("empty call"). The pieces are
called in the order `_window` calls them (`motion.window`'s
pieces after it), on the same App, so their state
(smoother votes, hand motion, motor kick) is the running state. Attribute
lookups in MicroPython go through a small global cache keyed by qstr number,
so the same code can cost up to ~2x more or less after an unrelated import or
`gc.collect()` shifts the numbering: compare figures from one run only.
With --heap-locked every timed call runs with the heap locked: the VM then
keeps the frame of a function with more than 11 words of locals and stack
on the C stack instead of allocating it from the GC heap (and freeing it)
on every call, which is what the pieces cost otherwise.
"""

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mcu_bench  # noqa: E402

PROFILE = r"""
import micropython
from time import ticks_us, ticks_diff
from device.trained import weights
from device.dsp import kernels
from device.model import load_model
from device.dsp.pipeline import Classifier
from device.app import App
import device_bench as B
hal = B.BenchHAL()
app = App(hal, classifier=Classifier(B.fitted_control(load_model(weights)), kernels.DEFAULT))
app.start(app.cfg.SAFE_POSTURE_DD)     # as from a record: the servos live
hal.feed(app.model.window - app.model.hop)
R = 20
names = []
acc = {}
LOCK = LOCKED
def t(name, f, *a):
    n = len(a)              # no f(*a): unpacking allocates, which a locked heap refuses
    if LOCK:
        micropython.heap_lock()
    t0 = ticks_us()
    if n == 0:
        r = f()
    elif n == 1:
        r = f(a[0])
    elif n == 2:
        r = f(a[0], a[1])
    elif n == 3:
        r = f(a[0], a[1], a[2])
    elif n == 4:
        r = f(a[0], a[1], a[2], a[3])
    else:
        r = f(a[0], a[1], a[2], a[3], a[4])
    d = ticks_diff(ticks_us(), t0)
    if LOCK:
        micropython.heap_unlock()
    if name not in acc:
        names.append(name)
        acc[name] = 0
    acc[name] += d
    return r
def nothing():
    pass
for _ in range(R):
    hal.feed(app.model.hop)
    t("empty call", nothing)
    t("hal.ticks_us", hal.ticks_us)
    c = t("clf.step (window)", app.clf.step)
    clf = app.clf
    g = t("gate.step", app.gate.step, c, clf.confidence, clf.activity, app.smoother.out)
    d = t("smoother.step", app.smoother.step, g, clf.confidence)
    t("app._losses", app._losses)
    t("tactile.sense", app.tactile.sense)
    t("app._bad_signal", app._bad_signal)
    q = app.quality
    t("  quality measure", q._measure, clf.ring.buf, clf.base, q.p, q.stats)
    sp = t("speed.step", app.speed.step, d, clf.activity)
    t("motion.window (whole)", app.motion.window, app.actions[d], c, clf.confidence, True, sp)
    t("  hand.update", app.hand.update, app.actions[d], app.tactile.forces, sp)
    t("  servos.update", app.servos.update)
    t("  motion.refresh (writes)", app.motion.refresh)
    t("  tactile.drive", app.tactile.drive)
    t("  motion.drive (writes)", app.motion.drive)
    t("posture.update", app.posture.update, app.servos.pos)
    t("hand.stop (hold path)", app.hand.stop)
    t("tactile.off (hold path)", app.tactile.off)
    hal.feed(app.model.hop)
    t("app.step (whole)", app.step)
print("kernels", kernels.DEFAULT)
for k in names:
    print("%-26s %8.2f" % (k, acc[k] / R))
"""


def fail(msg):
    print("mcu_app_profile.py: " + msg, file=sys.stderr)
    sys.exit(2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kit", type=Path, default=Path(os.environ.get("MCU_EMU_DIR") or mcu_bench.DEFAULT_KIT),
                    help="mcu-emu kit folder (default ../shared/tools/mcu-emu from the repo root)")
    ap.add_argument("--heap-locked", action="store_true", help="time every call with the heap locked")
    ap.add_argument("--target", choices=sorted(mcu_bench.TARGETS), action="append",
                    help="only this target (repeatable; default: both)")
    a = ap.parse_args(argv)
    kit = mcu_bench.kit_or_fail(a.kit, fail)
    with tempfile.TemporaryDirectory(prefix="mcu-prof-") as tmp:
        stage = mcu_bench.stage_device(tmp)
        script = Path(tmp) / "profile.py"
        script.write_text(PROFILE.replace("LOCKED", str(a.heap_locked)))
        for arch, board in mcu_bench.TARGETS.items():
            if a.target is not None and arch not in a.target:
                continue
            print("== %s (%s), k instructions per call" % (arch, board))
            print(mcu_bench.run(kit, board, script, stage, mpy=True).strip())


if __name__ == "__main__":
    main()
