"""Watchdog and software deadline: a loop that stops ends in a still hand.

`Guard(hal, limit_samples, wdt)`:
- `fed()`: the loop calls it after every window processed with a healthy
  pipeline (no exception); it feeds the hardware watchdog `wdt` (an object
  with `feed()`: `machine.WDT` on rp2/ESP32, `microcontroller.watchdog` on
  CircuitPython, None in the simulator or on the desktop) and rearms the
  deadline. A loop that hangs stops feeding: the board resets after
  WDT_TIMEOUT_MS and boots into its saved posture (`device.safety.posture`).
- `tick(n)`: the sampling path (a board's timer IRQ, a polling HAL, the
  simulator) reports `n` samples taken. When `limit_samples` pass without a
  `fed()` (DEADLINE_HOPS hops), it turns every coin motor off at once
  (`hal.motor_duty(r, 0)`, callable from an IRQ); the servos keep the pulse
  the PWM hardware is sending, so the hand is held where it is. `tripped`
  stays set until the loop sees it (`App` then holds the hand).
Allocation-free; counters saturate at `limit_samples` (< 2**30).
"""


class Guard:
    def __init__(self, hal, limit_samples, wdt=None, regions=None):
        if not 1 <= limit_samples < (1 << 29):
            raise ValueError("deadline of %r samples outside 1..2**29" % (limit_samples,))
        self.hal = hal
        self.limit = limit_samples
        self.wdt = wdt
        self.regions = hal.regions if regions is None else regions
        self.since = 0          # samples since the last fed() (saturates at limit)
        self.tripped = False    # the deadline passed since the loop last looked
        self.trips = 0          # deadline trips so far
        self.feeds = 0          # hardware watchdog feeds (saturates below 2**30)

    def fed(self):
        self.since = 0
        w = self.wdt
        if w is not None:
            w.feed()
        if self.feeds < 0x3FFFFFFF:
            self.feeds += 1

    def tick(self, n):
        s = self.since + n
        if s >= self.limit:
            s = self.limit
            if not self.tripped:
                self.tripped = True
                if self.trips < 0x3FFFFFFF:
                    self.trips += 1
                hal = self.hal
                for r in range(self.regions):
                    hal.motor_duty(r, 0)
        self.since = s

    def take_trip(self):
        """True once per deadline trip (the loop acts on it)."""
        if self.tripped:
            self.tripped = False
            return True
        return False
