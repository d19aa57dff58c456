"""Status codes of `hal.status(code)` and the posture-store fault blink.

Codes: STATUS_OFF 0 (stopped), STATUS_RUN 1 (running: LED on), STATUS_HOLD 2
(hold/fault: LED off), 3 the on phase of the boot-error blink
(`device.board_main.STATUS_BOOT_ERROR`), STATUS_STORE_ON 4 / STATUS_STORE_OFF
5 the inverted phases of the store-fault blink (LED on / off).

Store fault (the posture store's last write failed, `device.posture`):
`StoreFaultBlink.step` once per window inverts the LED twice for
STORE_BLINK_US every STORE_BLINK_PERIOD_US (a running hand's steady light
goes dark twice, a holding hand's dark LED flashes twice), so run and hold
still read as before. It calls `hal.status` only when the phase changes and
allocates nothing.
"""

STATUS_OFF = 0
STATUS_RUN = 1
STATUS_HOLD = 2
STATUS_STORE_ON = 4
STATUS_STORE_OFF = 5
STORE_BLINK_PERIOD_US = 2000000     # one pattern of two inverted phases per this
STORE_BLINK_US = 128000             # length of each inverted phase (and of the gap between)


class StoreFaultBlink:
    def __init__(self, hal, hop_us):
        self.hal = hal
        p = STORE_BLINK_PERIOD_US // hop_us
        self.period = p if p > 3 else 4                 # windows per pattern
        b = STORE_BLINK_US // hop_us
        self.on = b if b > 0 else 1                     # windows per inverted phase
        self.k = 0
        self.shown = -1             # the code this blink last sent, -1: the normal display

    def step(self, failing, hold):
        """Once per window: `failing` the store fault, `hold` the app's hold."""
        if not failing:
            self.k = 0
            if self.shown >= 0:
                self.shown = -1
                self.hal.status(STATUS_HOLD if hold else STATUS_RUN)
            return
        k = self.k
        on = self.on
        inv = k < on or (2 * on <= k < 3 * on)
        self.k = k + 1 if k + 1 < self.period else 0
        if inv:
            code = STATUS_STORE_ON if hold else STATUS_STORE_OFF
            if code != self.shown:
                self.shown = code
                self.hal.status(code)
        elif self.shown >= 0:
            self.shown = -1
            self.hal.status(STATUS_HOLD if hold else STATUS_RUN)
