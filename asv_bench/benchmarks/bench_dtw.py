"""asv benchmarks: constrained DTW (``sklmotion.densify.constrained_dtw``) on precomputed costs.

Sizes 300 x 600 (a 25 fps source against a 50 fps target), 2000 x 2000 and 5000 x 5000,
random costs. Variants: plain DTW (no anchors, no run limit), the paper's run limit of 3,
and the run limit with 5 evenly spaced interior anchors (keyposes) that narrow the band.
``asv_bench/compare_tslearn_dtw.py`` times tslearn on the same matrices in the same run.
"""

import numpy as np

from sklmotion.densify import constrained_dtw

SIZES = [(300, 600), (2000, 2000), (5000, 5000)]


def make_cost(f_s: int, f_t: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).random((f_s, f_t))


def interior_anchors(f_s: int, f_t: int, n: int = 5) -> np.ndarray:
    return np.c_[np.linspace(0, f_s - 1, n + 2)[1:-1],
                 np.linspace(0, f_t - 1, n + 2)[1:-1]].round().astype(int)


class ConstrainedDTW:
    params = ([f"{a}x{b}" for a, b in SIZES], ["plain", "run3", "run3_anchors"])
    param_names = ["size", "variant"]
    number = 1
    repeat = 3
    timeout = 300

    def setup(self, size, variant):
        f_s, f_t = (int(v) for v in size.split("x"))
        self.cost = make_cost(f_s, f_t)
        self.kwargs = {
            "plain": {"max_run": None},
            "run3": {"max_run": 3},
            "run3_anchors": {"max_run": 3, "anchors": interior_anchors(f_s, f_t)},
        }[variant]

    def time_constrained_dtw(self, size, variant):
        constrained_dtw(self.cost, **self.kwargs)

    def peakmem_constrained_dtw(self, size, variant):
        constrained_dtw(self.cost, **self.kwargs)
