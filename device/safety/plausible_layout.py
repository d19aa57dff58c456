"""The PLAUS block's layout constants and the check's reason codes, shared by
`device.safety.plausible` (the check), `device.model_plausible` (the loader) and the
desktop, without importing the check's code (nor, on a board without the
block, these names: each is a qstr)."""

# the plausibility check's reasons: device.safety.quality's REASON_* go up to 6, these follow
# on the same STATE byte
REASON_CEILING = 7      # activity above the user's training maximum
REASON_STUCK = 8        # activity below the user's quietest rest, or white noise
REASON_SPIKE = 9        # jumps larger than any in training (bit flips)
REASON_MAINS_ON = 10    # mains is what lifts the channel to a movement's level
REASON_SHORTED = 11     # two channels carry the same signal
REASON_MISFIT = 12      # the window fits no training window of the class it would move as
#: names of every signal reason code, device.safety.quality's and these
REASON_NAMES = ("ok", "rail", "contact", "dropout", "mains", "step", "drift",
                "ceiling", "stuck", "spike", "mains_on", "shorted", "misfit")

U_CAP = 255             # a distance term's cap (Q4 standard deviations: 15.9 sd)
MU_OFFSET = 32768       # PLAUS_MU stored offset-binary in the check's limits
#: weights-module field of each per-channel limit, in device.safety.plausible's PL_* order
CHANNEL_FIELDS = ("PLAUS_ACT_MAX_Q4", "PLAUS_ACT_MIN_Q4", "PLAUS_SPIKE", "PLAUS_MAINS_Q8",
                  "PLAUS_MAINS_ACT_Q4", "PLAUS_WHITE_Q8")


def pairs(ch):
    """Channel pairs (a, b), a < b, in PLAUS_SHORT_Q8 order."""
    return [(a, b) for a in range(ch) for b in range(a + 1, ch)]
