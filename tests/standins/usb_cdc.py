"""Stand-in CircuitPython `usb_cdc`: `console` and `data` are None until a
test assigns Serial objects (tests/standins/linkwire.py); `enable()` records
what boot.py asked for (the real one only works in boot.py)."""

console = None
data = None
enabled = None


def enable(console=True, data=False):
    global enabled
    enabled = (console, data)
