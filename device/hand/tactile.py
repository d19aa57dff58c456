"""Tactile feedback: FSR reading -> force (mN) -> coin-motor PWM duty.

Per region r (FSR r, motor r of the HAL):
- `sense()` reads the FSR divider (and, with FSR_OPEN_MAX_COUNTS >= 0, sets
  `open_region` to a region reading as disconnected for FSR_OPEN_WINDOWS
  windows; see hand_config), (counts 0..hal.fsr_max), rescales it to the
  calibration's 12-bit scale and interpolates the table FSR_CAL_COUNTS ->
  FSR_CAL_MN (piecewise linear, clamped at both ends): `forces[r]` in mN.
- `drive()` maps force to motor voltage: contact starts at FORCE_CONTACT_MN
  (ends below FORCE_RELEASE_MN); in contact the voltage rises linearly from
  MOTOR_MIN_MV (coin motors do not spin below about 2 V) to MOTOR_MAX_MV at
  FORCE_FEEDBACK_MAX_MN and saturates above. A motor that turns on gets
  MOTOR_KICK_MV for MOTOR_KICK_MS (whole windows) to start spinning. No
  contact, no vibration: duty 0. `duty[r]` = mV * 65535 // hal.supply_mv.
This module reads the FSRs and computes `duty`; it writes nothing:
`device.hand.motion.Motion` is the only code that writes motor duty to the HAL.
"""

from array import array

_fast = None    # device.hand.tactile_viper, imported when the first Tactile is built (False: none here)


def _twins():
    # imported late: on a board compiling device/ from .py the App's ring is
    # allocated before this compile fragments the heap
    global _fast
    if _fast is None:
        try:
            from device.hand import tactile_viper as m
        except (ImportError, SyntaxError):     # CPython, or a port without viper
            m = False
        _fast = m
    return _fast or None

_U16 = 65535


