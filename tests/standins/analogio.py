"""Stand-in `analogio` for CircuitPython HAL tests: AnalogIn on analog pins only.
`source(key, n)` gives `value` (0..65535); key is the pin number (A3 -> 3)."""

inputs = {}


def _default(key, n):
    k = (n * 5 + key * 3) % 40
    a = (k if k < 20 else 40 - k) - 10
    return 32768 + a * 300


source = _default


class AnalogIn:
    def __init__(self, pin):
        if not getattr(pin, "analog", False):
            raise ValueError("%r is not an analog pin" % (pin,))
        if pin.name in inputs:
            raise ValueError("%r in use" % (pin,))
        self.pin = pin
        self.n = 0
        self.key = int(pin.name[1:]) if pin.name[1:].isdigit() else 0
        inputs[pin.name] = self

    @property
    def value(self):
        v = source(self.key, self.n)
        self.n += 1
        if not 0 <= v <= 65535:
            raise ValueError("source gave %r" % v)
        return v

    def deinit(self):
        inputs.pop(self.pin.name, None)
