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
