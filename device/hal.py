"""The hardware abstraction layer: what `device/` needs from a board or a simulator.

A HAL is a duck-typed object. Boards (`boards/*/hal.py`) and the simulator
(`hal_sim`) implement every method below; nothing in `device/` knows which one
it runs on. Methods are called from the application loop, never from an IRQ,
except where noted. None of them may allocate on the per-window path.

Units: pulse widths in microseconds, ADC counts as the board delivers them,
PWM duty as 0..65535 of the supply, time in microseconds (wrapping at 2**30
like `time.ticks_us`, compare with `device.ticks.ticks_diff`).

Optional members (safety, see README "Safety"): `guard` (attribute the App
sets to its `device.safety.watchdog.Guard`; the sampling path calls
`guard.tick(n)` for every n samples taken, from an IRQ if need be),
`watchdog(timeout_ms)` (starts the hardware watchdog, returns an object with
`feed()` or None), `posture_store` (non-volatile) and `posture_fast`
(reset-surviving RAM), slot stores for `device.safety.posture` (`slots` >= 2,
`load(i)` -> bytes or None, `save(i, buf)`), `missed` (samples the sampling timer could not take).
"""


class HAL:
    """Base class documenting the contract; subclasses override everything."""

    #: EMG channels delivered by `start_emg` (matches the weights' CHANNELS)
    channels = 3
    #: EMG sample rate per channel (Hz)
    fs = 2000
    #: raw ADC range of the EMG counts written into the ring (inclusive)
    adc_min = 0
    adc_max = 4095
    #: servo outputs: 0 thumb, 1 fingers, 2 wrist
    servos = 3
    #: force-sensing resistor inputs and coin-motor outputs (one per region)
    regions = 3
    #: FSR ADC full scale (counts); the FSR divider voltage reads 0..fsr_max
    fsr_max = 4095
    #: supply of the coin-motor drivers, millivolts (duty = V_motor / V_supply)
    supply_mv = 3300

    def start_emg(self, ring):
        """Start filling `ring` (a `device.ringbuf.RingBuffer`) with one frame of
        `channels` raw counts per 1/fs seconds. On a board a timer IRQ or DMA calls
        `ring.push_frame`; in the simulator `poll()` does."""
        raise NotImplementedError

    def stop_emg(self):
        """Stop sampling (the ring keeps what it has)."""
        raise NotImplementedError

    def poll(self):
        """Called by the loop while no window is ready. A board may idle here
        (`machine.idle()`); a polling board reads its ADC; the simulator advances
        simulated time by at least one sample period."""
        raise NotImplementedError

    def ticks_us(self):
        """Monotonic microseconds (wrapping; use `ticks_diff`)."""
        raise NotImplementedError

    def servo_pulse_us(self, index, pulse_us):
        """Drive servo `index` with `pulse_us` microseconds at 50 Hz; 0 stops the
        pulses (the servo goes limp). Only `device.hand.motion` calls it."""
        raise NotImplementedError

    def fsr_read(self, region):
        """FSR voltage-divider reading of `region`, counts 0..fsr_max."""
        raise NotImplementedError

    def motor_duty(self, region, duty_u16):
        """Coin motor of `region`: PWM duty 0..65535 of `supply_mv`. Only
        `device.hand.motion` calls it (and, with duty 0, the deadline's
        `device.safety.watchdog.Guard.tick`)."""
        raise NotImplementedError

    def status(self, code):
        """Optional status LED/buzzer: 0 off, 1 running, 2 hold/fault, 3 the
        on phase of the boot-error blink (device.board_main), 4 / 5 the
        LED-on / LED-off phases of the posture-store fault blink
        (device.app STATUS_STORE_ON / STATUS_STORE_OFF)."""
        return None
