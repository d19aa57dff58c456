"""Regenerate the shipped default weights from simulated recordings:

    python -m trainer.defaults            # writes device/weights.py and device/weights_fd.py

Equivalent to
    python -m hal_sim.recordings --out build/simrec --subject-seed 1 --train-sessions 4 --test-sessions 1 --reps 4
    trainer fit build/simrec/train --test build/simrec/test --out device/weights.py
    trainer fit build/simrec/train --test build/simrec/test --features fd8 --out device/weights_fd.py
Deterministic: the same tree writes the same bytes.
"""

import argparse
import sys
from pathlib import Path

from hal_sim import recordings
from trainer import fit

ROOT = Path(__file__).resolve().parent.parent
TARGETS = (("td3", "weights.py"), ("fd8", "weights_fd.py"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--recordings", default=str(ROOT / "build" / "simrec"), help="where the simulated recordings go")
    ap.add_argument("--out-dir", default=str(ROOT / "device"), help="where the weights modules go")
    a = ap.parse_args(argv)
    rec = Path(a.recordings)
    recordings.main(["--out", str(rec), "--subject-seed", "1", "--train-sessions", "4",
                     "--test-sessions", "1", "--reps", "4"])
    for feature_set, name in TARGETS:
        # the paper's network (9-10-5 / 24-10-5), with the calibrated control
        r = fit.run_fit([str(rec / "train")], [str(rec / "test")], out=str(Path(a.out_dir) / name),
                        feature_set=feature_set, model_kind="net")
        print("%s: %s, test accuracy device %.2f%% (float %.2f%%, LDA %.2f%%), checksum %s"
              % (name, feature_set, 100 * r["test_accuracy_device"], 100 * r["test_accuracy_float"],
                 100 * r["test_accuracy_lda"], r["checksum"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
