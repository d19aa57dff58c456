"""`--channels`: which electrodes feed the model.

Forms: `all` (every channel), a list of indices or names (`0,3,7`,
`ch01,ch04`), or `auto:K`: greedy forward selection of K channels on the
training recordings. Each step adds the channel that most raises the
cross-validated accuracy of an LDA (`trainer.lda`, the fast scorer): train on
all validation groups but one, score the held-out group, average over groups
(the same by-repetition groups the network's early stopping uses; test data
is never looked at). Ties go to the lower channel index.
"""

import numpy as np

from trainer.lda import LDA


class ChannelSpec:
    """Parsed `--channels`: `auto` K (int) or `fixed` list of indices."""

    def __init__(self, fixed=None, auto=None):
        self.fixed = fixed
        self.auto = auto

    def __repr__(self):
        return "auto:%d" % self.auto if self.auto else ",".join(map(str, self.fixed))


def parse(spec, channel_names):
    """Parse `spec` against a recording's `channel_names` -> ChannelSpec.
    Raises ValueError naming the bad entry."""
    n = len(channel_names)
    spec = (spec or "all").strip()
    if spec == "all":
        return ChannelSpec(fixed=list(range(n)))
    if spec.startswith("auto:"):
        try:
            k = int(spec[5:])
        except ValueError:
            raise ValueError("--channels %r: auto:K needs an integer K" % spec) from None
        if not 1 <= k <= n:
            raise ValueError("--channels %r: K must be 1..%d (the recordings have %d channels)"
                             % (spec, n, n))
        return ChannelSpec(auto=k)
    out = []
    for item in spec.split(","):
        item = item.strip()
        if item in channel_names:
            idx = list(channel_names).index(item)
        else:
            try:
                idx = int(item)
            except ValueError:
                raise ValueError("--channels %r: %r is neither an index nor a channel name (%s)"
                                 % (spec, item, ", ".join(channel_names))) from None
            if not 0 <= idx < n:
                raise ValueError("--channels %r: index %d outside 0..%d" % (spec, idx, n - 1))
        if idx in out:
            raise ValueError("--channels %r: channel %r given twice" % (spec, item))
        out.append(idx)
    return ChannelSpec(fixed=out)


def columns(chs, per_channel):
    """Feature columns of channels `chs` in a channel-major feature matrix."""
    return [c * per_channel + j for c in chs for j in range(per_channel)]


def lda_score(u, y, groups, n_classes):
    """Leave-one-group-out accuracy of an LDA on features `u` (normalised on
    each fold's training part), averaged over the groups."""
    x = np.asarray(u, dtype=np.float64)
    accs = []
    for g in np.unique(groups):
        train, val = groups != g, groups == g
        mu = x[train].mean(axis=0)
        sd = x[train].std(axis=0)
        sd[sd == 0] = 1.0
        pred = LDA().fit((x[train] - mu) / sd, y[train], n_classes).predict((x[val] - mu) / sd)
        accs.append(np.mean(pred == y[val]))
    return float(np.mean(accs))


def greedy(u_all, per_channel, y, groups, k, n_classes):
    """Greedy forward selection of `k` channels from the channel-major transformed
    features `u_all` [W, N*per_channel]. Returns (sorted channels, steps) where
    steps lists (channel added, cross-validated accuracy) in pick order."""
    n = u_all.shape[1] // per_channel
    chosen, steps = [], []
    for _ in range(k):
        best_c, best_acc = None, -1.0
        for c in range(n):
            if c in chosen:
                continue
            acc = lda_score(u_all[:, columns(chosen + [c], per_channel)], y, groups, n_classes)
            if acc > best_acc:
                best_c, best_acc = c, acc
        chosen.append(best_c)
        steps.append((best_c, best_acc))
    return sorted(chosen), steps
