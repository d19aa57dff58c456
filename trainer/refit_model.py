"""The re-fitted network of `trainer refit` (see `trainer.refit`): the old
weights dequantised, fed through an affine input map fitted on the new
windows, and/or the new class statistics' LDA beside it.
"""

import numpy as np

from device import config
from trainer import features, lda
from trainer.evaluate import FitError
from trainer.fit_data import normalise, normaliser

PENALTY = 0.1             # input map: loss += PENALTY * (|A - I|^2 + |c|^2)
ITERATIONS = 100          # L-BFGS iterations of the input map
# Amplitude gains added to the short recording's windows (log2 features shifted
# exactly as the gain shifts them, `features.gain_shift_q8`): one repetition
# shows one effort level, the next day's effort differs.
AUGMENT = (0.7, 1.4)
KINDS = ("net+lda", "net", "lda", "renorm")   # see `refit_layers`
KIND = "net+lda"          # the best mean on the TRAIN files (`trainer.refit`'s docstring)


class RefitError(FitError):
    """A user-facing problem with the inputs of `trainer refit`."""


def dequantize(qm):
    """Float layers (W1 [H,F], b1 [H], W2 [K,H], b2 [K]) and the (mean, std)
    of the transformed features that `qm` (export.quantize's output) encodes:
    z = (u - mean) / std, logits = tanh(z W1' + b1) W2' + b2."""
    f = qm.fields
    if f["TRANSFORM"] != "log2":
        raise RefitError("OLD_WEIGHTS uses the %r input transform; refit handles log2 (refit it with "
                         "`trainer fit`)" % f["TRANSFORM"])
    one = float(config.Z_ONE)
    w1 = qm.w1 / float(1 << qm.f1)
    b1 = qm.b1 / (one * (1 << qm.f1))
    w2 = qm.w2 / float(1 << qm.f2)
    b2 = qm.b2 / (one * (1 << qm.f2))
    mean = qm.off.astype(np.float64)
    std = float(1 << 20) / qm.mul.astype(np.float64)
    return (w1, b1, w2, b2), mean, std


def input_map(z, y, init, penalty=PENALTY, iterations=ITERATIONS):
    """The old network (`init` = W1, b1, W2, b2, frozen) fed through an affine
    map of its inputs, z -> A z + c, fitted on (z, y): cross-entropy + penalty
    * (|A - I|^2 + |c|^2), one L-BFGS run of at most `iterations` iterations
    (deterministic: float64, one thread). The map folds into the first layer:
    returns (W1 A, b1 + W1 c, W2, b2)."""
    import torch
    from trainer.model import deterministic
    with deterministic():
        w1, b1, w2, b2 = (torch.as_tensor(np.asarray(a_, dtype=np.float64)) for a_ in init)
        n = w1.shape[1]
        eye = torch.eye(n, dtype=torch.float64)
        d = torch.zeros((n, n), dtype=torch.float64, requires_grad=True)
        c = torch.zeros(n, dtype=torch.float64, requires_grad=True)
        x = torch.as_tensor(np.asarray(z, dtype=np.float64))
        t = torch.as_tensor(np.asarray(y, dtype=np.int64))
        ce = torch.nn.CrossEntropyLoss()
        opt = torch.optim.LBFGS([d, c], lr=1.0, max_iter=iterations, line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            logits = torch.tanh((x @ (eye + d).T + c) @ w1.T + b1) @ w2.T + b2
            loss = ce(logits, t) + penalty * ((d ** 2).sum() + (c ** 2).sum())
            loss.backward()
            return loss

        opt.step(closure)
        a_m = (eye + d).detach().numpy()
        c_v = c.detach().numpy()
    w1n, b1n, w2n, b2n = (np.asarray(v, dtype=np.float64) for v in init)
    return w1n @ a_m, b1n + w1n @ c_v, w2n, b2n


def joined(net, lda_layers):
    """One F-(H+K)-K network whose logits are the sum of the two networks'
    (hidden layers side by side): runs on the device's kernel unchanged."""
    w1a, b1a, w2a, b2a = net
    w1b, b1b, w2b, b2b = lda_layers
    return (np.vstack([w1a, w1b]), np.concatenate([b1a, b1b]), np.hstack([w2a, w2b]), b2a + b2b)


def augmented(u, y, n_channels, feature_set, gains=AUGMENT):
    """(u, y) with copies of every window at each amplitude gain in `gains`
    (log2 features: `features.gain_shift_q8`)."""
    if not gains:
        return u, y
    us = [u] + [np.maximum(0, u + features.gain_shift_q8(feature_set, n_channels, g)) for g in gains]
    return np.vstack(us), np.tile(y, len(us))


def refit_layers(old_qm, u, y, n_classes, kind=KIND, penalty=PENALTY, iterations=ITERATIONS,
                 gains=AUGMENT):
    """(layers, mean, std) adapted to transformed features u [W, F] with labels y:
    the normalisation re-estimated on u (`normaliser`), then by `kind`:
      "net"      the old network through a fitted map of its inputs (`input_map`)
      "lda"      the new class statistics (class means, pooled covariance) as an
                 LDA through the same integer kernel (`lda.as_network`)
      "net+lda"  both, their logits summed (`joined`)
      "renorm"   the old network on the new normalisation alone
    The input map is fitted on the windows augmented at the gains in `gains`
    (on the TRAIN files it helped the map, 0.764 -> 0.769 mean, and not the LDA,
    0.759 -> 0.756)."""
    init, _, _ = dequantize(old_qm)
    mean, std = normaliser(u)
    z = normalise(u, mean, std)
    if kind not in KINDS:
        raise ValueError("kind must be one of %s, got %r" % (", ".join(KINDS), kind))
    if kind == "renorm":
        return init, mean, std
    parts = []
    if kind in ("net", "net+lda"):
        ua, ya = augmented(u, y, old_qm.fields["CHANNELS"], old_qm.fields["FEATURES"], gains)
        parts.append(input_map(normalise(ua, mean, std), ya, init, penalty, iterations))
    if kind in ("lda", "net+lda"):
        parts.append(lda.as_network(lda.LDA().fit(z, y, n_classes), z))
    return (parts[0] if len(parts) == 1 else joined(*parts)), mean, std
