"""The hand's one configuration: servos, motion, smoothing, tactile feedback.

All values are integers; the unit is in the name: `_US` microseconds, `_DD`
tenths of a degree (deci-degrees, 0..1800 = 0..180 degrees), `_DDPS`
deci-degrees per second, `_MN` millinewtons, `_MV` millivolts, `_MS`
milliseconds, `_Q14` fixed point (16384 = 1.0), `_Q4` counts x 16.
Servo tuples are indexed like `device.hal`: 0 thumb, 1 fingers, 2 wrist.

Override any field for one hand with `Config(NAME=value, ...)`; `check(cfg)`
(called by `device.app.App`) raises ValueError naming a bad field.
"""

# --- servos (index 0 thumb, 1 fingers, 2 wrist) ---
SERVO_NAMES = ("thumb", "fingers", "wrist")
SERVO_PERIOD_US = 20000            # 50 Hz frame
PULSE_LIMIT_MIN_US = 500           # no calibrated end-point may lie outside
PULSE_LIMIT_MAX_US = 2500          # 500..2500 us
# calibrated end-points of each servo: pulse at 0 deg and at 180 deg (us);
# either order (a mirrored servo has PULSE_0 > PULSE_180)
SERVO_PULSE_0_US = (600, 600, 550)
SERVO_PULSE_180_US = (2400, 2400, 2450)
# travel each servo may be commanded to (mechanical stops), deci-degrees
SERVO_MIN_DD = (100, 50, 0)
SERVO_MAX_DD = (1600, 1700, 1800)
# driver slew ceiling: no servo moves faster than this, whatever control asks
SERVO_SLEW_DDPS = (3000, 3000, 2000)

# --- motion ---
OPEN_DD = (150, 100)               # thumb, fingers fully open
CLOSED_DD = (1500, 1650)           # thumb, fingers fully closed
CLOSE_SPEED_DDPS = 1500            # 150 deg/s: a full close in about 1 s
OPEN_SPEED_DDPS = 2000             # 200 deg/s
WRIST_CW_DD = 1800                 # wrist_cw turns toward this limit
WRIST_CCW_DD = 0                   # wrist_ccw turns toward this limit
WRIST_SPEED_DDPS = 900             # 90 deg/s: 180 degrees in 2 s
# the posture (thumb, fingers, wrist) the servos go live at after a boot with no
# valid posture record, at the user's first movement (an open, or any movement
# while no FSR reads contact; until then they get no pulses: device/hand/motion.py):
# relaxed half-flexed, wrist neutral
SAFE_POSTURE_DD = (600, 600, 900)

# gesture name (model CLASS_NAMES) -> motion; names not listed are an error
ACTION_STOP = 0
ACTION_OPEN = 1
ACTION_CLOSE = 2
ACTION_CW = 3
ACTION_CCW = 4
CLASS_ACTIONS = {
    "rest": ACTION_STOP, "open": ACTION_OPEN, "grasp": ACTION_CLOSE,
    "wrist_cw": ACTION_CW, "wrist_ccw": ACTION_CCW,
    # 3DC-style names: pronation/supination are not in that set; flexion and
    # extension stand in for the two wrist directions when trained on it
    "wrist_flexion": ACTION_CW, "wrist_extension": ACTION_CCW,
}
REST_NAME = "rest"

# --- proportional speed (device.hand.control.Speed; docs/control.md) ---
# The speed follows the user's contraction level: the user's typical level of
# each class (calibrated by `trainer fit` into the weights module's speed
# block) moves at the speeds above, a stronger one faster up to the servo's
# slew ceiling, a weaker one slower down to PROP_MIN_PCT. A weights module
# without a speed block moves at the speeds above.
PROPORTIONAL = 1                   # 0: constant speed whatever the module carries
PROP_MIN_PCT = 30                  # slowest speed, % of the configured speed

