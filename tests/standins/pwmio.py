"""Stand-in `pwmio` for CircuitPython HAL tests: records frequency and duty range,
rejects duty outside 0..65535 and non-PWM pins."""

outputs = {}


class PWMOut:
    def __init__(self, pin, *, duty_cycle=0, frequency=500, variable_frequency=False):
        if not getattr(pin, "pwm", False):
            raise ValueError("%r has no PWM" % (pin,))
        if pin.name in outputs:
            raise ValueError("%r in use" % (pin,))
        if not isinstance(frequency, int) or not 1 <= frequency <= 10000000:
            raise ValueError("frequency %r" % (frequency,))
        self.pin = pin
        self.frequency = frequency
        self._d = 0
        self.dmin = 65536
        self.dmax = -1
        self.writes = 0
        outputs[pin.name] = self
        self.duty_cycle = duty_cycle

    @property
    def duty_cycle(self):
        return self._d

    @duty_cycle.setter
    def duty_cycle(self, d):
        if not isinstance(d, int) or not 0 <= d <= 65535:
            raise ValueError("%r: duty_cycle %r outside 0..65535" % (self.pin, d))
        self._d = d
        self.writes += 1
        if d < self.dmin:
            self.dmin = d
        if d > self.dmax:
            self.dmax = d

    def deinit(self):
        outputs.pop(self.pin.name, None)
