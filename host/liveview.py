"""The live view people calibrating a hand watch: EMG of each channel, class
probabilities and the decision, servo angles, forces and vibration.

`LiveData` keeps the last `span_s` seconds (board sample time) of what
arrives; `LiveView` draws it with matplotlib (a window, or headless with the
Agg backend for `--snapshot FILE.png`). Fed by `trainer monitor` (a board's
sample and state frames) and `python -m hal_sim --live` (the in-process
session). Redraws are throttled to `REDRAW_S` of wall time (10 per second)
and blitted: the axes are fixed (time runs -span..0 s, "now" at the right;
each EMG channel scaled to its band), so only the data artists are redrawn.

Units: EMG in raw ADC counts, time in seconds of board samples, angles in
degrees, forces in newtons, vibration and probabilities 0..1.
"""

import collections
import time

import numpy as np

REDRAW_S = 0.1                  # wall seconds between redraws (10 per second)
SPAN_S = 5.0                    # seconds of history shown


NON_INTERACTIVE = ("agg", "pdf", "ps", "svg", "pgf", "cairo", "template")


class NoDisplay(RuntimeError):
    """A live window was asked for where none can open."""


def check_display(headless):
    """NoDisplay unless a window can open (or `headless`); ImportError without matplotlib."""
    import matplotlib
    if headless:
        return
    import matplotlib.pyplot  # noqa: F401  (picks the backend)
    if matplotlib.get_backend().lower() in NON_INTERACTIVE:
        raise NoDisplay("no window can open here (matplotlib backend %s, no display?): "
                        "use --snapshot FILE.png" % matplotlib.get_backend())


class LiveData:
    def __init__(self, class_names, channels, fs, span_s=SPAN_S, channel_names=None,
                 servo_names=("thumb", "fingers", "wrist"), region_names=("thumb", "index", "little")):
        self.class_names = list(class_names)
        self.channels = int(channels)
        self.fs = float(fs)
        self.span_s = float(span_s)
        self.channel_names = list(channel_names or ["ch%d" % i for i in range(channels)])
        self.servo_names = list(servo_names)
        self.region_names = list(region_names)
        n = int(self.span_s * self.fs)
        self.emg = np.zeros((n, self.channels))
        self.emg_t = -1                 # sample index of the newest EMG sample (-1: none yet)
        self.emg_samples = 0
        self.windows = collections.deque(maxlen=4096)    # (t s, decision, raw, conf, hold)
        self.angles = collections.deque(maxlen=4096)     # (t s, [deg])
        self.forces = collections.deque(maxlen=4096)     # (t s, [N])
        self.probs = None               # latest class probabilities (None: only the top one known)
        self.vibration = None           # latest [0..1] per region
        self.n_windows = 0
        self.t = 0.0                    # board time of the newest data (s)

    def add_emg(self, first, counts):
        """Samples `counts` [n, C] whose first has board sample index `first`."""
        counts = np.asarray(counts, dtype=np.float64)
        n = len(counts)
        if n == 0:
            return
        size = len(self.emg)
        if self.emg_t >= 0 and first > self.emg_t + 1:      # a gap: shown as flat zeros
            gap = min(first - self.emg_t - 1, size)
            self.emg = np.roll(self.emg, -gap, axis=0)
            self.emg[-gap:] = np.nan
        if n >= size:
            self.emg[:] = counts[-size:]
        else:
            self.emg = np.roll(self.emg, -n, axis=0)
            self.emg[-n:] = counts
        self.emg_t = first + n - 1
        self.emg_samples += n
        self.t = max(self.t, (self.emg_t + 1) / self.fs)

    def add_window(self, t_s, decision, raw, confidence, hold=False, probs=None, angles=None,
                   forces=None, vibration=None):
        """One classified window at board time `t_s`; `confidence` 0..1 of `raw`."""
        self.windows.append((t_s, decision, raw, confidence, bool(hold)))
        if probs is not None:
            self.probs = np.asarray(probs, dtype=float)
        else:
            p = np.full(len(self.class_names), np.nan)
            if 0 <= raw < len(p):
                p[raw] = confidence
            self.probs = p
        if angles is not None:
            self.angles.append((t_s, list(angles)))
        if forces is not None:
            self.forces.append((t_s, list(forces)))
        if vibration is not None:
            self.vibration = list(vibration)
        self.n_windows += 1
        self.t = max(self.t, t_s)


