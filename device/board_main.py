"""What every board's main.py does once it has its HAL and its link.

    board = build(MyHAL(), open_link)     # app started in MODE_RUN, sampling on
    run(board)                            # hand + link until the loop ends

`build` makes the application (default weights `device/weights.py`, default
configuration `device/hand_config.py`) and the `device.link_main.Board` that
serves the link in MODE_RUN: with no host the hand runs exactly as
`app.run()`. `run` stops the motors and closes the link on any exit (the
servos keep their last position).
"""

import gc

from device import protocol
from device.app import App
from device.link_main import Board


def build(hal, open_link):
    """HAL -> started App and link Board in MODE_RUN; `open_link()` makes the link."""
    app = App(hal)
    link = open_link()
    try:
        board = Board(link, app.model, hal=hal, app=app, mode=protocol.MODE_RUN)
    except BaseException:
        link.close()
        raise
    gc.collect()                # the loop allocates nothing from here on
    return board


def run(board, max_windows=None, max_steps=None):
    """Serve until the loop ends (or for `max_windows` / `max_steps`); returns the App."""
    app = board.app
    try:
        board.run(max_windows, max_steps)
    finally:
        app.stop()
        board.link.close()
    return app
