"""The simulated hand: thumb, fingers and wrist servos, and an object to hold.

Geometry follows the device's hand configuration (`device.hand_config`: the
servo end-points, the mechanical travel and the open/closed angles describe
the built hand), so the simulated servos sit where the device believes they
are. Closure is 0 (open) .. 1 (closed) along OPEN_DD -> CLOSED_DD.

Optional object (`GraspObject`): the fingers touch it at closure `closure`
(the thumb at `thumb_closure`; the defaults make both touch after about
the same travel from open); closing further compresses it with stiffness
`stiffness_n_per_deg` (fingers, total; thumb `thumb_stiffness_n_per_deg`), so
the fingertip force rises with the angle past contact until the servo's drive
balances it (stall force `FINGERS_STALL_N` / `THUMB_STALL_N`). The fingers'
force is shared by the index/middle and ring/little regions (`finger_share`).
Regions (FSR and coin motor i): 0 thumb, 1 index_middle, 2 ring_little.
"""

from device import hand_config
from hal_sim.servo import Servo

THUMB_STALL_N = 8.0          # fingertip force at servo stall (SG90 through the tendon)
FINGERS_STALL_N = 16.0       # all four fingers together
WRIST_STALL_N = 10.0
START_ANGLES_DEG = None      # None: each joint starts open, the wrist at mid travel


class GraspObject:
    """Something between the fingers (closures 0..1, stiffness N/deg)."""

    def __init__(self, closure=0.55, thumb_closure=0.65, stiffness_n_per_deg=0.40,
                 thumb_stiffness_n_per_deg=0.30, finger_share=0.55):
        if not 0.0 <= closure <= 1.0:
            raise ValueError("object closure must be 0..1, got %r" % (closure,))
        thumb_closure = closure if thumb_closure is None else thumb_closure
        if not 0.0 <= thumb_closure <= 1.0:
            raise ValueError("object thumb_closure must be 0..1, got %r" % (thumb_closure,))
        if not stiffness_n_per_deg > 0 or not thumb_stiffness_n_per_deg > 0:
            raise ValueError("object stiffness must be > 0 N/deg")
        if not 0.0 <= finger_share <= 1.0:
            raise ValueError("finger_share must be 0..1, got %r" % (finger_share,))
        self.closure = float(closure)
        self.thumb_closure = float(thumb_closure)
        self.k_fingers = float(stiffness_n_per_deg)
        self.k_thumb = float(thumb_stiffness_n_per_deg)
        self.finger_share = float(finger_share)

    def describe(self):
        return "object at %.0f %% closure (thumb %.0f %%), %.2f N/deg" % (
            100 * self.closure, 100 * self.thumb_closure, self.k_fingers)


class Hand:
    """Three servos (0 thumb, 1 fingers, 2 wrist), an optional object and the
    region forces (N) it produces."""

    def __init__(self, cfg=hand_config, obj=None, start_deg=START_ANGLES_DEG):
        self.cfg = cfg
        self.obj = obj
        self.open_deg = [cfg.OPEN_DD[i] / 10.0 for i in range(2)]
        self.closed_deg = [cfg.CLOSED_DD[i] / 10.0 for i in range(2)]
        if start_deg is None:
            start_deg = (self.open_deg[0], self.open_deg[1],
                         (cfg.SERVO_MIN_DD[2] + cfg.SERVO_MAX_DD[2]) / 20.0)
        stall = (THUMB_STALL_N, FINGERS_STALL_N, WRIST_STALL_N)
        self.servos = []
        for i, name in enumerate(cfg.SERVO_NAMES):
            closing = 1
            if i < 2 and self.closed_deg[i] < self.open_deg[i]:
                closing = -1
            self.servos.append(Servo(name, cfg.SERVO_PULSE_0_US[i], cfg.SERVO_PULSE_180_US[i],
                                     cfg.SERVO_MIN_DD[i] / 10.0, cfg.SERVO_MAX_DD[i] / 10.0,
                                     angle=start_deg[i], closing=closing, stall_n=stall[i]))
        self.regions = len(cfg.REGION_NAMES)
        self.region_servo = tuple(cfg.REGION_SERVO)
        self.forces = [0.0] * self.regions

    def contact_deg(self, i):
        """Angle (deg) at which servo i's fingertips touch the object, or None."""
        if self.obj is None or i > 1:
            return None
        c = self.obj.thumb_closure if i == 0 else self.obj.closure
        return self.open_deg[i] + c * (self.closed_deg[i] - self.open_deg[i])

    def _load(self, i):
        c = self.contact_deg(i)
        if c is None:
            return None
        return (c, self.obj.k_thumb if i == 0 else self.obj.k_fingers)

    def advance(self, t0_us, t1_us):
        for i, s in enumerate(self.servos):
            s.advance(t0_us, t1_us, self._load(i))
        f_thumb = self.servos[0].force(self._load(0))
        f_fingers = self.servos[1].force(self._load(1))
        share = self.obj.finger_share if self.obj is not None else 0.5
        # regions on the fingers split their force; the thumb region takes the thumb's
        n_f = sum(1 for s in self.region_servo if s == 1)
        k = 0
        for r, sv in enumerate(self.region_servo):
            if sv == 0:
                self.forces[r] = f_thumb
            else:
                frac = share if k == 0 else (1.0 - share) / max(1, n_f - 1)
                self.forces[r] = f_fingers * (frac if n_f > 1 else 1.0)
                k += 1

    @property
    def angles(self):
        return [s.angle for s in self.servos]

    def closure(self, i):
        """Closure 0..1 of servo i (thumb 0, fingers 1)."""
        return (self.servos[i].angle - self.open_deg[i]) / (self.closed_deg[i] - self.open_deg[i])

    @property
    def violations(self):
        return sum(s.violations for s in self.servos)

    @property
    def holding(self):
        """True while thumb and fingers both press the object."""
        return self.obj is not None and self.forces[0] > 0.2 and max(self.forces[1:]) > 0.2
