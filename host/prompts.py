"""The prompted recording protocol shared by `trainer record` and
`hal_sim.recordings`: in every repetition each gesture is prompted once, and
`direct` of them follow the gesture before without rest in between (a direct
gesture -> gesture change, as a user of the hand makes them); the others
start from rest. A repetition's gestures are cut into chains: each chain starts
after a rest and changes directly from one gesture to the next.

`chains(["a", "b", "c", "d"], 2)` -> [["a", "b"], ["c", "d"]]
(rest, a, b, rest, c, d); direct 0 gives the rest-between-every-gesture
protocol of recordings made before direct changes were prompted.
"""

DIRECT = 2      # gestures per repetition entered directly from the previous one (default)

# Named protocols: (repetitions, seconds per gesture, seconds of rest; None =
# the gesture's seconds). "full"
# is the training session (`trainer fit`); "refit" the short session `trainer
# refit` adapts yesterday's weights with: every gesture once, 4 x 5 s of
# gestures and 3 x 3 s of rest (2 direct changes with 4 gestures), 29 s in all.
PROTOCOLS = {"full": (5, 3.0, None), "refit": (1, 5.0, 3.0)}
PROTOCOL = "full"


def direct_count(n_gestures, direct=None):
    """Direct changes per repetition for `n_gestures`: `direct`, or DIRECT capped
    at n_gestures - 1 when None. Raises ValueError naming a bad value."""
    top = max(0, n_gestures - 1)
    if direct is None:
        return min(DIRECT, top)
    if not isinstance(direct, int) or isinstance(direct, bool) or not 0 <= direct <= top:
        raise ValueError("direct changes per repetition must be 0..%d for %d gestures, got %r"
                         % (top, n_gestures, direct))
    return direct


def chains(gestures, direct=None):
    """`gestures` (one repetition, in prompt order) cut into chains entered from
    rest; `direct` (see `direct_count`) of them are entered from the gesture
    before. Direct positions: 1, 3, 5, ... first, then 2, 4, ..., so chains stay
    short (pairs) as long as they can."""
    gestures = list(gestures)
    d = direct_count(len(gestures), direct)
    order = list(range(1, len(gestures), 2)) + list(range(2, len(gestures), 2))
    joined = set(order[:d])
    out = []
    for i, g in enumerate(gestures):
        if i in joined:
            out[-1].append(g)
        else:
            out.append([g])
    return out