# --- decision smoothing: device defaults for a weights module without a
# control calibration (trainer fit writes one per user, chosen on the user's
# training recording: VOTE_N, ONSET_K, CONF_MIN_Q14 per class, REST_GATE_Q4;
# see device/hand/gate.py; these defaults: benchmarks/control_tuning.py).
# Added delay: onset ONSET_K - 1 hops, release ceil(VOTE_N / 2) - 1 hops, on
# top of the raw classifier's. ---
VOTE_N = 5                         # majority vote over the last N windows
ONSET_K = 2                        # a movement starts after K agreeing windows
CONF_MIN_Q14 = 8192                # below 0.50 confidence the window counts as rest
HOLD_EXIT_REST_WINDOWS = 16        # rest windows in a row that leave the hold state
# A hold is left only by the user's muscles: HOLD_EXIT_REST_WINDOWS windows in a
# row whose *raw* classifier class is rest at a confidence of at least CONF_MIN_Q14
# (raised by a weights module's calibrated rest threshold CONF_MIN_Q14[rest]),
# with a clean signal: a low-confidence window is never rest for this rule,
# whatever the gate makes of it (device/hand/motion.py).

# --- signal quality (a saturated, lifted or disconnected electrode -> hold) ---
# A channel with CLIP_MAX_PCT % or more of its window at an ADC rail (0 or
# full scale) is saturated; one whose mean absolute deviation is below
# FLAT_MAD_Q4 is flat (disconnected or stuck). Either puts the hand in hold; hold is left only
# after HOLD_EXIT_REST_WINDOWS rest windows in a row with a clean signal.
CLIP_MAX_PCT = 10                  # % of a window's samples at a rail
FLAT_MAD_Q4 = 8                    # 0.5 counts (Q4)

# --- tactile feedback: regions (FSR i and coin motor i) ---
REGION_NAMES = ("thumb", "index_middle", "ring_little")
REGION_SERVO = (0, 1, 1)           # servo whose closing presses the region
# FSR calibration: divider reading on a 12-bit scale -> force. Default: an
# Interlink FSR-402 (datasheet power law R = 6 kOhm * (F / 1 N) ** -0.78,
# open film below 0.15 N) from 3V3 to the ADC node, 10 kOhm to GND. Replace
# with points measured on your hand (weights on each fingertip). Counts
# strictly rising, forces non-decreasing; linear between points.
FSR_CAL_FULL_SCALE = 4095
FSR_CAL_COUNTS = (0, 1100, 1127, 1319, 1616, 2017, 2339, 2559, 2849, 3035, 3264,
                  3403, 3497, 3566, 3661, 3724, 3818, 3871, 3929, 4095)
FSR_CAL_MN = (0, 0, 150, 200, 300, 500, 750, 1000, 1500, 2000, 3000,
              4000, 5000, 6000, 8000, 10000, 15000, 20000, 30000, 30000)
FORCE_CONTACT_MN = 200             # contact starts here (vibration on)
FORCE_RELEASE_MN = 150             # contact ends below this (hysteresis)
FORCE_FEEDBACK_MAX_MN = 6000       # vibration saturates at and above this
GRIP_FORCE_LIMIT_MN = 5000         # closing stops when any region reaches this
GRIP_SLOW_MN = 2000                # above this force closing slows down ...
GRIP_SLOW_PCT = 25                 # ... to this % of its speed (less overshoot)
# At every entry (start from a record, reset, resume, the end of a HIL run) the
# grip relief is armed until the user's first movement: once a region reads above
# GRIP_FORCE_LIMIT_MN * 6 // 5 (closing stops at the limit, overshooting it by one
# slow step's force: less than that), each window a region above the limit backs
# its servo off toward open at the slow closing step until every region is within
# GRIP_FORCE_LIMIT_MN, by at most GRIP_RELIEF_MAX_DD per servo (an FSR stuck high
# opens that servo no further; device/hand/motion.py).
GRIP_RELIEF_MAX_DD = 500           # 50 degrees
# coin motors: 0..2.5 V, but they do not spin below about 2 V
MOTOR_MIN_MV = 2000                # at first contact
MOTOR_MAX_MV = 2500                # at FORCE_FEEDBACK_MAX_MN and above
MOTOR_KICK_MV = 2500               # start kick when a motor turns on
MOTOR_KICK_MS = 30                 # kick length (rounded up to whole windows)

