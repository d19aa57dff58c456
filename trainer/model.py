"""The paper's shallow network in torch: F inputs, tanh hidden layer, softmax out.

Inputs are the normalised features z (see `trainer.fit`); outputs are logits
(softmax is in the cross-entropy loss, and argmax needs none). Training
minimises cross-entropy + L2 weight decay on the weights (not the biases)
with full-batch L-BFGS (default) or mini-batch Adam, with early stopping on a
validation split (by repetition, chosen by the caller). It is deterministic:
fixed seed, deterministic algorithms, one thread, float64.

Defaults were chosen by leave-one-repetition-out cross-validation on the 3DC
TRAIN files only (cycles 1-4 of 12 subjects, channels 0,3,7; test files never
used): L-BFGS with weight decay 3e-4 for 400 epochs 91.8%, mini-batch Adam
(lr 0.01) 90.5%, LDA 91.2%, a 64-unit hidden layer no better (90.8%).
"""

import contextlib
import sys

import numpy as np
import torch

HIDDEN = 10             # hidden units (the paper's 9-10-5)
OPTIMIZER = "lbfgs"     # "lbfgs" (full batch; an epoch is one iteration) or "adam" (mini-batch)
LR = None               # None: 1.0 for L-BFGS, 0.01 for Adam
WEIGHT_DECAY = 3e-4     # L2 penalty: loss += WEIGHT_DECAY * (|W1|^2 + |W2|^2) (biases free)
BATCH = 64              # windows per Adam mini-batch
MAX_EPOCHS = 400        # epochs at most (rounded down to a multiple of CHECK_EVERY)
PATIENCE = 100          # stop after this many epochs without a better validation loss
CHECK_EVERY = 5         # epochs between validation checks; epoch counts are multiples of it

class MLP(torch.nn.Module):
    """z [N, F] -> logits [N, K] through tanh(W1 z + b1)."""

    def __init__(self, n_in, n_hidden, n_out):
        super().__init__()
        self.fc1 = torch.nn.Linear(n_in, n_hidden, dtype=torch.float64)
        self.fc2 = torch.nn.Linear(n_hidden, n_out, dtype=torch.float64)

    def forward(self, z):
        return self.fc2(torch.tanh(self.fc1(z)))

    def arrays(self):
        """(W1 [H, F], b1 [H], W2 [K, H], b2 [K]) as float64 numpy copies."""
        return tuple(p.detach().numpy().copy() for p in
                     (self.fc1.weight, self.fc1.bias, self.fc2.weight, self.fc2.bias))


class TrainResult:
    """`net`, `epochs` (epoch of the kept weights), `epochs_run`, `val_loss` /
    `val_accuracy` of the kept weights (None without validation), `history`
    [(epoch, val_loss, val_accuracy)] at every check."""

    def __init__(self, net, epochs, epochs_run, val_loss, val_accuracy, history):
        self.net = net
        self.epochs = epochs
        self.epochs_run = epochs_run
        self.val_loss = val_loss
        self.val_accuracy = val_accuracy
        self.history = history


def forward_numpy(weights, z):
    """Float logits of `z` [N, F] for weights (W1, b1, W2, b2) in numpy (float64)."""
    w1, b1, w2, b2 = weights
    return np.tanh(np.asarray(z, dtype=np.float64) @ w1.T + b1) @ w2.T + b2


def train(z_tr, y_tr, n_classes, z_val=None, y_val=None, hidden=HIDDEN, seed=0,
          optimizer=OPTIMIZER, lr=LR, weight_decay=WEIGHT_DECAY, batch=BATCH,
          max_epochs=MAX_EPOCHS, patience=PATIENCE, progress=False):
    """Fit an MLP on (z_tr, y_tr). With validation data and a `patience`, keep
    the weights of the check with the lowest validation loss and stop `patience`
    epochs after it; otherwise run `max_epochs` epochs and keep the last weights
    (validation figures, if given, are still recorded in `history`)."""
    if optimizer not in ("lbfgs", "adam"):
        raise ValueError("optimizer must be 'lbfgs' or 'adam', got %r" % optimizer)
    if max_epochs < CHECK_EVERY:
        raise ValueError("max_epochs must be >= %d, got %r" % (CHECK_EVERY, max_epochs))
    if lr is None:
        lr = 1.0 if optimizer == "lbfgs" else 0.01
    with deterministic():
        return _train(z_tr, y_tr, n_classes, z_val, y_val, hidden, seed, optimizer, lr,
                      weight_decay, batch, max_epochs, patience, progress)


