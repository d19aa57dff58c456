"""Per-window log of a run and its timeline plot (matplotlib, imported lazily).

One row per processed window: `t` (sample index at which the decision was
available), `truth` (scripted gesture then), the device's `decision`,
`raw` class and `conf` (Q14), commanded servo angles (deg, from the device),
the simulated horn angles (deg), region forces (N, simulated), the device's
force estimate (N, from its FSR calibration), motor duty (0..65535),
vibration amplitude (1.0 = rated) and the hold flag.
"""

import numpy as np

FIELDS = ("t", "truth", "decision", "raw", "conf", "hold")
VEC_FIELDS = ("cmd_deg", "angle_deg", "force_n", "est_force_n", "duty", "vibration")


class WindowLog:
    def __init__(self):
        self.rows = {k: [] for k in FIELDS + VEC_FIELDS}

    def add(self, world, decision, raw, conf, cmd_dd, duty, hold, est_force_mn=None):
        r = self.rows
        r["t"].append(world.t)
        r["truth"].append(world.gesture)
        r["decision"].append(decision)
        r["raw"].append(raw)
        r["conf"].append(conf)
        r["hold"].append(bool(hold))
        r["cmd_deg"].append([a / 10.0 for a in cmd_dd])
        r["angle_deg"].append(world.angles)
        r["force_n"].append(world.forces)
        r["est_force_n"].append([f / 1000.0 for f in est_force_mn] if est_force_mn is not None
                                else [np.nan] * len(duty))
        r["duty"].append(list(duty))
        r["vibration"].append(world.vibration)

    def __len__(self):
        return len(self.rows["t"])

    def arrays(self):
        out = {}
        for k in FIELDS:
            out[k] = np.asarray(self.rows[k])
        for k in VEC_FIELDS:
            v = self.rows[k]
            out[k] = np.asarray(v, dtype=float) if v else np.zeros((0, 3))
        return out


def plot(path, log, fs, class_names, emg=None, transitions=(), title="", servo_names=None,
         region_names=None, emg_names=None, faults=()):
    """Write a timeline PNG: EMG, script vs decisions, angles, forces, vibration;
    `faults`: (start s, seconds, label) of injected electrode faults, shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = log.arrays()
    t = a["t"] / fs
    servo_names = servo_names or ("thumb", "fingers", "wrist")
    region_names = region_names or ("thumb", "index/middle", "ring/little")
    fig, ax = plt.subplots(5, 1, figsize=(13, 11), sharex=True,
                           gridspec_kw={"height_ratios": [2.2, 1.4, 1.4, 1.2, 1.0]})
    colors = ("tab:blue", "tab:orange", "tab:green")
    # 1: EMG
    if emg is not None and len(emg):
        x = np.asarray(emg, dtype=float)
        te = np.arange(len(x)) / fs
        step = max(1, len(x) // 40000)
        spread = max(200.0, 6 * float(np.std(x - np.median(x, axis=0))))
        for c in range(x.shape[1]):
            name = emg_names[c] if emg_names else "ch%d" % c
            ax[0].plot(te[::step], x[::step, c] - np.median(x[:, c]) + c * spread, lw=0.3,
                       color=colors[c % 3], label=name)
        ax[0].set_yticks([c * spread for c in range(x.shape[1])])
        ax[0].set_yticklabels([emg_names[c] if emg_names else "ch%d" % c for c in range(x.shape[1])])
        ax[0].set_ylabel("EMG (counts,\noffset per channel)")
    else:
        ax[0].text(0.5, 0.5, "EMG not recorded", transform=ax[0].transAxes, ha="center")
    # 2: script vs decisions
    k = len(class_names)
    ax[1].step(t, a["truth"], where="post", color="0.3", lw=2.5, alpha=0.5, label="script")
    ax[1].step(t, a["decision"], where="post", color="tab:red", lw=1.2, label="decision")
    ax[1].plot(t, a["raw"], ".", ms=2, color="tab:purple", alpha=0.5, label="raw class")
    if a["hold"].any():
        ax[1].fill_between(t, -0.5, k - 0.5, where=a["hold"], color="red", alpha=0.1, label="hold")
    ax[1].set_yticks(range(k))
    ax[1].set_yticklabels(class_names)
    ax[1].set_ylim(-0.5, k - 0.5)
    ax[1].legend(loc="upper right", fontsize=8, ncol=4)
    # 3: angles
    for i in range(min(3, a["angle_deg"].shape[1])):
        ax[2].plot(t, a["angle_deg"][:, i], color=colors[i], label=servo_names[i] + " (horn)")
        ax[2].plot(t, a["cmd_deg"][:, i], "--", color=colors[i], lw=0.8, label=servo_names[i] + " (commanded)")
    ax[2].set_ylabel("servo angle (deg)")
    ax[2].set_ylim(-5, 185)
    ax[2].legend(loc="upper right", fontsize=7, ncol=3)
    # 4: forces
    for r in range(a["force_n"].shape[1]):
        ax[3].plot(t, a["force_n"][:, r], color=colors[r % 3], label=region_names[r])
        if np.isfinite(a["est_force_n"]).any():
            ax[3].plot(t, a["est_force_n"][:, r], ":", color=colors[r % 3], lw=0.8)
    ax[3].set_ylabel("force (N)\n(dotted: device estimate)")
    ax[3].legend(loc="upper right", fontsize=8)
    # 5: vibration
    for r in range(a["vibration"].shape[1]):
        ax[4].plot(t, a["vibration"][:, r], color=colors[r % 3], label=region_names[r])
    ax[4].set_ylabel("vibration\n(1 = rated)")
    ax[4].set_xlabel("time (s)")
    for s, g in transitions:
        if s > 0:
            for axis in ax:
                axis.axvline(s / fs, color="0.7", lw=0.6, zorder=0)
    for f0, fd, label in faults:
        for axis in ax:
            axis.axvspan(f0, f0 + fd, color="tab:red", alpha=0.08, zorder=0)
        ax[0].text(f0, 1.0, label, transform=ax[0].get_xaxis_transform(), fontsize=7,
                   color="tab:red", va="bottom")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
