"""Board profiles: what each supported board samples and holds (data only).

One home for the figures that `trainer fit --board`, `python -m boards.build`,
`hal_sim` and the tests read. Importable on the desktop without numpy,
torch or `machine` (plain dicts and tuples).

Fields of each profile:
- `title`: the board as a maker buys it;
- `runtime`: "micropython", "circuitpython" or "sim" (the desktop simulator);
- `hal`: the `boards/<hal>/` folder with its HAL, pin map and main.py (None: the simulator);
- `arch`: mpy-cross `-march` of its .mpy build (None: the build copies .py sources);
- `fs_hz`: EMG sample rate per channel of its HAL (Hz; `boards/<hal>/pins.FS_HZ`, tested);
- `channels`: EMG inputs its pin map wires (the weights may read at most this many);
- `adc_bits`: ADC counts the HAL delivers (0 .. 2**adc_bits - 1);
- `flash_bytes`: the user filesystem the stock firmware leaves for our files, in bytes
  (MicroPython's default partition / CircuitPython's CIRCUITPY drive; a board with a
  larger flash chip has more);
- `kernels`: the fast twins its build carries: "asm" (inline Thumb: `*_asm.py`, ARM
  only), "viper" (`*_viper.py`, MicroPython's native emitter); the pure-Python
  definitions are always there and used where a twin is absent;
- `weights`: the default weights module its build installs as `device/trained/weights.py`
  (trained at its `fs_hz`).
"""

DEFAULT_WEIGHTS_2K = "device/trained/weights.py"        # td3, 2000 Hz (the Pico's rate)
DEFAULT_WEIGHTS_1K = "device/trained/weights_1k.py"     # td3, 1000 Hz (ESP32, CircuitPython)

ADC_BITS = 12                   # every board here reads 12-bit counts (`read_u16() >> 4`)
EMG_CHANNELS = 3                # every pin map wires three EMG inputs

PROFILES = {
    "pico": {
        "title": "Raspberry Pi Pico (RP2040, Cortex-M0+)", "runtime": "micropython", "hal": "pico",
        "arch": "armv6m", "fs_hz": 2000, "channels": EMG_CHANNELS, "adc_bits": ADC_BITS,
        "flash_bytes": 1408 * 1024, "kernels": ("asm", "viper"), "weights": DEFAULT_WEIGHTS_2K,
    },
    "pico2": {
        "title": "Raspberry Pi Pico 2 (RP2350, Arm Cortex-M33)", "runtime": "micropython", "hal": "pico",
        "arch": "armv7emsp", "fs_hz": 2000, "channels": EMG_CHANNELS, "adc_bits": ADC_BITS,
        "flash_bytes": 3 * 1024 * 1024, "kernels": ("asm", "viper"), "weights": DEFAULT_WEIGHTS_2K,
    },
    "pico2-riscv": {
        "title": "Raspberry Pi Pico 2 in RISC-V mode (RP2350, Hazard3)", "runtime": "micropython",
        "hal": "pico", "arch": "rv32imc", "fs_hz": 2000, "channels": EMG_CHANNELS, "adc_bits": ADC_BITS,
        "flash_bytes": 3 * 1024 * 1024, "kernels": ("viper",), "weights": DEFAULT_WEIGHTS_2K,
    },
    "esp32": {
        "title": "ESP32 / ESP32-S3 DevKit (Xtensa)", "runtime": "micropython", "hal": "esp32",
        "arch": "xtensawin", "fs_hz": 1000, "channels": EMG_CHANNELS, "adc_bits": ADC_BITS,
        "flash_bytes": 2 * 1024 * 1024, "kernels": ("viper",), "weights": DEFAULT_WEIGHTS_1K,
    },
    "esp32c3": {
        "title": "ESP32-C3 / C6 (RISC-V)", "runtime": "micropython", "hal": "esp32",
        "arch": "rv32imc", "fs_hz": 1000, "channels": EMG_CHANNELS, "adc_bits": ADC_BITS,
        "flash_bytes": 2 * 1024 * 1024, "kernels": ("viper",), "weights": DEFAULT_WEIGHTS_1K,
    },
    "feather-m4": {
        "title": "Adafruit Feather M4 Express (SAMD51) on CircuitPython 9", "runtime": "circuitpython",
        "hal": "circuitpython", "arch": None, "fs_hz": 1000, "channels": EMG_CHANNELS, "adc_bits": ADC_BITS,
        "flash_bytes": 2 * 1024 * 1024, "kernels": (), "weights": DEFAULT_WEIGHTS_1K,
    },
    "sim": {
        "title": "the simulator (python -m hal_sim)", "runtime": "sim", "hal": None,
        "arch": None, "fs_hz": 2000, "channels": EMG_CHANNELS, "adc_bits": ADC_BITS,
        "flash_bytes": None, "kernels": (), "weights": DEFAULT_WEIGHTS_2K,
    },
}
BOARDS = tuple(PROFILES)                                    # every profile, the simulator last
HARDWARE = tuple(b for b in BOARDS if PROFILES[b]["hal"])   # the ones `boards.build` builds
# Thumb architectures: the only ones where the inline-assembler files compile
THUMB_ARCHS = ("armv6m", "armv7m", "armv7emsp")


def get(name):
    """The profile dict of board `name`; ValueError naming the known boards."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError("unknown board %r (boards: %s)" % (name, ", ".join(BOARDS))) from None


def adc_range(name):
    """(adc_min, adc_max) counts of board `name`."""
    return 0, (1 << get(name)["adc_bits"]) - 1


def problems(name, fs_hz, channels, adc_min, adc_max):
    """Why weights with these figures cannot run on board `name`: a list of
    short texts, empty when they fit. The simulator takes weights at any rate
    (it simulates at the weights' rate) and ADC range (it replays a recording in
    its own range; its simulated subjects give 0..4095); a board's HAL samples
    at its own rate and range. The
    HAL (and the simulated subject) has exactly `channels` EMG inputs and
    `device.app.App` needs the weights to read all of them."""
    p = get(name)
    out = []
    if p["runtime"] != "sim" and int(fs_hz) != p["fs_hz"]:
        out.append("trained at %d Hz, the board samples at %d Hz" % (int(fs_hz), p["fs_hz"]))
    if channels != p["channels"]:
        out.append("reads %d EMG channels, the board has %d" % (channels, p["channels"]))
    lo, hi = adc_range(name)
    if p["runtime"] != "sim" and (adc_min, adc_max) != (lo, hi):
        out.append("expects ADC counts %d..%d, the board gives %d..%d" % (adc_min, adc_max, lo, hi))
    return out


def fitting(fs_hz, channels, adc_min, adc_max):
    """The boards (names) that weights with these figures run on."""
    return [b for b in BOARDS if not problems(b, fs_hz, channels, adc_min, adc_max)]
