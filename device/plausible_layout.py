"""The PLAUS_* block's layout constants, shared by `device.plausible` (the
check) and `device.model` (the loader) without importing the check's code."""

U_CAP = 255             # a distance term's cap (Q4 standard deviations: 15.9 sd)
MU_OFFSET = 32768       # PLAUS_MU stored offset-binary in the check's limits
#: weights-module field of each per-channel limit, in device.plausible's PL_* order
CHANNEL_FIELDS = ("PLAUS_ACT_MAX_Q4", "PLAUS_ACT_MIN_Q4", "PLAUS_SPIKE", "PLAUS_MAINS_Q8",
                  "PLAUS_MAINS_ACT_Q4", "PLAUS_WHITE_Q8")
