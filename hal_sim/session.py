"""Run the unchanged device application on a simulated world and score it.

`run_inprocess` drives `device.app.App` with a `SimHAL` in this interpreter;
`hal_sim.bridge` (used by `--interpreter micropython`) runs the same device
files inside `micropython` and reports windows the same way. Either way every
processed window is logged (`timeline.WindowLog`) and `summarize` turns the
log into the figures `python -m hal_sim` prints.
"""

import time

import numpy as np

from device import config
from hal_sim import metrics
from hal_sim.hal import SimHAL
from hal_sim.timeline import WindowLog

PROGRESS_EVERY_S = 0.1           # wall seconds between progress-line updates (TTY)
PROGRESS_EVERY_SIM_S = 2.0       # simulated seconds between progress lines (not a TTY)


def load_weights(path=None):
    """device.model.Model of the shipped weights, or of the weights module at `path`."""
    from device import model as dmodel
    if path is None:
        import device.trained.weights as mod
    else:
        from host.pyfile import import_file
        try:
            mod = import_file(path)     # errors name the file, never an internal module
        except SyntaxError as e:
            raise dmodel.WeightsError("%s is not valid Python (line %s): the file is corrupt"
                                      % (path, e.lineno)) from None
    m = dmodel.load_model(mod)
    m.module = mod
    return m


class Progress:
    """Live one-line status on `stream` (carriage-return updates on a TTY)."""

    def __init__(self, stream, class_names, fs, total_s):
        self.stream = stream
        self.names = class_names
        self.fs = fs
        self.total_s = total_s
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self._last_wall = 0.0
        self._last_sim = -1e9
        self._width = 0

    def update(self, world, decision, cmd_dd, duty, hold, force=False):
        now = time.perf_counter()
        sim = world.t / self.fs
        if not force:
            if self.tty and now - self._last_wall < PROGRESS_EVERY_S:
                return
            if not self.tty and sim - self._last_sim < PROGRESS_EVERY_SIM_S:
                return
        self._last_wall, self._last_sim = now, sim
        a = world.angles
        f = world.forces
        v = world.vibration
        g = world.gesture
        line = ("t %6.2f/%.0fs  script %-9s decision %-9s%s  thumb %5.1f fingers %5.1f wrist %5.1f deg"
                "  F %4.1f %4.1f %4.1f N  vib %3.0f %3.0f %3.0f %%" % (
                    sim, self.total_s, self.names[g] if g >= 0 else "?", self.names[decision],
                    " HOLD" if hold else "", a[0], a[1], a[2], f[0], f[1], f[2],
                    100 * v[0], 100 * v[1], 100 * v[2]))
        if self.tty:
            pad = max(0, self._width - len(line))
            self.stream.write("\r" + line + " " * pad)
            self._width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def run_inprocess(world, seconds, model=None, cfg=None, block=None, pacer=None, progress=None,
                  push="dma"):
    """Run App on `world` for `seconds` simulated seconds. Returns (app, log)."""
    from device.app import App
    if model is None:
        model = load_weights()
    hal = SimHAL(world, block=block or model.hop, pacer=pacer, push=push)
    app = App(hal, model=model, cfg=cfg)
    app.start()
    end = int(round(seconds * world.fs))
    log = WindowLog()
    while world.t < end:
        if app.step():
            log.add(world, app.decision, app.raw_class, app.confidence, app.angles, app.duty,
                    app.hold, app.forces)
            if progress is not None:
                progress.update(world, app.decision, app.angles, app.duty, app.hold)
    return app, log


