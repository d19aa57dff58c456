"""`trainer monitor` on a simulated board (hal_sim --board-pty), `python -m
hal_sim --live --snapshot`, and the live view's data buffer."""

import argparse

import numpy as np
import pytest

from host.liveview import LiveData
from test_record import start_board, stop

pytest.importorskip("matplotlib")


def monitor_args(port, png, **kw):
    a = dict(port=port, mode="stream", seconds=3.0, snapshot=str(png), span=2.0,
             samples_per_frame=32, baud=921600, sim_script=True)
    a.update(kw)
    return argparse.Namespace(**a)


def _png(path):
    with open(path, "rb") as fh:
        return fh.read(8) == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("mode", ["stream", "run"])
def test_monitor_snapshot_from_a_simulated_board(mode, tmp_path, capsys):
    from trainer import link as L
    from trainer.monitor import run_monitor
    board, pty = start_board("--speed", "4")
    png = tmp_path / ("m_%s.png" % mode)
    try:
        assert run_monitor(monitor_args(pty, png, mode=mode)) == 0
        out = capsys.readouterr().out
        # the board answers as before and is back in its own mode (not streaming, no STATE frames)
        link = L.Link(pty)
        info = link.hello()
        assert info["mode"] == 0          # MODE_IDLE: what a board_pty starts in
        link.poll()
        link.close()
    finally:
        stop(board)
    assert _png(png)
    line = [ln for ln in out.splitlines() if ln.startswith("monitor:")][0]
    nums = [float(w) for w in line.replace(",", " ").split() if w.replace(".", "").isdigit()]
    board_s, samples, windows = nums[0], nums[1], nums[2]
    assert board_s >= 3.0
    assert windows >= 3.0 * 2000 / 64 * 0.8          # one state frame per window
    if mode == "stream":
        assert samples >= 3.0 * 2000                  # every EMG sample of those seconds
    else:
        assert samples == 0                           # RUN carries no samples


def test_hal_sim_live_snapshot(tmp_path, capsys):
    from hal_sim.__main__ import main
    png = tmp_path / "live.png"
    assert main(["--fast", "--seconds", "3", "--snapshot", str(png), "--quiet"]) == 0
    assert _png(png) and "snapshot" in capsys.readouterr().out


def test_live_data_keeps_the_last_span_and_shows_gaps():
    d = LiveData(["rest", "open"], 2, 100, span_s=1.0)
    d.add_emg(0, np.ones((60, 2)))
    d.add_emg(60, 2 * np.ones((60, 2)))
    assert d.emg.shape == (100, 2) and d.emg_t == 119 and d.emg_samples == 120
    assert (d.emg[:40] == 1).all() and (d.emg[40:] == 2).all()
    d.add_emg(130, 3 * np.ones((10, 2)))              # 10 samples lost: blank, not filled in
    assert np.isnan(d.emg[-20:-10]).all() and (d.emg[-10:] == 3).all()
    d.add_window(1.4, 1, 1, 0.75)
    assert np.isnan(d.probs[0]) and d.probs[1] == 0.75 and d.t == 1.4


def test_hal_sim_live_probabilities_follow_the_device_decision():
    from hal_sim import live, session
    from hal_sim.world import World
    from device.app import App
    model = session.load_weights()
    from hal_sim.hal import SimHAL
    world = World(seed=2, fs=model.fs)
    app = App(SimHAL(world, block=model.hop), model=model)
    app.start()
    agree = total = 0
    while world.t < 4 * world.fs:
        if app.step():
            p = live.probabilities(app, model)
            assert abs(p.sum() - 1) < 1e-9
            total += 1
            agree += int(np.argmax(p) == app.raw_class)
            assert abs(p[app.raw_class] - app.confidence / 16384.0) < 0.02
    assert agree == total > 100


def test_no_display_is_a_clear_error():
    import matplotlib
    from host.liveview import LiveView, NoDisplay
    matplotlib.use("Agg", force=True)          # what a machine without a display gets
    with pytest.raises(NoDisplay, match="--snapshot"):
        LiveView(LiveData(["rest"], 1, 100), headless=False)
