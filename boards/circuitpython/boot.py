"""CircuitPython boot file: copy as /boot.py next to /main.py (see README "Deploy").

Enables the second USB CDC interface (`usb_cdc.data`) that main.py uses for
the serial link, keeping the REPL console on the first. Takes effect after a
hard reset (reset button or power cycle). The host then sees two serial
ports: the console and, second, the data port to give `trainer record --port`.
"""

import usb_cdc

usb_cdc.enable(console=True, data=True)
