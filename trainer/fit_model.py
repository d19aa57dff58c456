"""The fit's model steps: the epoch count, and a quantised model trained on a
subset of the training windows (the final one on all of them, the
cross-validated ones without one validation group).

Every model is deterministic (`trainer.model.train`: fixed seed, one thread,
float64; the LDA has no randomness), so the same call gives the same bytes
whatever was trained before it.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from trainer import export, features, lda, model
from trainer.evaluate import log
from trainer.fit_data import normalise, normaliser


@dataclass(frozen=True)
class NetOptions:
    """How the network is trained (`trainer.model.train`)."""
    hidden: int = model.HIDDEN          # hidden units
    seed: int = 0
    optimizer: str = model.OPTIMIZER    # "lbfgs" or "adam"
    lr: float = model.LR                # None: the optimizer's default
    weight_decay: float = model.WEIGHT_DECAY
    max_epochs: int = model.MAX_EPOCHS
    patience: int = model.PATIENCE      # checks without a better validation loss ("last")
    progress: bool = False              # progress bars on stderr
    augment: tuple = ()                 # amplitude gains added to training (log2 features)

    def train_kw(self):
        return dict(hidden=self.hidden, seed=self.seed, optimizer=self.optimizer, lr=self.lr,
                    weight_decay=self.weight_decay)


@dataclass(frozen=True)
class Epochs:
    """The epoch count of every net of the fit, and how it was chosen."""
    n: int
    val_accuracy: float     # validation accuracy at n (None: fixed count)
    description: str


def choose_epochs(ts, validation, net):
    """`Epochs` for the training set `ts` (u and groups): "folds" = the best mean
    validation accuracy leaving one group out in turn (`model.cv_epochs`);
    "last" = early stopping on the last group's loss; "none" = net.max_epochs."""
    if validation == "none":
        return Epochs(net.max_epochs, None, "none (fixed epochs)")
    mean, std = normaliser(ts.u)
    z, y, k = normalise(ts.u, mean, std), ts.fit_y, len(ts.class_names)
    if validation == "folds":
        n, curve = model.cv_epochs(z, y, ts.groups, k, "accuracy", progress=net.progress,
                                   max_epochs=net.max_epochs, **net.train_kw())
        ep = Epochs(n, dict((e, a) for e, _, a in curve)[n], "cross-validated, leave one %s out "
                    "(%d folds)" % (ts.group_kind, ts.n_folds))
    elif validation == "last":
        va = ts.groups == ts.groups.max()
        r = model.train(z[~va], y[~va], k, z[va], y[va], max_epochs=net.max_epochs,
                        patience=net.patience, progress=net.progress, **net.train_kw())
        ep = Epochs(r.epochs, r.val_accuracy, "last %s held out (%d windows)"
                    % (ts.group_kind, int(va.sum())))
    else:
        raise ValueError("validation must be folds, last or none, got %r" % (validation,))
    if ep.val_accuracy is not None:
        log("early stopping (%s): %d epochs, validation accuracy %.2f%%"
            % (ep.description, ep.n, 100 * ep.val_accuracy))
    return ep


def meta(ts, gain, quality):
    """The weights module's description of the training set (`export.quantize`'s meta)."""
    ref = ts.ref
    return {"channels": list(ts.chs), "electrodes": list(ts.chs), "n_channels": len(ts.chs),
            "fs": int(round(ref.fs)), "window": ts.window, "hop": ts.hop, "adc_min": ref.adc_min,
            "adc_max": ref.adc_max, "feature_set": ts.feature_set, "feature_params": ts.params,
            "transform": ts.transform, "class_names": ts.class_names, "gain": gain,
            "quality": quality}


class Built(NamedTuple):
    """One trained model: float layers, normalisation, the LDA beside it, quantised."""
    layers: tuple           # float W1 [H, F], b1 [H], W2 [K, H], b2 [K]
    mean: np.ndarray        # of u [F]
    std: np.ndarray         # of u [F]
    lda: lda.LDA            # fitted on the same z
    qm: export.QuantModel


KINDS = ("net", "lda")      # the paper's network; LDA discriminants through the same kernel


def build(ts, meta_, epochs, net, sel, kind="net"):
    """`Built` trained on the windows `sel` (bool [W]) of `ts` for `epochs`
    epochs; kind "net" = the paper's network, "lda" = the LDA's discriminants
    through the same integer kernel (`lda.as_network`)."""
    if kind not in KINDS:
        raise ValueError("kind must be one of %s, got %r" % (", ".join(KINDS), kind))
    u, y, k = ts.u[sel], ts.fit_y[sel], len(ts.class_names)
    if len(u) == 0:
        raise ValueError("no training windows selected")
    mu, sd = normaliser(u)
    z = normalise(u, mu, sd)
    m = dict(meta_, u_max=u.max(axis=0))
    if kind == "lda":
        base = lda.LDA().fit(z, y, k)
        layers = lda.as_network(base, z)
        return Built(layers, mu, sd, base, export.quantize(*layers, mu, sd, m))
    za, ya = z, y
    if net.augment and ts.transform == "log2":     # the user's effort is never the same twice
        za = np.concatenate([z] + [normalise(np.maximum(0, u + features.gain_shift_q8(
            ts.feature_set, len(ts.chs), g)), mu, sd) for g in net.augment])
        ya = np.tile(y, 1 + len(net.augment))
    layers = model.train(za, ya, k, max_epochs=epochs, progress=net.progress, **net.train_kw()).net.arrays()
    return Built(layers, mu, sd, lda.LDA().fit(z, y, k), export.quantize(*layers, mu, sd, m))
