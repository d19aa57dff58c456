"""Quantise a float network into the device's fixed-point format, emulate the
device's integer inference in numpy, and write the weights module.

Formats are defined in `device.dsp.network` (kernel) and `device.model` (module
fields, bounds, checksum); this module only produces numbers that satisfy
them. `QuantModel.predict` is bit-identical to `device.dsp.network.mlp`
(tested against the device kernels under CPython and MicroPython).
"""

import os
import tempfile
from pathlib import Path

import numpy as np

from device import config
from device import model as dmodel
from device import model_blocks as blocks
from device import model_plausible as dmp
from device.dsp.luts import EXP_Q14, TANH_Q12
from host.files import give_umask_mode
from trainer.features import transform as feat_transform

_TANH = np.asarray(TANH_Q12, dtype=np.int64)
_EXP = np.asarray(EXP_Q14, dtype=np.int64)
_I16 = 32767
_MAX_FRAC = 15


def _frac_bits(w, b, scale_in, limit, b_scale):
    """Largest fraction-bit count f (<= 15) with every |round(w * 2**f)| <= 32767
    and each row's |b| + scale_in * sum|w| below `limit`."""
    for f in range(_MAX_FRAC, -1, -1):
        wq = np.round(w * (1 << f)).astype(np.int64)
        bq = np.round(b * b_scale * (1 << f)).astype(np.int64)
        if np.abs(wq).max(initial=0) > _I16:
            continue
        if (np.abs(bq) + scale_in * np.abs(wq).sum(axis=1)).max(initial=0) >= limit:
            continue
        return f, wq, bq
    raise ValueError("weights too large to quantise inside the device's 2**30 bound")


class QuantModel:
    """Integer network plus the configuration it was trained for (`meta`)."""

    def __init__(self, fields, meta):
        self.fields = fields          # name -> int / str / tuple, as in the module
        self.meta = meta
        f = fields
        self.n_in, self.n_hidden, self.n_out = f["N_IN"], f["N_HIDDEN"], f["N_OUT"]
        self.pre = np.asarray(f["PRE"], dtype=np.int64)
        self.off = np.asarray(f["OFF"], dtype=np.int64)
        self.mul = np.asarray(f["MUL"], dtype=np.int64)
        self.w1 = np.asarray(f["W1"], dtype=np.int64).reshape(self.n_hidden, self.n_in)
        self.b1 = np.asarray(f["B1"], dtype=np.int64)
        self.w2 = np.asarray(f["W2"], dtype=np.int64).reshape(self.n_out, self.n_hidden)
        self.b2 = np.asarray(f["B2"], dtype=np.int64)
        self.f1, self.f2 = f["F1"], f["F2"]

    def inputs(self, feats):
        """Q12 network inputs z [n, F] from integer features [n, F]."""
        u = feat_transform(np.asarray(feats, dtype=np.int64), self.fields["TRANSFORM"])
        t = np.minimum(u >> self.pre, _I16)
        return np.clip(((t - self.off) * self.mul) >> 8, -_I16, _I16)

    def forward(self, feats):
        """All integer intermediates: dict of z, acc1, h, logits (int64 arrays)."""
        z = self.inputs(feats)
        acc1 = z @ self.w1.T + self.b1
        a = acc1 >> self.f1
        aa = np.abs(a)
        i = aa >> 7
        ic = np.minimum(i, 255)
        y = _TANH[ic] + (((_TANH[ic + 1] - _TANH[ic]) * (aa & 127)) >> 7)
        y = np.where(i >= 256, _TANH[256], y)
        h = np.where(a < 0, -y, y)
        logits = h @ self.w2.T + self.b2
        return {"z": z, "acc1": acc1, "h": h, "logits": logits}

    def predict(self, feats):
        """(class index [n], confidence Q14 [n]) exactly as the device computes them."""
        lg = self.forward(feats)["logits"]
        best = np.argmax(lg, axis=1)
        q = lg >> (8 + self.f2)
        g = q.max(axis=1, keepdims=True) - q
        e = np.where(g < 256, _EXP[np.minimum(g, 255)], 0).sum(axis=1)
        conf = (int(_EXP[0]) << 14) // e
        return best, conf


