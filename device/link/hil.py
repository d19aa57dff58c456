"""Hardware in the loop: the board's App on EMG/FSR from the link
(`device.link.hal_stream.StreamHAL`), actuator commands back; loaded by
`device.link.board_loop.Board` only when a host asks for SET_MODE HIL.

Authority: in HIL the classifier runs on EMG the host sends, so the host
decides what it sees; any host can ask for HIL (no arming). A host must not
move the hand, so by default (hand_config HIL_DRIVES_SERVOS = 0) the HIL
app's actuator commands are computed and reported (T_ACTUATORS, T_STATE)
but never reach the board's servos or motors (`StreamHAL(drive_inner=False)`):
they stay where the board app left them; the HIL app gets its own posture
keeper with no store (the board's record is untouched) and leaving HIL
adopts nothing but a fault (a HIL hold becomes the board's; the HIL app's
leaving of a hold is never the board's). Only a board configured with
HIL_DRIVES_SERVOS = 1 (a bench with no user) lets HIL drive its outputs; then
the HIL app shares the board app's posture keeper (a reset or power cut
restores where the servos are) and leaving hands its posture back (`adopt`,
no jump). Either way the HIL app starts from the board's commanded posture
and hold state (`App.start(posture, hold_reason)`), so entering HIL moves
nothing, and on a board it shares the board app's guard (the hardware
watchdog is fed per HIL window).
"""

from device.link import frames as P
from device.link.hal_stream import StreamHAL
from device.link.links import LinkStop
from device.link.stream_mode import send_state


def run_hil(board, inner=None):
    """App on a StreamHAL over `board.link` until the mode changes or the
    stream ends; T_STATE after every window."""
    from device.app import App
    ch, fs, amin, amax, servos, regions = board.info_base
    drive = drives_outputs(board)
    shal = StreamHAL(board.link, ch, fs, amin, amax, servos, regions, inner=inner or board.hal,
                     on_command=board.safe_handle, enc=board.enc, dec=board.dec,
                     drive_inner=drive)
    home = board.app
    guard = home.guard if home is not None and board.hal is not None else None
    keeper = None
    if guard is not None:
        if drive:
            # the board's own servos are driven: its posture records follow them
            keeper = home.posture
        else:
            from device.safety.posture import PostureKeeper
            keeper = PostureKeeper(home.servos.n, home.cfg, home.hop_us)    # RAM only
    app = board._hil_app = App(shal, board.model, board.cfg, guard=guard, posture=keeper)
    if home is not None:                  # the board's posture (or limp) and hold
        app.start(home.servos.pos if home.servos.started else None,
                  home.hold_reason if home.hold else 0)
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


def drives_outputs(board):
    """True if this board's HIL runs may drive its servos and motors
    (hand_config HIL_DRIVES_SERVOS; module docstring)."""
    from device import hand_config
    c = board.cfg if board.cfg is not None else hand_config
    return c.HIL_DRIVES_SERVOS == 1


def adopt(board):
    """Leaving HIL: a HIL hold becomes the board app's (a non-signal fault
    replaces a signal hold); with HIL_DRIVES_SERVOS the board app also takes
    over the HIL app's commanded positions, so leaving never jumps the hand.
    Nothing here clears the board app's hold."""
    h = board._hil_app
    app = board.app
    board._hil_app = None
    if h is None or app is None or board.hal is None:
        return
    from device.app import FAULT_SIGNAL
    if drives_outputs(board) and h.servos.started:
        app.take_posture(h.servos.pos)
    if h.hold and (not app.hold or (app.hold_reason == FAULT_SIGNAL
                                     and h.hold_reason != FAULT_SIGNAL)):
        app.fault(h.hold_reason)        # a non-signal fault replaces a signal hold
