"""`Model`: a validated weights module as the arrays the kernels read.

Only this empty class stays loaded once a board has started: the validator
`device.model` (boot-only code, dropped by `device.board_main` after
loading) fills an instance in `device.model.load_model` (`_arrays`), so
neither the checks nor the code that builds the arrays hold heap the
application needs when device/ is compiled from .py.
"""


class Model:
    """A validated weights module, in the arrays the kernels read (attributes
    set by `device.model.load_model`: the geometry, `dims`, `w16`, `b32`,
    `z16`, the control calibration and the optional blocks)."""
