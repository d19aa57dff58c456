"""Linear discriminant analysis in numpy: the baseline the network must beat.

Shared covariance estimated from the training features, shrunk towards a
scaled identity: S = (1 - a) * S_w + a * trace(S_w) / F * I (a = `shrinkage`);
empirical class priors. Deterministic (float64, no randomness).
"""

import numpy as np

SHRINKAGE = 0.01    # default shrinkage a of the pooled covariance


class LDA:
    """Fit with `fit(x, y, n_classes)`; `predict(x)` -> class indices."""

    def __init__(self, shrinkage=SHRINKAGE):
        if not 0.0 <= shrinkage <= 1.0:
            raise ValueError("shrinkage must be in [0, 1], got %r" % shrinkage)
        self.shrinkage = shrinkage
        self.coef = None
        self.intercept = None

    def fit(self, x, y, n_classes):
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.int64)
        n, f = x.shape
        if n != len(y) or n == 0:
            raise ValueError("LDA.fit: %d feature rows for %d labels" % (n, len(y)))
        means = np.zeros((n_classes, f))
        counts = np.bincount(y, minlength=n_classes).astype(np.float64)
        sw = np.zeros((f, f))
        for k in range(n_classes):
            if counts[k]:
                xk = x[y == k]
                means[k] = xk.mean(axis=0)
                d = xk - means[k]
                sw += d.T @ d
        present = counts > 0
        dof = max(n - int(present.sum()), 1)
        sw /= dof
        tr = np.trace(sw) / f if f else 0.0
        s = (1.0 - self.shrinkage) * sw + self.shrinkage * tr * np.eye(f)
        s += 1e-12 * max(tr, 1.0) * np.eye(f)
        inv = np.linalg.pinv(s, hermitian=True)
        self.coef = means @ inv                                   # [K, F]
        prior = np.where(present, counts / n, 1.0)
        self.intercept = -0.5 * np.einsum("kf,kf->k", self.coef, means) + np.log(prior)
        self.intercept[~present] = -np.inf                        # never predict unseen classes
        return self

    def decision(self, x):
        return np.asarray(x, dtype=np.float64) @ self.coef.T + self.intercept

    def predict(self, x):
        return np.argmax(self.decision(x), axis=1)


LDA_SPAN = 2.0      # 99th percentile of |centred discriminant| maps to this tanh input
LDA_OUT = 4.0       # output scale: logits = LDA_OUT * hidden (softmax confidence)


def as_network(lda, z, span=LDA_SPAN, out_scale=LDA_OUT):
    """Float layers (W1 [K, F], b1 [K], W2 [K, K], b2 [K]) that run the fitted
    `lda` through the device's F-K-K tanh network: hidden k = tanh(eps * (l_k -
    mean_j l_j)) with l the discriminants, output k = out_scale * hidden k.
    tanh is monotonic, so the argmax is the LDA's (up to Q12 rounding of two
    nearly saturated units); eps maps the 99th percentile of |l_k - mean| over
    the training inputs `z` to `span`. A class never seen in training keeps a
    discriminant far below every other."""
    coef = np.asarray(lda.coef, dtype=np.float64)
    b = np.asarray(lda.intercept, dtype=np.float64).copy()
    fin = np.isfinite(b)
    l_fin = np.asarray(z, dtype=np.float64) @ coef[fin].T + b[fin]
    if not fin.all():
        coef = coef.copy()
        coef[~fin] = 0.0
        b[~fin] = l_fin.min() - 10.0 * (l_fin.std() + 1.0)
    w = coef - coef.mean(axis=0)
    b = b - b.mean()
    l = np.asarray(z, dtype=np.float64) @ w.T + b
    eps = span / max(float(np.percentile(np.abs(l), 99)), 1e-9)
    k = w.shape[0]
    return eps * w, eps * b, out_scale * np.eye(k), np.zeros(k)
