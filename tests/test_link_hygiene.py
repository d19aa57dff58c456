"""Link hygiene of the board loop (device/link/board_loop.py): SET_MODE to the
current mode changes nothing, malformed payloads are counted and NAKed (not
link faults, the link stays read), and a flood of frames cannot starve the
control loop (poll_link's work per call is bounded)."""

from device.link import frames as F
from host import protocol as P
from hal_sim.faults import SimBoard, SimLink
from hal_sim.session import load_weights
from hal_sim.world import World

_MODEL = []


def model():
    if not _MODEL:
        _MODEL.append(load_weights())
    return _MODEL[0]


def sim_board(gesture="rest", seed=4, link=None, block=None):
    world = World(seed=seed)
    world.set_gesture(gesture)
    sb = SimBoard(world, model(), block=block)
    sb.link = link if link is not None else SimLink(world, 64)
    sb.boot()
    return sb


def replies(link):
    dec = F.Decoder()
    dec.feed(bytes(link.outbox))
    link.outbox.clear()
    out = []
    while True:
        t = dec.poll()
        if t == F.NONE:
            return out
        if t in (F.T_ACK, F.T_NAK):
            out.append((t,) + P.parse_reply(t, bytes(dec.buf[dec.pos:dec.pos + dec.length])))


def test_set_mode_run_repeated_every_window_is_a_no_op_and_the_user_moves_the_hand():
    """A host repeating SET_MODE RUN every window while the user grasps: each
    is acked, and the hand moves exactly as its twin with a quiet host."""
    quiet = sim_board("grasp", seed=8)
    busy = sim_board("grasp", seed=8)
    start = list(quiet.app.angles)
    acks = 0
    for _ in range(120):
        busy.link.send(F.C_SET_MODE, bytes([F.MODE_RUN]))
        busy.run_windows(1)
        quiet.run_windows(1)
        acks += sum(1 for r in replies(busy.link) if r[0] == F.T_ACK and r[1] == F.C_SET_MODE)
        assert list(busy.app.angles) == list(quiet.app.angles)
    assert acks == 120
    assert max(abs(a - b) for a, b in zip(quiet.app.angles, start)) > 300     # the twin did move
    assert busy.board.mode == F.MODE_RUN and not busy.app.hold


def test_set_mode_idle_twice_keeps_idle_without_a_reset():
    sb = sim_board()
    sb.run_windows(5)
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_IDLE]))
    while sb.board.mode != F.MODE_IDLE:
        sb.step()
    replies(sb.link)
    stops = []
    real = sb.app.still
    sb.app.still = lambda: (stops.append(1), real())
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_IDLE]))
    for _ in range(40):                             # an idle board reads the link every LINK_POLL_STEPS
        sb.step()
    assert [r[:2] for r in replies(sb.link)] == [(F.T_ACK, F.C_SET_MODE)]
    assert sb.board.mode == F.MODE_IDLE and stops == []


MALFORMED = [
    (F.C_SIM_GESTURE, b"\xff\xfe grasp"),          # not UTF-8
    (F.C_SIM_GESTURE, b"gr\x00asp"),                # control byte
    (F.C_SIM_GESTURE, b"g" * 65),                   # too long
    (F.C_SET_MODE, b""),                            # no mode
    (F.C_SET_MODE, bytes([F.MODE_RUN, 0, 0])),      # one byte too many
    (F.C_GET_INFO, b"\x00"),
    (F.C_KEEPALIVE, b"xx"),
    (F.C_STOP_STREAM, b"\x01"),
    (F.C_START_STREAM, bytes([32, 1, 0, 9])),
]


def test_malformed_payloads_are_counted_and_nakked_and_never_stop_the_link():
    sb = sim_board()
    sb.run_windows(5)
    frames = MALFORMED * 4                          # 36 in a row: more than MAX_LINK_FAULTS
    for t, p in frames:
        sb.link.send(t, p)
    sb.run_windows(20)
    b = sb.board
    got = replies(sb.link)
    naks = [r for r in got if r[0] == F.T_NAK]
    assert len(naks) == len(frames) and all(r[3] == F.ERR_BAD_ARG for r in naks)
    assert [r[1] for r in naks] == [t for t, _ in frames]
    assert b.malformed == len(frames) and b.link_faults == 0 and not b.offline
    assert not sb.app.hold
    sb.link.send(F.C_GET_INFO)                      # the link is still read
    sb.run_windows(3)
    dec = F.Decoder()
    dec.feed(bytes(sb.link.outbox))
    seen = []
    while True:
        t = dec.poll()
        if t == F.NONE:
            break
        seen.append(t)
    assert F.T_INFO in seen


class FloodLink(SimLink):
    """A host that floods KEEPALIVE frames: `frames` of them in the pipe;
    every read of the board costs one HAL block of simulated time (the
    sampling IRQ runs meanwhile: samples arrive, the deadline is ticked)."""

    def __init__(self, world, frames):
        super().__init__(world, 64)
        self.hal = None
        for _ in range(frames):
            self.send(F.C_KEEPALIVE)

    def read_available(self, buf):
        k = super().read_available(buf)
        if k and self.hal is not None:
            self.hal.poll()
        return k


def test_a_keepalive_flood_does_not_starve_the_control_loop():
    flood = FloodLink(World(seed=1), 20000)       # 240 KB of KEEPALIVE frames
    sb = sim_board(link=flood, block=8)
    flood.world = sb.world
    flood.hal = sb.hal
    w0 = sb.app.windows
    t0 = sb.world.t
    while flood.inbox:
        sb.step()
    hop = sb.app.model.hop
    elapsed_windows = (sb.world.t - t0) // hop
    assert elapsed_windows > 100                    # the flood took seconds of board time
    assert sb.app.guard.trips == 0 and sb.app.lost_windows == 0 and not sb.app.hold
    assert sb.app.windows - w0 >= elapsed_windows - 1          # every window processed
    assert sb.board.dec.frames >= 20000 and sb.board.link_faults == 0