# --- safety: watchdog, overruns, host silence, posture persistence ---
# (README "Safety"; every fault ends in a still hand that keeps its grip)
WDT_TIMEOUT_MS = 5000              # hardware watchdog (fed per healthy window); > LINK_TIMEOUT
DEADLINE_HOPS = 4                  # no window processed for this many hops: motors off (IRQ)
LOSS_WEIGHT = 4                    # loss score per lost window (-1 per processed window) ...
LOSS_HOLD_SCORE = 16               # ... at this score the hand holds: 4 windows lost at once,
                                   # or more than 1 in 4 windows lost for a while
HOST_TIMEOUT_MS = 2000             # streaming / HIL host silent this long: back to RUN, hold
# Hardware in the loop runs the classifier on EMG from a host (SET_MODE HIL, no
# arming): the host then decides what the classifier sees, so a board on a bench
# or on a user must not let it move the hand. 0 (default): a HIL run computes and
# reports the actuator commands but the board's physical servos and motors stay
# as they are, and its hold and posture record are untouched. 1: the HIL
# commands drive the board's outputs (a bench with no user and no object only).
HIL_DRIVES_SERVOS = 0
# The flash record of the posture (device/safety/posture.py; a power cut loses the RAM copy):
# a settled posture more than one window's slew step (SERVO_SLEW_DDPS x hop) from the
# record on any servo is written as soon as it settles; a smaller change of at least
# POSTURE_SAVE_MIN_DD waits for POSTURE_SAVE_MIN_S since the last write; during a
# movement the record is rewritten each time a servo gets POSTURE_MOVING_SAVE_DD from it.
POSTURE_SETTLE_WINDOWS = 8         # posture unchanged this many windows = settled (256 ms)
POSTURE_SAVE_MIN_DD = 10           # a small change is saved only if a servo moved >= 1 degree
POSTURE_SAVE_MIN_S = 2             # small changes: at most one flash write per this many seconds
                                   # (also the retry interval of a failing store)
POSTURE_MOVING_SAVE_DD = 300       # mid-movement record every 30 degrees (0: off): a power cut
                                   # mid-movement then steps at most this far
# An unplugged or broken FSR reads like "no force" on the stock divider (the
# open film is > 1 MOhm): it cannot be told apart in software. With a 1 MOhm
# resistor soldered across each FSR (baseline ~45 counts at no force, 0 when
# the cable is cut) set FSR_OPEN_MAX_COUNTS = 20: a region reading at or below
# it for FSR_OPEN_WINDOWS windows is a sensor fault: hold, and no closing
# (the grip limit cannot be enforced) until it reads again. -1: off.
FSR_OPEN_MAX_COUNTS = -1
FSR_OPEN_WINDOWS = 4

_TUPLES = ("SERVO_NAMES", "SERVO_PULSE_0_US", "SERVO_PULSE_180_US", "SERVO_MIN_DD",
           "SERVO_MAX_DD", "SERVO_SLEW_DDPS", "OPEN_DD", "CLOSED_DD", "SAFE_POSTURE_DD",
           "REGION_NAMES", "REGION_SERVO", "FSR_CAL_COUNTS", "FSR_CAL_MN")


def Config(base=None, **overrides):
    """This module's values with some replaced: `Config(GRIP_FORCE_LIMIT_MN=3000)`
    (a `device.hand_config_check.Config`). An unknown name raises ValueError."""
    from device.hand_config_check import Config as _c
    return _c(base, **overrides)


def check(cfg):
    """Validate a configuration (module or Config); raises ValueError naming the
    field (`device.hand_config_check`: boot-only, a board forgets it after the build)."""
    from device.hand_config_check import check as _check
    return _check(cfg)
