"""`Board.__init__`'s body (`device.link.board_loop`): boot-only, so a board
compiling device/ from .py forgets it once its Board is built
(`device.board_main`)."""

from device.link import frames as P
from device import hand_config
from device.link.stream_mode import StreamMode


def init(self, link, model, hal, app, flags, firmware, cfg, mode, boot_error):
    """Set up Board `self` (arguments: `Board`)."""
    from device.link.board_loop import REGIONS, SERVOS, STALE_US
    if model is None:
        from device import model as _model
        import device.trained.weights
        model = _model.load_model(device.trained.weights)
    self.link = link
    self.model = model
    self.hal = hal
    self.cfg = cfg
    self.enc = P.Encoder()
    self.dec = P.Decoder()
    self.rx = bytearray(64)
    if hal is not None and app is None and not boot_error:
        from device.app import App
        app = App(hal, model, cfg)
    self.app = app
    self.stream = StreamMode(hal, link, self.enc, app) if hal is not None and not boot_error else None
    self.mode = P.MODE_IDLE
    self.state_every_window = False
    self.flags = flags | (P.IF_CLASSIFY_STREAM if self.stream is not None else 0)
    if boot_error:
        self.flags = (self.flags & ~P.IF_HIL) | P.IF_BOOT_ERROR
    self._hil_app = None
    ch = hal.channels if hal is not None else model.channels
    fs = hal.fs if hal is not None else model.fs
    amin = hal.adc_min if hal is not None else model.adc_min
    amax = hal.adc_max if hal is not None else model.adc_max
    self.info_base = (ch, fs, amin, amax,
                      hal.servos if hal is not None else SERVOS,
                      hal.regions if hal is not None else REGIONS)
    self.firmware = firmware
    self.done = False
    self.last_error = None
    self._pending_hil = False
    # a board whose home mode is RUN (boards/*/main.py): see the module docstring
    self.home = mode
    self.standalone = mode == P.MODE_RUN and hal is not None
    self.link_faults = 0            # link faults so far
    self.malformed = 0              # intact frames whose payload broke its layout (NAKed)
    self._fault_run = 0             # ... since the last frame handled without one
    self.offline = False            # MAX_LINK_FAULTS reached: the link is no longer read
    self.repl_escape = bool(getattr(link, "repl_escape", False))
    self.stale_us = STALE_US
    c = cfg if cfg is not None else hand_config
    self.host_timeout_us = c.HOST_TIMEOUT_MS * 1000
    self.boot_error = boot_error    # the application did not start: why (INFO carries it)
    self._esc = False
    self._rx_t = 0
    self._hil_fault = None
    self._link_due = True
    self._since_poll = 0
    if mode == P.MODE_RUN:
        self._enter(P.MODE_RUN)
    elif mode == P.MODE_HIL:
        self.mode = P.MODE_HIL
        self._pending_hil = True
