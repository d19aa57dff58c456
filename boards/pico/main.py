"""Entry point on the board: copy as /main.py (see README "Deploy").

Builds the board HAL and the application (default weights device/weights.py,
default configuration device/hand_config.py) and runs the loop. On any exit
the motors stop and the servos keep their last position.
"""

import gc

import micropython

from boards.pico.hal import PicoHAL
from device.app import App


if hasattr(micropython, 'alloc_emergency_exception_buf'):   # not on the unix port
    micropython.alloc_emergency_exception_buf(100)   # tracebacks from the sampling IRQ


def main(max_windows=None):
    hal = PicoHAL()
    app = App(hal)
    gc.collect()                # the loop allocates nothing from here on
    app.start()
    try:
        app.run(max_windows)
    finally:
        app.stop()
    return app


if __name__ == "__main__":
    main()
