"""Mode changes and the link-fault policy of `device.link.board_loop.Board` (the
`Modes` half of it).

Safety: no command moves the hand or clears a hold. SET_MODE RUN resumes from
where the hand is (`App.resume`: no posture change, hold kept until the
user's muscles leave it); streaming and idle hold the hand still
(`App.still`); a HIL run starts from the board's posture and hold state and
drives the board's outputs only with hand_config HIL_DRIVES_SERVOS (`device.link.hil`).
A host silent for more than HOST_TIMEOUT_MS while streaming or with the
board left idle (in HIL: the link's read timeout) is a link fault: the
board runs the hand again (RUN) from where it is, on hold.

Any fault in the link path (an exception out of a step, a command that
fails, a silent host) is `link_fault`: streaming and unprompted STATE frames
stop, the app holds (`App.fault(FAULT_LINK)`) and runs on standalone; after
MAX_LINK_FAULTS faults with no good frame between them the board stops
reading the link.
"""

from device.link import frames as P
from device.config import FAULT_LINK

MAX_LINK_FAULTS = 16        # a RUN board stops reading the link after this many faults in a row


class Modes:
    """Mode changes and link faults (mixed into `Board`)."""

    def _enter(self, mode):
        if self.stream is not None:
            self.stream.stop()
        if self.mode == P.MODE_HIL:
            self._adopt_hil()
        if mode == P.MODE_RUN:
            # from where the hand is; a hold stays until the user's muscles leave it
            self._resume()
        elif self.app is not None:
            self.app.still()
            if self.app.started:
                self.app.stop()
        self.mode = mode

    def _resume(self):
        """RUN on the board HAL from where the hand is: motion stopped, no
        posture change, hold state kept, the app's ring fed again."""
        if self.stream is not None:
            self.stream.stop()
        if self.mode == P.MODE_HIL:
            self._adopt_hil()
        self.app.resume()
        self.mode = P.MODE_RUN

    def _adopt_hil(self):
        from device.link.hil import adopt
        adopt(self)

    def link_fault(self, e):
        """A fault in the link path: streaming and unprompted STATE frames
        stop, the hand holds where it is (`App.fault(FAULT_LINK)`), and a RUN
        board goes on standalone; after MAX_LINK_FAULTS in a row (no good
        frame between them) it stops reading the link."""
        self.last_error = e
        if self.link_faults < 0x3FFFFFFF:
            self.link_faults += 1
        if self._fault_run < MAX_LINK_FAULTS:
            self._fault_run += 1
        self.state_every_window = False
        self._pending_hil = False
        app = self.app
        if app is None:
            raise e
        if self.standalone:
            self._resume()
        elif self.mode != P.MODE_IDLE:
            self._enter(P.MODE_IDLE)
        app.fault(FAULT_LINK)
        if self._fault_run >= MAX_LINK_FAULTS:
            self.offline = True

    def _fault(self, e):
        if self.app is None:
            raise e
        try:
            self.link_fault(e)
        except Exception as e2:         # could not even resume: hold, stop reading
            self.last_error = e2
            self.offline = True
            self.app.fault(FAULT_LINK)
