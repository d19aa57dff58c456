"""The weights module's main fields and its checksums: FORMAT, FIELDS,
`checksum_of` (Adler-32 over the canonical integer stream) and the field
readers the validators share (`device.model` for the field list)."""

FORMAT = "myohand-weights"
FORMAT_VERSION = 2

#: (name, kind) in checksum order; kind: "i" int, "s" str, "t" tuple of ints, "n" tuple of str
FIELDS = (
    ("FORMAT", "s"), ("FORMAT_VERSION", "i"),
    ("CHANNELS", "i"), ("FS", "i"), ("WINDOW", "i"), ("HOP", "i"),
    ("ADC_MIN", "i"), ("ADC_MAX", "i"), ("ELECTRODES", "t"),
    ("FEATURES", "s"), ("FEATURES_VERSION", "i"), ("FEATURE_PARAMS", "t"),
    ("TRANSFORM", "s"), ("CLASS_NAMES", "n"),
    ("N_IN", "i"), ("N_HIDDEN", "i"), ("N_OUT", "i"), ("F1", "i"), ("F2", "i"),
    ("PRE", "t"), ("OFF", "t"), ("MUL", "t"),
    ("W1", "t"), ("B1", "t"), ("W2", "t"), ("B2", "t"),
    ("VOTE_N", "i"), ("ONSET_K", "i"), ("CONF_MIN_Q14", "t"), ("REST_GATE_Q4", "t"),
)

class WeightsError(ValueError):
    """A weights module is corrupt, inconsistent, or for another configuration."""


def _stream(get, fields=FIELDS):
    # canonical integer stream of all fields (names included) for the checksum
    for name, kind in fields:
        for ch in name:
            yield ord(ch)
        v = get(name)
        if kind == "i":
            yield v
        elif kind == "s":
            yield len(v)
            for ch in v:
                yield ord(ch)
        elif kind == "t":
            yield len(v)
            for x in v:
                yield x
        else:
            yield len(v)
            for s in v:
                yield len(s)
                for ch in s:
                    yield ord(ch)


def checksum_of(get, fields=FIELDS):
    """Adler-32 over each value's low 32 bits (4 bytes, little-endian)."""
    a = 1
    b = 0
    for v in _stream(get, fields):
        v &= 0xFFFFFFFF
        for _ in range(4):
            a = (a + (v & 0xFF)) % 65521
            b = (b + a) % 65521
            v >>= 8
    return (b << 16) | a


def checksum(module):
    """Checksum of a weights module (or any object with the FIELDS as attributes)."""
    return checksum_of(lambda n: getattr(module, n))


def _fail(where, msg):
    raise WeightsError("weights module %s: %s" % (where, msg))


def _get(mod, where, name, kind):
    if not hasattr(mod, name):
        _fail(where, "missing field %s" % name)
    v = getattr(mod, name)
    ok = True
    if kind == "i":
        ok = isinstance(v, int) and not isinstance(v, bool)
    elif kind == "s":
        ok = isinstance(v, str)
    elif kind == "t":
        ok = isinstance(v, tuple) and all(isinstance(x, int) for x in v)
    else:
        ok = isinstance(v, tuple) and all(isinstance(x, str) for x in v)
    if not ok:
        _fail(where, "field %s has the wrong type (%s expected)"
              % (name, {"i": "int", "s": "str", "t": "tuple of int", "n": "tuple of str"}[kind]))
    return v
