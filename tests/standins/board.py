"""Stand-in `board` (Adafruit Feather M4 Express pin names) for CircuitPython HAL tests."""


class _Pin:
    def __init__(self, name, analog, pwm):
        self.name = name
        self.analog = analog
        self.pwm = pwm

    def __repr__(self):
        return "board." + self.name


for _n in ("A0", "A1", "A2", "A3", "A4", "A5"):
    globals()[_n] = _Pin(_n, True, _n in ("A4", "A5"))
for _n in ("D4", "D5", "D6", "D9", "D10", "D11", "D12", "D13", "SCK", "MOSI", "MISO", "RX", "TX"):
    globals()[_n] = _Pin(_n, False, _n not in ("SCK", "MOSI", "MISO"))
LED = D13