class LiveView:
    """The figure; `update()` redraws if REDRAW_S passed (or `force`)."""

    def __init__(self, data, title="", headless=False, note="", prob_title="class probability"):
        import matplotlib
        if headless:
            matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt
        check_display(headless)
        self.plt = plt
        self.data = data
        self.headless = headless
        self.note = note
        self.redraws = 0
        self.draw_s = 0.0
        self._last = 0.0
        d = data
        fig = plt.figure(figsize=(12, 8))
        self.fig = fig
        gs = fig.add_gridspec(4, 3, height_ratios=(2.2, 1, 1, 1), width_ratios=(3, 3, 2),
                              hspace=0.45, wspace=0.3)
        self.ax_emg = fig.add_subplot(gs[0, :2])
        self.ax_dec = fig.add_subplot(gs[1, :2], sharex=self.ax_emg)
        self.ax_ang = fig.add_subplot(gs[2, :2], sharex=self.ax_emg)
        self.ax_frc = fig.add_subplot(gs[3, :2], sharex=self.ax_emg)
        self.ax_prob = fig.add_subplot(gs[0:2, 2])
        self.ax_vib = fig.add_subplot(gs[2:4, 2])
        fig.suptitle(title)
        self.ax_emg.set_title("EMG (each channel minus its mean, scaled to its band; "
                              "peak counts in the legend)", fontsize=9)
        self.emg_lines = [self.ax_emg.plot([], [], lw=0.6, label=n)[0] for n in d.channel_names]
        self.ax_dec.set_title("decision (line) and raw classifier class (dots)", fontsize=9)
        self.dec_line, = self.ax_dec.step([], [], where="post", color="k", lw=1.2)
        self.raw_pts, = self.ax_dec.plot([], [], ".", ms=3, color="tab:orange")
        self.ax_dec.set_yticks(range(len(d.class_names)))
        self.ax_dec.set_yticklabels(d.class_names, fontsize=7)
        self.ax_dec.set_ylim(-1.5, len(d.class_names) - 0.5)
        self.ax_ang.set_title("servo angles (deg)", fontsize=9)
        self.ang_lines = [self.ax_ang.plot([], [], label=n)[0] for n in d.servo_names]
        self.ax_ang.set_ylim(-5, 185)
        self.ax_ang.legend(loc="upper left", fontsize=7, ncol=3)
        self.ax_frc.set_title("fingertip forces (N)", fontsize=9)
        self.frc_lines = [self.ax_frc.plot([], [], label=n)[0] for n in d.region_names]
        self.ax_frc.set_ylim(-0.2, 7)
        self.ax_frc.legend(loc="upper left", fontsize=7, ncol=3)
        self.ax_frc.set_xlabel("board time (s, 0 = now)")
        self.ax_emg.set_xlim(-d.span_s, 0)
        self.ax_emg.set_ylim(-d.channels + 0.4, 0.6)
        self.ax_emg.set_yticks([-c for c in range(d.channels)])
        self.ax_emg.set_yticklabels(d.channel_names, fontsize=7)
        k = len(d.class_names)
        self.prob_bars = self.ax_prob.barh(range(k), np.zeros(k), color="tab:blue")
        self.ax_prob.set_yticks(range(k))
        self.ax_prob.set_yticklabels(d.class_names, fontsize=8)
        self.ax_prob.set_xlim(0, 1)
        self.ax_prob.invert_yaxis()
        self.ax_prob.set_title(prob_title, fontsize=9)
        r = len(d.region_names)
        self.vib_bars = self.ax_vib.bar(range(r), np.zeros(r), color="tab:red")
        self.ax_vib.set_xticks(range(r))
        self.ax_vib.set_xticklabels(d.region_names, fontsize=7, rotation=12)
        self.ax_vib.set_ylim(0, 1.05)
        self.ax_vib.set_title("vibration (of rated)", fontsize=9)
        self.status = fig.text(0.01, 0.01, "", fontsize=8, family="monospace")
        self.emg_scale = [self.ax_emg.text(-d.span_s, -c + 0.38, "", fontsize=7, va="top")
                          for c in range(d.channels)]
        self.artists = (self.emg_lines + self.emg_scale + [self.dec_line, self.raw_pts]
                        + self.ang_lines + self.frc_lines + list(self.prob_bars)
                        + list(self.vib_bars) + [self.status])
        for a in self.artists:
            a.set_animated(True)
        self._bg = None
        fig.canvas.mpl_connect("draw_event", self._on_draw)
        if not headless:
            plt.ion()
            plt.show(block=False)
            plt.pause(0.01)
        else:
            fig.canvas.draw()

    def _on_draw(self, event):
        """A full draw (first, resize): keep the static background for blitting."""
        self._bg = self.fig.canvas.copy_from_bbox(self.fig.bbox)
        self._draw_artists()

    def _draw_artists(self):
        for a in self.artists:
            self.fig.draw_artist(a)

    def closed(self):
        return not self.headless and not self.plt.fignum_exists(self.fig.number)

    def update(self, force=False):
        now = time.perf_counter()
        if not force and now - self._last < REDRAW_S:
            return False
        self._last = now
        self._set_data()
        t0 = time.perf_counter()
        canvas = self.fig.canvas
        if self._bg is None:
            canvas.draw()
        else:
            canvas.restore_region(self._bg)
            self._draw_artists()
            canvas.blit(self.fig.bbox)
        if not self.headless:
            canvas.flush_events()
        self.draw_s += time.perf_counter() - t0
        self.redraws += 1
        return True

    def _set_data(self):
        d = self.data
        now = d.t
        t_start = now - d.span_s
        if d.emg_t >= 0:
            n = len(d.emg)
            t = (d.emg_t + 1 - n + np.arange(n)) / d.fs - now
            ok = np.isfinite(d.emg).any()
            x = d.emg - np.nanmean(d.emg, axis=0) if ok else d.emg
            for c, line in enumerate(self.emg_lines):
                peak = np.nanmax(np.abs(x[:, c])) if ok else 0.0
                peak = peak if peak > 0 else 1.0
                line.set_data(t, x[:, c] * (0.45 / peak) - c)
                self.emg_scale[c].set_text("%s  +/-%.0f" % (d.channel_names[c], peak))
        w = [r for r in d.windows if r[0] >= t_start]
        if w:
            tw = [r[0] - now for r in w]
            self.dec_line.set_data(tw, [r[1] for r in w])
            self.raw_pts.set_data(tw, [r[2] for r in w])
        for lines, hist in ((self.ang_lines, d.angles), (self.frc_lines, d.forces)):
            h = [r for r in hist if r[0] >= t_start]
            if h:
                tt = [r[0] - now for r in h]
                for i, line in enumerate(lines):
                    line.set_data(tt, [r[1][i] if i < len(r[1]) else np.nan for r in h])
        if d.probs is not None:
            dec = d.windows[-1][1] if d.windows else -1
            for i, b in enumerate(self.prob_bars):
                p = d.probs[i] if i < len(d.probs) else np.nan
                b.set_width(0 if not np.isfinite(p) else p)
                b.set_color("tab:green" if i == dec else "tab:blue")
        if d.vibration is not None:
            for i, b in enumerate(self.vib_bars):
                b.set_height(d.vibration[i] if i < len(d.vibration) else 0)
        last = d.windows[-1] if d.windows else None
        self.status.set_text("t %.2f s  windows %d  EMG samples %d  decision %s%s  %s" % (
            d.t, d.n_windows, d.emg_samples,
            d.class_names[last[1]] if last and 0 <= last[1] < len(d.class_names) else "-",
            "  HOLD" if last and last[4] else "", self.note))

    def save(self, path):
        self._set_data()
        for a in self.artists:
            a.set_animated(False)       # savefig draws everything once
        self.fig.savefig(path, dpi=90)
        for a in self.artists:
            a.set_animated(True)

    def close(self):
        self.plt.close(self.fig)