@contextlib.contextmanager
def deterministic():
    """torch on one thread with deterministic algorithms inside the block; the
    caller's settings restored after it."""
    threads = torch.get_num_threads()
    det = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(det)


def _train(z_tr, y_tr, n_classes, z_val, y_val, hidden, seed, optimizer, lr, weight_decay,
           batch, max_epochs, patience, progress):
    if len(z_tr) == 0:
        raise ValueError("no training windows")
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    x = torch.as_tensor(np.asarray(z_tr, dtype=np.float64))
    y = torch.as_tensor(np.asarray(y_tr, dtype=np.int64))
    net = MLP(x.shape[1], hidden, n_classes)
    ce = torch.nn.CrossEntropyLoss()

    def objective(xb, yb):
        return ce(net(xb), yb) + weight_decay * ((net.fc1.weight ** 2).sum()
                                                 + (net.fc2.weight ** 2).sum())

    if optimizer == "lbfgs":
        # one step() = CHECK_EVERY iterations (torch's L-BFGS stalls if stepped one
        # iteration at a time: its evaluation budget per call would be 1)
        opt = torch.optim.LBFGS(net.parameters(), lr=lr, max_iter=CHECK_EVERY,
                                max_eval=25 * CHECK_EVERY, history_size=20,
                                line_search_fn="strong_wolfe", tolerance_grad=1e-10,
                                tolerance_change=1e-14)

        def closure():
            opt.zero_grad()
            loss = objective(x, y)
            loss.backward()
            return loss

        def chunk():
            opt.step(closure)
    else:
        opt = torch.optim.Adam(net.parameters(), lr=lr)

        def chunk():
            for _ in range(CHECK_EVERY):
                perm = torch.randperm(len(x), generator=gen)
                for i in range(0, len(x), batch):
                    idx = perm[i:i + batch]
                    opt.zero_grad()
                    objective(x[idx], y[idx]).backward()
                    opt.step()

    has_val = z_val is not None and len(z_val) > 0
    if has_val:
        xv = torch.as_tensor(np.asarray(z_val, dtype=np.float64))
        yv = torch.as_tensor(np.asarray(y_val, dtype=np.int64))
    best = (np.inf, None, 0, None)      # loss, state, epoch, accuracy
    history = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=max_epochs, desc="fit", unit="epoch", file=sys.stderr, leave=False)
    epoch = 0
    try:
        for epoch in range(CHECK_EVERY, max_epochs + 1, CHECK_EVERY):
            net.train()
            chunk()
            if bar is not None:
                bar.update(CHECK_EVERY)
            if has_val:
                with torch.no_grad():
                    out = net(xv)
                    vl = float(ce(out, yv))
                    va = float((out.argmax(dim=1) == yv).double().mean())
                history.append((epoch, vl, va))
                if patience is not None and vl < best[0]:
                    best = (vl, {k: v.clone() for k, v in net.state_dict().items()}, epoch, va)
                if bar is not None:
                    bar.set_postfix(val_acc="%.3f" % va, refresh=False)
                if patience is not None and epoch - best[2] >= patience:
                    break
    finally:
        if bar is not None:
            bar.close()
    if has_val and patience is not None:
        net.load_state_dict(best[1])
        return TrainResult(net, best[2], epoch, best[0], best[3], history)
    last = history[-1] if history else (epoch, None, None)
    return TrainResult(net, epoch, epoch, last[1], last[2], history)


def cv_epochs(z, y, groups, n_classes, criterion="loss", progress=False, **kw):
    """Cross-validated early stopping: for each group g (e.g. a repetition) train
    on the other groups for `max_epochs`, scoring group g at every check; return
    (epoch with the best mean validation `criterion` ("loss" or "accuracy"),
    [(epoch, mean val loss, mean val accuracy)])."""
    if criterion not in ("loss", "accuracy"):
        raise ValueError("criterion must be 'loss' or 'accuracy', got %r" % criterion)
    keys = np.unique(groups)
    if len(keys) < 2:
        raise ValueError("cross-validation needs at least two groups, got %d" % len(keys))
    curves = []
    for g in keys:
        tr, va = groups != g, groups == g
        r = train(z[tr], y[tr], n_classes, z[va], y[va], patience=None, progress=progress, **kw)
        curves.append(r.history)
    mean = [(c[0][0], float(np.mean([h[1] for h in c])), float(np.mean([h[2] for h in c])))
            for c in zip(*curves)]
    if criterion == "loss":
        best = min(mean, key=lambda h: (h[1], h[0]))
    else:
        best = max(mean, key=lambda h: (h[2], -h[0]))
    return best[0], mean
