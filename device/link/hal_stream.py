"""A HAL over a byte stream (hardware-in-the-loop and `--interpreter micropython`).

EMG and FSR readings come in over the link (C_EMG_IN, C_FSR_IN from the
desktop simulator); servo and motor commands go back (T_ACTUATORS). The
exchange is lockstep, so a run is deterministic: every `poll()` (the app
calls it when no window is ready) first reports the actuator commands given
since the previous poll, then blocks until the next C_EMG_IN block has been
pushed into the ring. The simulator applies the commands, advances its world
by one block, and sends the FSR counts and EMG of that block. This is the
same order of events as the in-process `hal_sim.hal.SimHAL`, which is why
both give the same decisions.

The same class runs on a real board against the simulator over USB serial:
pass the board's own HAL as `inner` (its status LED follows the run) and,
only with `drive_inner=True` (hand_config HIL_DRIVES_SERVOS, `device.link.hil`),
the servo/motor commands also drive the real outputs (the board takes the
simulator's EMG instead of its ADC).

`link`: object with `readinto(buf, n)` (blocks for at least one byte,
returns the count, 0 at end of stream) and `write(buf, n)` (see
`device.link.links`). `on_command(dec)` handles any other frame (GET_INFO,
SET_MODE...) and returns True to end the run (`LinkStop` is raised out of
`poll`); a malformed C_EMG_IN/C_FSR_IN (wrong channels, length, counts out
of range) also ends it, with `error` set. Per-window path allocation-free.
"""

from array import array

from device.link import frames as P
from device.link import payloads as _pl
from device.link.links import LinkStop  # noqa: F401  (raised out of poll)
from device.ringbuf import wrap_add

_SMALL = (1 << 30) - 1


class StreamHAL:
    servos = 3
    regions = 3
    fsr_max = 4095
    supply_mv = 3300

    def __init__(self, link, channels=3, fs=2000, adc_min=0, adc_max=4095, servos=3,
                 regions=3, inner=None, on_command=None, enc=None, dec=None, drive_inner=False):
        self.link = link
        self.channels = channels
        self.fs = fs
        self.adc_min = adc_min
        self.adc_max = adc_max
        self.servos = servos
        self.regions = regions
        self.inner = inner
        self.drive = inner if drive_inner else None     # the outputs HIL may drive, or None
        self.on_command = on_command
        self.enc = enc if enc is not None else P.Encoder()
        self.dec = dec if dec is not None else P.Decoder()
        self.pulses = array("i", bytes(4 * servos))
        self.duty = array("i", bytes(4 * regions))
        self.fsr = array("i", bytes(4 * regions))
        self._smask = 0
        self._dmask = 0
        self._frame = array("H", bytes(2 * channels))
        self._rx = bytearray(P.OVERHEAD + self.dec.max_payload)
        self.ring = None
        self.consumed = 0       # EMG samples received (mod 2**30)
        self.lost = 0           # samples missing according to the C_EMG_IN indices
        self._expect = -1
        self._t_us = 0
        self._us_rem = 0
        self.status_code = 0
        self.error = None       # what ended the run when a C_EMG_IN/C_FSR_IN was malformed
        self.error_type = 0
        self.error_seq = 0

    # --- HAL contract ---
    def start_emg(self, ring):
        if ring.channels != self.channels:
            raise ValueError("ring has %d channels, the link delivers %d" % (ring.channels, self.channels))
        self.ring = ring

    def stop_emg(self):
        self.ring = None

    def ticks_us(self):
        return self._t_us

    def servo_pulse_us(self, index, pulse_us):
        self.pulses[index] = pulse_us
        self._smask |= 1 << index
        if self.drive is not None:
            self.drive.servo_pulse_us(index, pulse_us)

    def fsr_read(self, region):
        return self.fsr[region]

    def motor_duty(self, region, duty_u16):
        self.duty[region] = duty_u16
        self._dmask |= 1 << region
        if self.drive is not None:
            self.drive.motor_duty(region, duty_u16)

    def status(self, code):
        self.status_code = code
        if self.inner is not None:
            self.inner.status(code)

    def poll(self):
        """Report the actuator commands, then wait for and push one EMG block."""
        self.send_actuators()
        while True:
            t = self.read_frame()
            if t == P.C_EMG_IN or t == P.C_FSR_IN:
                try:
                    if t == P.C_EMG_IN:
                        self._emg()
                        return
                    self._fsr()
                except (P.ProtocolError, ValueError) as e:
                    self.error = e
                    self.error_type = t
                    self.error_seq = self.dec.seq
                    raise LinkStop("bad frame")
            elif self.on_command is not None:
                if self.on_command(self.dec):
                    raise LinkStop("mode changed")
            # anything else without a handler is ignored

    # --- link ---
    def send_actuators(self):
        enc = self.enc
        n = _pl.put_actuators(enc.buf, P.HEADER, self.consumed, self.pulses, self._smask,
                            self.duty, self._dmask)
        self._smask = 0
        self._dmask = 0
        self.link.write(enc.buf, enc.finish(P.T_ACTUATORS, n))

    def read_frame(self):
        """Block until a frame arrives; returns its type (BAD_VERSION included)."""
        dec = self.dec
        rx = self._rx
        link = self.link
        while True:
            t = dec.poll()
            if t != P.NONE:
                return t
            k = dec.need()
            if k > len(rx):
                k = len(rx)
            got = link.readinto(rx, k)
            if not got:
                raise LinkStop("end of stream")
            dec.feed(rx, 0, got)

    def _fsr(self):
        dec = self.dec
        b = dec.buf
        p = dec.pos
        r = b[p]
        if r != self.regions or dec.length != 1 + 2 * r:
            raise P.ProtocolError("FSR_IN: %d regions in %d bytes, expected %d regions"
                                  % (r, dec.length, self.regions))
        for i in range(r):
            self.fsr[i] = P.get_u16(b, p + 1 + 2 * i)

    def _emg(self):
        dec = self.dec
        b = dec.buf
        p = dec.pos
        n = _pl.check_samples(b, p, dec.length, self.channels)
        index = P.get_u32(b, p)
        if self._expect >= 0:
            gap = _pl.sample_gap(index, self._expect)
            if gap > 0:
                self.lost = self.lost + gap if self.lost < _SMALL - gap else _SMALL
        self._expect = (index + n) & P.INDEX_MASK
        kind = b[p + P.S_ENC]
        data = p + P.SAMPLE_HEADER
        ring = self.ring
        frame = self._frame
        c_n = self.channels
        j = 0
        for _ in range(n):
            for c in range(c_n):
                frame[c] = _pl.get_value(b, data, j, kind)
                j += 1
            if ring is not None:
                ring.push_frame(frame)
        self.consumed = wrap_add(self.consumed, n)
        # microseconds of n samples, exact floor like n * 10**6 // fs, kept small
        rem = self._us_rem + n * 1000000
        fs = self.fs
        self._t_us = wrap_add(self._t_us, rem // fs)
        self._us_rem = rem % fs
