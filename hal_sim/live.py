"""`python -m hal_sim --live`: the session in the live view (`host.liveview`),
the same view `trainer monitor` shows for a board, here with every class
probability (softmax of the device net's integer logits) and the true hand.

`run_live(world, seconds, model, ...)` is `session.run_inprocess` with the
view fed after every window; `snapshot` (a PNG path) runs headless and
writes the view at the end. Returns (app, log) like `run_inprocess`.
"""

import numpy as np

from hal_sim.hal import SimHAL
from hal_sim.timeline import WindowLog


def probabilities(app, model):
    """Class probabilities of the last window: softmax of the device's logits
    (`device.dsp.network.mlp` leaves them in out[:n_out], scaled by 2**(8+F2) x 16)."""
    k = model.n_out
    z = np.asarray(app.clf.out[:k], dtype=np.float64) / float(1 << (8 + model.dims[5])) / 16.0
    e = np.exp(z - z.max())
    return e / e.sum()


def run_live(world, seconds, model, block=None, pacer=None, snapshot=None, span_s=5.0, title=""):
    from device.app import App
    from host.liveview import LiveData, LiveView
    hal = SimHAL(world, block=block or model.hop, pacer=pacer)
    app = App(hal, model=model)
    app.start()
    data = LiveData(model.class_names, world.channels, world.fs, span_s=span_s,
                    channel_names=getattr(world.emg, "channel_names", None) or getattr(
                        world.subject, "muscles", None),
                    servo_names=world.hand.cfg.SERVO_NAMES, region_names=world.hand.cfg.REGION_NAMES)
    view = LiveView(data, title=title or "python -m hal_sim --live", headless=snapshot is not None,
                    note="simulated, in process")
    world.record_emg = True
    end = int(round(seconds * world.fs))
    log = WindowLog()
    try:
        while world.t < end:
            if app.step():
                log.add(world, app.decision, app.raw_class, app.confidence, app.angles, app.duty,
                        app.hold, app.forces)
                for x in world.emg_blocks:
                    data.add_emg(data.emg_t + 1, x)
                del world.emg_blocks[:]
                data.add_window(world.t / world.fs, app.decision, app.raw_class,
                                app.confidence / 16384.0, hold=app.hold,
                                probs=probabilities(app, model), angles=world.angles,
                                forces=world.forces, vibration=world.vibration)
                view.update()
                if view.closed():
                    break
    finally:
        world.record_emg = False
        if snapshot is not None:
            view.save(snapshot)
        view.close()
    return app, log, view