class Tactile:
    """Attributes (array('i'), per region): `forces` (mN), `mv` (motor mV),
    `duty` (0..65535 of the supply)."""

    def __init__(self, hal, cfg, hop_us):
        n = len(cfg.REGION_NAMES)
        if hal.regions < n:
            raise ValueError("HAL has %d FSR/motor regions, the configuration needs %d" % (hal.regions, n))
        if not 1 <= hal.fsr_max <= 65535:
            raise ValueError("HAL fsr_max %r outside 1..65535 counts" % (hal.fsr_max,))
        if not cfg.MOTOR_KICK_MV <= hal.supply_mv <= 20000 or cfg.MOTOR_MAX_MV > hal.supply_mv:
            raise ValueError("HAL supply_mv %r cannot give the motors %d mV (kick %d mV)"
                             % (hal.supply_mv, cfg.MOTOR_MAX_MV, cfg.MOTOR_KICK_MV))
        if hal.fsr_max * cfg.FSR_CAL_FULL_SCALE >= 1 << 30:
            raise ValueError("HAL fsr_max %d x FSR_CAL_FULL_SCALE %d would pass 2**30"
                             % (hal.fsr_max, cfg.FSR_CAL_FULL_SCALE))
        self.hal = hal
        self.n = n
        self.fsr_max = hal.fsr_max
        self.supply_mv = hal.supply_mv
        self.full = cfg.FSR_CAL_FULL_SCALE
        self.cal_c = array("i", cfg.FSR_CAL_COUNTS)
        self.cal_f = array("i", cfg.FSR_CAL_MN)
        self.f_on = cfg.FORCE_CONTACT_MN
        self.f_off = cfg.FORCE_RELEASE_MN
        self.f_sat = cfg.FORCE_FEEDBACK_MAX_MN
        self.mv_min = cfg.MOTOR_MIN_MV
        self.mv_max = cfg.MOTOR_MAX_MV
        self.mv_kick = cfg.MOTOR_KICK_MV
        k = cfg.MOTOR_KICK_MS * 1000
        self.kick_windows = (k + hop_us - 1) // hop_us
        self.forces = array("i", bytes(4 * n))
        self.mv = array("i", bytes(4 * n))
        self.duty = array("i", bytes(4 * n))
        self.raw = array("i", bytes(4 * n))
        self._on = bytearray(n)
        self._kick = bytearray(n)
        # search start per bucket of 2**_sh counts: the first segment end
        # c[j] (j >= 1) at or above the bucket's lowest count, so `force_of`
        # skips the segments wholly below the reading (same result as j = 1)
        c = self.cal_c
        sh = 0
        while (self.full >> sh) > 63:
            sh += 1
        self._sh = sh
        last = len(c) - 1
        self._start = bytearray((self.full >> sh) + 1)
        for b in range(len(self._start)):
            j = 1
            while j < last and c[j] < b << sh:
                j += 1
            self._start[b] = j
        self.open_max = cfg.FSR_OPEN_MAX_COUNTS
        self.open_windows = cfg.FSR_OPEN_WINDOWS
        self._open_run = array("i", bytes(4 * n))
        self.open_region = -1       # region whose FSR reads as disconnected, -1 none
        # the tables for the viper twins (device/hand/tactile_viper.py), used only if
        # every value is >= 0, neither the calibration nor the motor range falls and
        # every product stays below 2**31 (hand_config.check bounds them tighter)
        ft = [self.fsr_max, self.full, sh, last] + list(c) + list(self.cal_f)
        mt = [n, self.f_on, self.f_off, self.f_sat, self.mv_min, self.mv_max, self.mv_kick,
              self.kick_windows, self.supply_mv]
        ok = (_twins() is not None and min(ft) >= 0 and min(mt) >= 0 and self.f_sat > self.f_on
              and self.mv_max >= self.mv_min and self.kick_windows <= 255
              and (self.mv_max - self.mv_min) * (self.f_sat - self.f_on) < 1 << 31
              and all(self.cal_f[i] <= self.cal_f[i + 1] and c[i] < c[i + 1]
                      and (self.cal_f[i + 1] - self.cal_f[i]) * (c[i + 1] - c[i]) < 1 << 31
                      for i in range(last)))
        self._ftab = array("i", ft) if ok else None
        self._mtab = array("i", mt) if ok else None

    def force_of(self, counts):
        """Force (mN) for a reading on the calibration's scale (0..FSR_CAL_FULL_SCALE)."""
        c = self.cal_c
        f = self.cal_f
        if counts <= c[0]:
            return f[0]
        last = len(c) - 1
        if counts >= c[last]:
            return f[last]
        j = self._start[counts >> self._sh]
        while counts > c[j]:
            j += 1
        c0 = c[j - 1]
        f0 = f[j - 1]
        return f0 + (f[j] - f0) * (counts - c0) // (c[j] - c0)

    def sense(self):
        """Read every FSR into `forces` (mN). A reading outside 0..fsr_max raises
        ValueError naming the region."""
        hal = self.hal
        fmax = self.fsr_max
        raw = self.raw
        ftab = self._ftab
        if ftab is not None:        # the same integers, all regions in one viper call
            for r in range(self.n):
                v = hal.fsr_read(r)
                if v < 0 or v > fmax:
                    _fast.forces_of(ftab, self._start, raw, self.forces, r)     # the regions before it
                    raise ValueError("FSR region %d: reading %r outside 0..%d counts" % (r, v, fmax))
                raw[r] = v
            _fast.forces_of(ftab, self._start, raw, self.forces, self.n)
            if self.open_max >= 0:
                self._open_check()
            return
        full = self.full
        forces = self.forces
        c = self.cal_c
        f = self.cal_f
        c0 = c[0]
        last = len(c) - 1
        clast = c[last]
        start = self._start
        sh = self._sh
        for r in range(self.n):
            v = hal.fsr_read(r)
            if v < 0 or v > fmax:
                raise ValueError("FSR region %d: reading %r outside 0..%d counts" % (r, v, fmax))
            raw[r] = v
            k = v * full // fmax            # inline `force_of(k)`
            if k <= c0:
                forces[r] = f[0]
            elif k >= clast:
                forces[r] = f[last]
            else:
                j = start[k >> sh]
                while k > c[j]:
                    j += 1
                a = c[j - 1]
                b = f[j - 1]
                forces[r] = b + (f[j] - b) * (k - a) // (c[j] - a)
        if self.open_max >= 0:
            self._open_check()

    def _open_check(self):
        # `open_region`: a region reading at or below open_max for open_windows windows
        bad = -1
        for r in range(self.n):
            if self.raw[r] <= self.open_max:
                k = self._open_run[r]
                if k < self.open_windows:
                    self._open_run[r] = k + 1
                if k + 1 >= self.open_windows:
                    bad = r
            else:
                self._open_run[r] = 0
        self.open_region = bad

    def mv_of(self, force_mn, on):
        """Motor voltage (mV) for `force_mn`; `on` is whether it was in contact."""
        if force_mn < (self.f_off if on else self.f_on):
            return 0
        if force_mn >= self.f_sat:
            return self.mv_max
        f0 = self.f_on
        if force_mn <= f0:
            return self.mv_min
        return self.mv_min + (self.mv_max - self.mv_min) * (force_mn - f0) // (self.f_sat - f0)

    def drive(self):
        """Every motor's `duty` from `forces` (call after `sense()`, once per window)."""
        duty = self.duty
        mtab = self._mtab
        if mtab is not None:        # the same integers, all motors in one viper call
            _fast.motors(mtab, self.forces, self._on, self._kick, self.mv, duty)
            return
        forces = self.forces
        on = self._on
        kick = self._kick
        mvs = self.mv
        supply = self.supply_mv
        f_on = self.f_on
        f_off = self.f_off
        f_sat = self.f_sat
        mv_min = self.mv_min
        mv_max = self.mv_max
        for r in range(self.n):
            fr = forces[r]                  # inline `mv_of(fr, on[r])`
            if fr < (f_off if on[r] else f_on):
                mv = 0
            elif fr >= f_sat:
                mv = mv_max
            elif fr <= f_on:
                mv = mv_min
            else:
                mv = mv_min + (mv_max - mv_min) * (fr - f_on) // (f_sat - f_on)
            if mv == 0:
                on[r] = 0
                kick[r] = 0
            else:
                if not on[r]:
                    on[r] = 1
                    kick[r] = self.kick_windows
                if kick[r]:
                    kick[r] -= 1
                    if mv < self.mv_kick:
                        mv = self.mv_kick
            mvs[r] = mv
            duty[r] = mv * _U16 // supply

    def off(self):
        """Every motor's `duty` 0; the next contact starts with a kick again."""
        on = self._on
        kick = self._kick
        mv = self.mv
        duty = self.duty
        for r in range(self.n):
            on[r] = 0
            kick[r] = 0
            mv[r] = 0
            duty[r] = 0
