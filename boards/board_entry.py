"""What every board's main.py does with its HAL class and its `open_link`:
`build()` (the HAL, the app and the link board in MODE_RUN: app started,
sampling on) and `main(max_windows, max_steps)` (build, then run the board
until it exits; `device.board_main.run`)."""

from device import board_main


def entry(hal_class, open_link):
    """(build, main) for a board: `hal_class()` makes its HAL, `open_link()` its link."""

    def build():
        return board_main.build(hal_class(), open_link)

    def main(max_windows=None, max_steps=None):
        return board_main.run(build(), max_windows, max_steps)

    return build, main
