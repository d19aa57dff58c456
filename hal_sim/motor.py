"""Coin vibration motor (10 mm ERM, rated 2.5 V) on a PWM driver.

The driver's PWM is averaged by the motor's inductance and inertia:
V = duty / 65535 * SUPPLY_V. A stopped motor starts only at V >= START_V
(2.0 V, static friction); once turning it keeps turning down to STOP_V
(1.4 V). Running speed (fraction of the rated speed at RATED_V) is
(V - STOP_V) / (RATED_V - STOP_V) scaled to 1 at RATED_V, approached with a
first-order spin-up time constant TAU_UP_S (30 ms) and spin-down TAU_DOWN_S
(50 ms, coasting). Vibration amplitude (centripetal force of the eccentric
mass) goes with speed squared: `vibration` is 1.0 at rated speed.
Time above RATED_V + OVERVOLT_TOL_V is counted in `overvolt_s`.
"""

import math

SUPPLY_V = 3.3
RATED_V = 2.5
START_V = 2.0
STOP_V = 1.4
STOP_SPEED = 0.05            # below this a decaying motor has stopped
TAU_UP_S = 0.030
TAU_DOWN_S = 0.050
OVERVOLT_TOL_V = 0.05


class CoinMotor:
    """`speed` fraction of rated speed, `vibration` (speed^2), `volts`."""

    def __init__(self, name="motor"):
        self.name = name
        self.duty = 0
        self.volts = 0.0
        self.speed = 0.0
        self.overvolt_s = 0.0
        self.on_s = 0.0

    def set_duty(self, duty_u16):
        if not 0 <= duty_u16 <= 65535:
            raise ValueError("motor %s: duty %r outside 0..65535" % (self.name, duty_u16))
        self.duty = int(duty_u16)
        self.volts = self.duty * SUPPLY_V / 65535.0

    @property
    def spinning(self):
        return self.speed > STOP_SPEED

    @property
    def vibration(self):
        return self.speed * self.speed

    def steady_speed(self):
        """Speed the motor tends to at the present voltage."""
        v = self.volts
        if v < STOP_V or (not self.spinning and v < START_V):
            return 0.0
        return (v - STOP_V) / (RATED_V - STOP_V)

    def advance(self, dt):
        """Run for `dt` seconds at the present duty."""
        if dt <= 0.0:
            return
        goal = self.steady_speed()
        if goal == self.speed and self.volts <= RATED_V + OVERVOLT_TOL_V:
            if self.spinning:
                self.on_s += dt
            return
        tau = TAU_UP_S if goal > self.speed else TAU_DOWN_S
        self.speed = goal + (self.speed - goal) * math.exp(-dt / tau)
        if goal == 0.0 and self.speed < STOP_SPEED:
            self.speed = 0.0
        if self.volts > RATED_V + OVERVOLT_TOL_V:
            self.overvolt_s += dt
        if self.spinning:
            self.on_s += dt
