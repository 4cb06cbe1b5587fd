"""What ``MotionTransfer(max_pairs=...)`` costs in accuracy on the synthetic transfer set.

Fits the default MotionTransfer on ``make_transfer_dataset(random_state=0)`` (five
training pairs, about 350 dense pairs) with every pair and with the training pairs
subsampled by time, then transfers each novel test motion and prints its shape RMSE
(vertex RMSE after per-frame rigid alignment, metres) against the ground-truth target
frames, with the fit time.

Run: ``OMP_NUM_THREADS=1 python asv_bench/compare_max_pairs.py 200 100 50``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sklmotion.datasets import make_transfer_dataset
from sklmotion.metrics import shape_rmse
from sklmotion.transfer import MotionTransfer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("max_pairs", type=int, nargs="*", default=[200, 100, 50])
    args = parser.parse_args()
    data = make_transfer_dataset(random_state=0)
    kinds = [p.kind for p in data.test]
    print(f"{'max_pairs':>9} {'rows':>5} {'fit s':>6} " + " ".join(f"{k:>9}" for k in kinds)
          + f" {'mean':>9}  (shape RMSE, mm)")
    for max_pairs in [None, *args.max_pairs]:
        start = time.perf_counter()
        model = MotionTransfer(max_pairs=max_pairs, random_state=0).fit(
            [p.source for p in data.train], [p.target for p in data.train],
            [p.keyposes for p in data.train],
            source_segmentation=data.source.segmentation,
            target_segmentation=data.target.segmentation)
        fit_time = time.perf_counter() - start
        errors = [1000 * shape_rmse(p.target.vertices[p.correspondence],
                                    model.transfer(p.source).vertices) for p in data.test]
        print(f"{max_pairs or 'all':>9} {len(model.training_rows_):>5} {fit_time:>6.1f} "
              + " ".join(f"{e:>9.2f}" for e in errors) + f" {np.mean(errors):>9.2f}",
              flush=True)


if __name__ == "__main__":
    main()
