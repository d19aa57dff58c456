"""Entry point on the board: copy as /main.py (see README "Deploy").

Builds the board HAL and the application (default weights device/weights.py,
default configuration device/hand_config.py) and runs the loop. On any exit
the motors stop and the servos keep their last position.
"""

import gc

from boards.circuitpython.hal import CircuitPythonHAL
from device.app import App


def main(max_windows=None):
    hal = CircuitPythonHAL()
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
