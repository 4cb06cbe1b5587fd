"""Time ``constrained_dtw`` against tslearn's DTW on the same precomputed costs, same run.

Run with one BLAS/OpenMP thread (the machine is shared):

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python asv_bench/compare_tslearn_dtw.py

For each size prints the best time (process CPU time by default, ``--clock wall`` for
elapsed time; of at least ``--repeat`` calls and ``--min-time`` seconds) of
``tslearn.metrics.dtw_path_from_metric(cost, metric="precomputed")`` (numba, unconstrained;
compiled once before timing) and of ``constrained_dtw`` plain (no limit, no anchors), with
the paper's run limit of 3, and with the run limit plus 5 interior anchors, each as a ratio
to tslearn. It also checks that the plain path cost equals tslearn's.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "benchmarks"))

from bench_dtw import SIZES, interior_anchors, make_cost  # noqa: E402

from sklmotion.densify import constrained_dtw  # noqa: E402

CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}


def best_time(repeat: int, min_time: float, clock, func, *args, **kwargs) -> float:
    """Best of at least ``repeat`` calls, repeated until ``min_time`` seconds were spent."""
    times = []
    while len(times) < repeat or sum(times) < min_time:
        t0 = clock()
        func(*args, **kwargs)
        times.append(clock() - t0)
    return min(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="minimum calls per timing")
    parser.add_argument("--min-time", type=float, default=1.0,
                        help="keep calling until this many seconds were spent (best-of)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu",
                        help="cpu: process CPU time (both sides are single-threaded; robust "
                             "on a shared machine), wall: elapsed time")
    args = parser.parse_args(argv)
    from tslearn.metrics import dtw_path_from_metric

    dtw_path_from_metric(make_cost(4, 5), metric="precomputed")  # numba compilation
    print(f"best {args.clock} time per call")
    print(f"{'size':>11} | {'tslearn':>9} | {'plain':>9} {'ratio':>6} | {'run3':>9} "
          f"{'ratio':>6} | {'run3+5 anchors':>14} {'ratio':>6}")
    for f_s, f_t in SIZES:
        cost = make_cost(f_s, f_t)
        anchors = interior_anchors(f_s, f_t)
        timing = (args.repeat, args.min_time, CLOCKS[args.clock])
        t_ref = best_time(*timing, dtw_path_from_metric, cost, metric="precomputed")
        t_plain = best_time(*timing, constrained_dtw, cost, max_run=None)
        t_run = best_time(*timing, constrained_dtw, cost, max_run=3)
        t_anchor = best_time(*timing, constrained_dtw, cost, anchors=anchors, max_run=3)
        _, ref_cost = dtw_path_from_metric(cost, metric="precomputed")
        _, plain_cost = constrained_dtw(cost, max_run=None)
        if not np.isclose(plain_cost, ref_cost, rtol=1e-9):
            print(f"MISMATCH at {f_s}x{f_t}: plain cost {plain_cost} vs tslearn {ref_cost}")
            return 1
        print(f"{f_s:>5}x{f_t:<5} | {t_ref * 1e3:7.1f}ms | {t_plain * 1e3:7.1f}ms "
              f"{t_plain / t_ref:6.2f} | {t_run * 1e3:7.1f}ms {t_run / t_ref:6.2f} | "
              f"{t_anchor * 1e3:12.1f}ms {t_anchor / t_ref:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
