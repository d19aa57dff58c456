"""Hardware in the loop: the board's App on EMG/FSR from the link
(`device.hal_stream.StreamHAL`), actuator commands back; loaded by
`device.board_loop.Board` only when a host asks for SET_MODE HIL.

Safety: the HIL app starts from the board's commanded posture and hold state
(`App.start(posture, hold_reason)`), never from its own start posture, so
entering HIL moves nothing; on a board it shares the board app's guard (the
hardware watchdog is fed per HIL window) and posture keeper (the RAM copy and
flash record follow the posture HIL drives: a reset or power cut then
restores it, `device.posture`). Leaving HIL (SET_MODE, end of
stream, a silent host) hands the HIL app's posture and hold back to the
board app (`adopt`), so leaving never jumps either.
"""

from device import frames as P
from device.hal_stream import StreamHAL
from device.links import LinkStop
from device.stream_mode import send_state


def run_hil(board, inner=None):
    """App on a StreamHAL over `board.link` until the mode changes or the
    stream ends; T_STATE after every window."""
    from device.app import App
    ch, fs, amin, amax, servos, regions = board.info_base
    shal = StreamHAL(board.link, ch, fs, amin, amax, servos, regions, inner=inner or board.hal,
                     on_command=board.safe_handle, enc=board.enc, dec=board.dec)
    home = board.app
    guard = home.guard if home is not None and board.hal is not None else None
    # the board's own servos are driven: its posture records follow them (a reset
    # or power cut during or after the run restores where they are)
    keeper = home.posture if guard is not None else None
    app = board._hil_app = App(shal, board.model, board.cfg, guard=guard, posture=keeper)
    if home is not None and home.servos.started:
        app.start(home.servos.pos, home.hold_reason if home.hold else 0)
    else:
        app.start()
    link = board.link
    enc = board.enc
    err = None
    try:
        while True:
            if app.step():
                send_state(link, enc, app, 4, app.decision)
    except LinkStop as e:
        if str(e) == "end of stream":
            if board.standalone:
                err = e                   # the host went silent: hold, back to RUN
            else:
                board.done = True
        elif shal.error is not None:      # a malformed EMG_IN/FSR_IN ends the run
            board.last_error = shal.error
            err = shal.error
            board.nak(shal.error_type, shal.error_seq, P.ERR_BAD_ARG)
        elif board._hil_fault is not None:
            err = board._hil_fault
    except Exception as e:
        if not board.standalone:
            raise
        err = e
    finally:
        board._hil_fault = None
        if board.mode == P.MODE_HIL:
            if board.standalone and board.app is not None:
                board.link_fault(err if err is not None else LinkStop("HIL run ended"))
            else:
                board.mode = P.MODE_IDLE


def adopt(board):
    """The board's app takes over the HIL app's commanded positions (and its
    hold), so leaving HIL never jumps the hand."""
    h = board._hil_app
    app = board.app
    board._hil_app = None
    if h is None or app is None or board.hal is None or not h.servos.started:
        return
    from device.app import FAULT_SIGNAL
    app.take_posture(h.servos.pos)
    if h.hold and (not app.hold or (app.hold_reason == FAULT_SIGNAL
                                     and h.hold_reason != FAULT_SIGNAL)):
        app.fault(h.hold_reason)        # a non-signal fault replaces a signal hold
