"""Classification figures: accuracy, balanced accuracy, per-class recall,
confusion matrix as text and as a PNG (matplotlib, Agg backend)."""

import numpy as np


def confusion(y_true, y_pred, n_classes):
    """Counts [n_classes, n_classes]: row = true class, column = predicted class."""
    y_true = np.asarray(y_true, dtype=np.int64)
    y_pred = np.asarray(y_pred, dtype=np.int64)
    if y_true.shape != y_pred.shape:
        raise ValueError("y_true %s and y_pred %s differ in shape" % (y_true.shape, y_pred.shape))
    for name, y in (("y_true", y_true), ("y_pred", y_pred)):
        if y.size and (y.min() < 0 or y.max() >= n_classes):
            raise ValueError("%s holds class %d outside 0..%d" % (name, y.min() if y.min() < 0 else y.max(),
                                                               n_classes - 1))
    cm = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(cm, (y_true, y_pred), 1)
    return cm


def scores(y_true, y_pred, class_names):
    """Dict: n, accuracy, balanced_accuracy (mean recall over classes present in
    y_true), recall {class: value or None when absent}, confusion (list of rows)."""
    k = len(class_names)
    cm = confusion(y_true, y_pred, k)
    n = int(cm.sum())
    support = cm.sum(axis=1)
    recall = {}
    present = []
    for i, name in enumerate(class_names):
        if support[i]:
            r = float(cm[i, i] / support[i])
            present.append(r)
            recall[name] = r
        else:
            recall[name] = None
    return {
        "n": n,
        "accuracy": float(np.trace(cm) / n) if n else None,
        "balanced_accuracy": float(np.mean(present)) if present else None,
        "recall": recall,
        "confusion": cm.tolist(),
    }


def confusion_text(cm, class_names):
    """Confusion matrix as an aligned text table with per-class recall."""
    cm = np.asarray(cm)
    w = max(6, max(len(c) for c in class_names), len(str(int(cm.max()) if cm.size else 0)))
    lines = ["%-*s  %s  %s" % (w, "true\\pred", " ".join("%*s" % (w, c) for c in class_names), "recall")]
    for i, name in enumerate(class_names):
        tot = cm[i].sum()
        rec = "%6.1f%%" % (100.0 * cm[i, i] / tot) if tot else "     -"
        lines.append("%-*s  %s  %s" % (w, name, " ".join("%*d" % (w, v) for v in cm[i]), rec))
    return "\n".join(lines)


def plot_confusion(cm, class_names, path, title=""):
    """Write the confusion matrix (row-normalised colours, counts printed) as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = np.asarray(cm, dtype=np.int64)
    tot = cm.sum(axis=1, keepdims=True)
    frac = np.divide(cm, tot, out=np.zeros(cm.shape, dtype=float), where=tot > 0)
    k = len(class_names)
    fig, ax = plt.subplots(figsize=(1.2 * k + 2.5, 1.0 * k + 2.0), dpi=100)
    ax.imshow(frac, cmap="Blues", vmin=0.0, vmax=1.0)
    ax.set_xticks(range(k), labels=class_names, rotation=45, ha="right")
    ax.set_yticks(range(k), labels=class_names)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    for i in range(k):
        for j in range(k):
            ax.text(j, i, "%d" % cm[i, j], ha="center", va="center",
                    color="white" if frac[i, j] > 0.5 else "black", fontsize=9)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, format="png", metadata={"Software": None})
    plt.close(fig)
    return path