def summarize(world, log, class_names, wall_s, rest=config.REST):
    """Figures of a finished run (a dict; JSON-ready)."""
    a = log.arrays()
    fs = world.fs
    tr = world.transitions
    acc, acc_all, n_ok, n_all = metrics.accuracy(a["t"], a["truth"], a["decision"], tr, fs)
    raw_acc, _, _, _ = metrics.accuracy(a["t"], a["truth"], a["raw"], tr, fs)
    delays = metrics.onset_delays(a["t"], a["decision"], tr, fs, rest=rest, end=world.t)
    med = metrics.median_delay(delays)
    raw_med = metrics.median_delay(metrics.onset_delays(a["t"], a["raw"], tr, fs, rest=rest, end=world.t))
    sim_s = world.t / fs
    hand = world.hand
    res = {
        "decision_accuracy": round(acc, 4),
        "decision_accuracy_all_windows": round(acc_all, 4),
        "raw_accuracy": round(raw_acc, 4),
        "settle_ms": metrics.SETTLE_MS,
        "windows": len(log),
        "windows_scored": n_ok,
        "median_onset_delay_ms": round(med, 1) if np.isfinite(med) else None,
        "onset_delays_ms": [None if d is None else round(d, 1) for _, _, d in delays],
        "onset_gestures": [class_names[g] for _, g, _ in delays],
        "onsets_missed": sum(1 for _, _, d in delays if d is None),
        "false_movements": metrics.false_onsets(a["truth"], a["decision"], rest),
        "false_movements_per_min": round(60.0 * metrics.false_onsets(a["truth"], a["decision"], rest)
                                         / max(world.t / fs, 1e-9), 2),
        "median_raw_onset_delay_ms": round(raw_med, 1) if np.isfinite(raw_med) else None,
        "sim_seconds": round(sim_s, 3),
        "wall_seconds": round(wall_s, 3),
        "speed_x_realtime": round(sim_s / wall_s, 1) if wall_s > 0 else None,
        "servo_limit_violations": int(world.servo_limit_violations),
        "slew_violations": len(world.slew.violations),      # hal_sim.invariants: must be 0
        "motor_overvolt_ms": round(1000 * world.motor_overvolt_s, 1),
        "hold_windows": int(a["hold"].sum()) if len(log) else 0,
        "final": {
            "angles_deg": [round(x, 1) for x in world.angles],
            "closure_pct": [round(100 * hand.closure(i), 1) for i in range(2)],
            "forces_n": [round(x, 2) for x in world.forces],
            "vibration": [round(x, 3) for x in world.vibration],
            "holding_object": bool(hand.holding),
        },
    }
    return res


def format_summary(res, class_names):
    lines = []
    lines.append("decision accuracy %.1f %% of %d windows (excluding %d ms after each change; "
                 "all windows: %.1f %%, raw classifier: %.1f %%)"
                 % (100 * res["decision_accuracy"], res["windows_scored"], res["settle_ms"],
                    100 * res["decision_accuracy_all_windows"], 100 * res["raw_accuracy"]))
    ds = ["%s %s" % (g, "missed" if d is None else "%.0f" % d)
          for g, d in zip(res["onset_gestures"], res["onset_delays_ms"])]
    med = res["median_onset_delay_ms"]
    raw = res["median_raw_onset_delay_ms"]
    lines.append("onset delay (ms): median %s, %d missed (raw classifier alone: median %s); %s"
                 % ("n/a" if med is None else "%.0f" % med, res["onsets_missed"],
                    "n/a" if raw is None else "%.0f" % raw, ", ".join(ds)))
    if "false_movements" in res:
        lines.append("false movements (the hand starting a movement that was not asked for): %d, %.1f/min"
                     % (res["false_movements"], res["false_movements_per_min"]))
    f = res["final"]
    lines.append("final: thumb %.1f deg (%.0f %% closed), fingers %.1f deg (%.0f %% closed), wrist %.1f deg"
                 % (f["angles_deg"][0], f["closure_pct"][0], f["angles_deg"][1], f["closure_pct"][1],
                    f["angles_deg"][2]))
    lines.append("final forces %s N, vibration %s (1 = rated), object held: %s"
                 % (" / ".join("%.2f" % x for x in f["forces_n"]),
                    " / ".join("%.2f" % x for x in f["vibration"]), "yes" if f["holding_object"] else "no"))
    lines.append("servo limit violations %d, slew violations %d, motor over-voltage %.0f ms, hold windows %d"
                 % (res["servo_limit_violations"], res.get("slew_violations", 0), res["motor_overvolt_ms"],
                    res["hold_windows"]))
    lines.append("simulated %.1f s in %.2f s wall (%.0fx real time)"
                 % (res["sim_seconds"], res["wall_seconds"], res["speed_x_realtime"] or 0))
    return "\n".join(lines)