def quantize(W1, b1, W2, b2, mean, std, meta):
    """Quantise float layers (W1 [H,F], b1 [H], W2 [K,H], b2 [K]) that expect
    z = (u - mean) / std, u = transform(features). `meta` keys: n_channels, fs,
    window, hop, adc_min, adc_max, feature_set, feature_params, transform,
    class_names, electrodes (optional), u_max (optional [F]: largest u seen, for
    the "linear" transform's input shifts), gain (optional: the recordings'
    front-end gain, V/V, 0 = unknown; written as GAIN)."""
    W1, b1, W2, b2 = (np.asarray(a, dtype=np.float64) for a in (W1, b1, W2, b2))
    mean, std = np.asarray(mean, dtype=np.float64), np.asarray(std, dtype=np.float64)
    nh, nf = W1.shape
    nk = W2.shape[0]
    if meta["transform"] == "log2":
        pre = np.zeros(nf, dtype=np.int64)
    else:
        u_max = np.asarray(meta.get("u_max", np.full(nf, config.SMALL_INT - 1)), dtype=np.int64)
        pre = np.zeros(nf, dtype=np.int64)
        while np.any((2 * u_max) >> pre > _I16):
            pre += ((2 * u_max) >> pre) > _I16
    off = np.round(mean / (1 << pre)).astype(np.int64)
    mul = np.round((1 << (20 + pre)) / np.maximum(std, 1e-9)).astype(np.int64)
    mul = np.clip(mul, 1, _I16)
    f1, w1q, b1q = _frac_bits(W1, b1, config.Z_CLAMP, config.SMALL_INT, config.Z_ONE)
    f2, w2q, b2q = _frac_bits(W2, b2, config.Z_ONE, config.BIAS_OFFSET, config.Z_ONE)
    electrodes = tuple(int(e) for e in meta.get("electrodes", range(meta["n_channels"])))
    fields = {
        "FORMAT": dmodel.FORMAT, "FORMAT_VERSION": dmodel.FORMAT_VERSION,
        "CHANNELS": int(meta["n_channels"]), "FS": int(round(float(meta["fs"]))),
        "WINDOW": int(meta["window"]), "HOP": int(meta["hop"]),
        "ADC_MIN": int(meta["adc_min"]), "ADC_MAX": int(meta["adc_max"]),
        "ELECTRODES": electrodes,
        "FEATURES": meta["feature_set"], "FEATURES_VERSION": config.FEATURE_SETS[meta["feature_set"]],
        "FEATURE_PARAMS": tuple(int(p) for p in meta["feature_params"]),
        "TRANSFORM": meta["transform"], "CLASS_NAMES": tuple(meta["class_names"]),
        "N_IN": int(nf), "N_HIDDEN": int(nh), "N_OUT": int(nk), "F1": int(f1), "F2": int(f2),
        "PRE": tuple(int(v) for v in pre), "OFF": tuple(int(v) for v in off),
        "MUL": tuple(int(v) for v in mul),
        "W1": tuple(int(v) for v in w1q.ravel()), "B1": tuple(int(v) for v in b1q),
        "W2": tuple(int(v) for v in w2q.ravel()), "B2": tuple(int(v) for v in b2q),
        "VOTE_N": 0, "ONSET_K": 0, "CONF_MIN_Q14": (), "REST_GATE_Q4": (),
    }
    fields["CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n])
    if meta.get("gain") is not None:        # the front-end gain it was trained at (device.model.load_gain)
        fields["GAIN"] = int(round(float(meta["gain"])))
        fields["GAIN_CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n], dmodel.GAIN_FIELDS)
    if meta.get("quality"):          # signal-quality limits (trainer.quality)
        for name, _ in dmodel.QUALITY_FIELDS:
            fields[name] = tuple(int(v) for v in meta["quality"][name])
        ref = dmodel.RUN_REF_FIELDS[0][0]
        if ref in meta["quality"]:   # the flat run's reference (absent: limits fitted before it)
            fields[ref] = int(meta["quality"][ref])
        fields["QUALITY_CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n],
                                                        dmodel.quality_fields(ref in fields))
    return QuantModel(fields, dict(meta))


def with_control(qm, vote_n=0, onset_k=0, conf_min_q14=(), rest_gate_q4=()):
    """A copy of `qm` carrying this control calibration (see `device.hand.gate`;
    0 / () = the device's hand_config default), re-signed."""
    fields = dict(qm.fields, VOTE_N=int(vote_n), ONSET_K=int(onset_k),
                  CONF_MIN_Q14=tuple(int(v) for v in conf_min_q14),
                  REST_GATE_Q4=tuple(int(v) for v in rest_gate_q4))
    fields["CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n])
    return QuantModel(fields, qm.meta)


def with_onset(qm, onset_q14):
    """A copy of `qm` carrying the evidence-onset block (ONSET_Q14, see
    `device.model.load_onset`), or without it for 0."""
    fields = {k: v for k, v in qm.fields.items() if k not in ("ONSET_Q14", "ONSET_CHECKSUM")}
    if onset_q14:
        fields["ONSET_Q14"] = int(onset_q14)
        fields["ONSET_CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n], blocks.ONSET_FIELDS)
    return QuantModel(fields, qm.meta)


def with_speed(qm, levels):
    """A copy of `qm` carrying the proportional-speed block (`levels`: (rest
    Q4, level Q4 per class), see `device.model.load_speed`), or without it for None."""
    fields = {k: v for k, v in qm.fields.items()
              if k not in ("SPEED_REST_Q4", "SPEED_LEVEL_Q4", "SPEED_CHECKSUM")}
    if levels is not None:
        fields["SPEED_REST_Q4"] = int(levels[0])
        fields["SPEED_LEVEL_Q4"] = tuple(int(v) for v in levels[1])
        fields["SPEED_CHECKSUM"] = dmodel.checksum_of(lambda n: fields[n], blocks.SPEED_FIELDS)
    return QuantModel(fields, qm.meta)


def with_plausible(qm, block):
    """A copy of `qm` carrying the PLAUS_* block `block` (`trainer.plausible.fit_block`:
    the fields and PLAUS_CHECKSUM); None removes it."""
    fields = {k: v for k, v in qm.fields.items() if k != "PLAUS" and not k.startswith("PLAUS_")}
    if block:
        fields.update(block)
    return QuantModel(fields, qm.meta)


def _render_tuple(vals, per_line=12):
    vals = [repr(v) for v in vals]
    if len(vals) <= per_line:
        return "(" + ", ".join(vals) + ("," if len(vals) == 1 else "") + ")"
    rows = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return "(\n    " + ",\n    ".join(rows) + ",\n)"


def render(qm, header=""):
    """Source text of the weights module (deterministic: same model, same bytes)."""
    doc = "myohand weights module, generated by `trainer fit`; do not edit (CHECKSUM guards it)."
    lines = ['"""' + doc]
    if header:
        lines += [""] + [ln.rstrip() for ln in header.strip().splitlines()]
    lines += ['"""', ""]
    for name, kind in dmodel.FIELDS + (("CHECKSUM", "x"),):
        v = qm.fields[name]
        if kind in ("t", "n"):
            lines.append("%s = %s" % (name, _render_tuple(v)))
        elif kind == "x":
            lines.append("%s = 0x%08x" % (name, v))
        else:
            lines.append("%s = %r" % (name, v))
    if "QUALITY_CHECKSUM" in qm.fields:
        for name, _ in dmodel.QUALITY_FIELDS:
            lines.append("%s = %s" % (name, _render_tuple(qm.fields[name])))
        for name, _ in dmodel.RUN_REF_FIELDS:
            if name in qm.fields:
                lines.append("%s = %d" % (name, qm.fields[name]))
        lines.append("QUALITY_CHECKSUM = 0x%08x" % qm.fields["QUALITY_CHECKSUM"])
    if "GAIN_CHECKSUM" in qm.fields:
        lines.append("GAIN = %d" % qm.fields["GAIN"])
        lines.append("GAIN_CHECKSUM = 0x%08x" % qm.fields["GAIN_CHECKSUM"])
    if "ONSET_CHECKSUM" in qm.fields:
        lines.append("ONSET_Q14 = %d" % qm.fields["ONSET_Q14"])
        lines.append("ONSET_CHECKSUM = 0x%08x" % qm.fields["ONSET_CHECKSUM"])
    if "SPEED_CHECKSUM" in qm.fields:
        lines.append("SPEED_REST_Q4 = %d" % qm.fields["SPEED_REST_Q4"])
        lines.append("SPEED_LEVEL_Q4 = %s" % _render_tuple(qm.fields["SPEED_LEVEL_Q4"]))
        lines.append("SPEED_CHECKSUM = 0x%08x" % qm.fields["SPEED_CHECKSUM"])
    if "PLAUS_CHECKSUM" in qm.fields:
        for name, _ in dmp.PLAUS_FIELDS:
            lines.append("%s = %s" % (name, _render_tuple(qm.fields[name])))
        lines.append("PLAUS_CHECKSUM = 0x%08x" % qm.fields["PLAUS_CHECKSUM"])
    return "\n".join(lines) + "\n"


def write_weights_module(path, qm, header=""):
    """Write the module atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    text = render(qm, header)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent or ".")
    try:
        give_umask_mode(fd)         # not mkstemp's 0600
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_weights_module(path):
    """Import a weights module from a file path (not validated: see `device.model.load_model`)."""
    from host.pyfile import import_file
    try:
        return import_file(path)
    except SyntaxError as e:
        raise dmodel.WeightsError("weights module %s: not valid Python (%s): the file is corrupt" % (path, e)) from e


def from_module(mod):
    """QuantModel of a validated weights module (for `trainer eval`)."""
    m = dmodel.load_model(mod)
    fields = {name: getattr(mod, name) for name, _ in dmodel.FIELDS}
    fields["CHECKSUM"] = mod.CHECKSUM
    if m.quality is not None:
        for name, _ in dmodel.QUALITY_FIELDS + dmodel.RUN_REF_FIELDS:
            if hasattr(mod, name):
                fields[name] = getattr(mod, name)
        fields["QUALITY_CHECKSUM"] = mod.QUALITY_CHECKSUM
    if hasattr(mod, "GAIN_CHECKSUM"):
        fields["GAIN"], fields["GAIN_CHECKSUM"] = mod.GAIN, mod.GAIN_CHECKSUM
    if hasattr(mod, "ONSET_CHECKSUM"):
        fields["ONSET_Q14"], fields["ONSET_CHECKSUM"] = mod.ONSET_Q14, mod.ONSET_CHECKSUM
    if hasattr(mod, "SPEED_CHECKSUM"):
        fields["SPEED_REST_Q4"], fields["SPEED_LEVEL_Q4"] = mod.SPEED_REST_Q4, tuple(mod.SPEED_LEVEL_Q4)
        fields["SPEED_CHECKSUM"] = mod.SPEED_CHECKSUM
    if m.plausible is not None:
        for name, _ in dmp.PLAUS_FIELDS:
            fields[name] = getattr(mod, name)
        fields["PLAUS_CHECKSUM"] = mod.PLAUS_CHECKSUM
    meta = {"n_channels": m.channels, "fs": m.fs, "window": m.window, "hop": m.hop,
            "adc_min": m.adc_min, "adc_max": m.adc_max, "feature_set": m.features,
            "feature_params": m.feature_params, "transform": m.transform,
            "class_names": m.class_names, "electrodes": m.electrodes, "gain": m.gain}
    return QuantModel(fields, meta)
