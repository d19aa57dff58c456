"""Constants of the device pipeline, named once.

Everything here is an integer. Defaults follow the paper (3 channels, 2000 Hz,
128-sample windows); a weights module says what it was trained for and
`device.model` checks it against the pipeline that loads it.
"""

# --- acquisition defaults (the paper's board) ---
CHANNELS = 3            # surface-EMG channels
FS_HZ = 2000            # samples per second per channel
WINDOW = 128            # samples per window
HOP = 64                # samples between window starts
ADC_MIN = 0             # lowest raw ADC count (12-bit unsigned, mid-rail bias)
ADC_MAX = 4095          # highest raw ADC count

# --- hard limits of the integer pipeline ---
SMALL_INT = 1 << 30     # every intermediate v satisfies -SMALL_INT < v < SMALL_INT
MAX_CHANNELS = 16
MAX_WINDOW = 1024
MAX_SPAN = 65535        # ADC_MAX - ADC_MIN must fit an unsigned 16-bit ring slot

# --- gestures (index = network output) ---
CLASS_NAMES = ("rest", "open", "grasp", "wrist_cw", "wrist_ccw")
REST = 0

# --- fixed-point formats of the network ---
Z_FRAC = 12             # network inputs and hidden activations are Q12 (1.0 = 4096)
Z_ONE = 1 << Z_FRAC
Z_CLAMP = 32767         # normalised inputs saturate at +/-7.99 (int16)
NORM_FRAC = 8           # z = ((u >> pre) - offset) * mul >> NORM_FRAC
LOG_FRAC = 8            # log-transformed features are log2(1 + v) in Q8
BIAS_OFFSET = 1 << 29   # biases are stored offset-binary so viper never loads a signed word
CONF_FRAC = 14          # confidence (softmax of the winning class) in Q14 (1.0 = 16384)
CONF_ONE = 1 << CONF_FRAC

# --- feature sets: name -> version (a weights module must match both) ---
FEATURE_SETS = {"td3": 1, "hudgins4": 1, "fd8": 1}
FEATURES_PER_CHANNEL = {"td3": 3, "hudgins4": 4, "fd8": 8}
INPUT_TRANSFORMS = ("linear", "log2")

# --- hold reasons (`App.fault(code)`, `App.hold_reason`), named once ---
FAULT_NONE = 0
FAULT_EXCEPTION = 1
FAULT_PIPELINE = 2
FAULT_LINK = 3          # a fault in the link path (device.link.board_modes)
FAULT_SIGNAL = 4
FAULT_STALL = 5         # the software deadline tripped (loop stalled)
FAULT_OVERRUN = 6       # sustained window loss
FAULT_FSR = 7           # an FSR reads as disconnected (hand_config FSR_OPEN_MAX_COUNTS)
