"""asv benchmarks: MotionTransferRegressor fit / predict / one likelihood evaluation.

Sizes: the paper's 350 dense pairs, then 2000 and 5000, at the paper's layout (rigid 6 -> 6
and 5 parts x 20 -> 20 coefficients). One round, one repeat: the 5000-pair fit takes
minutes. ``asv_bench/compare_gpy.py`` runs GPy on the same features in the same run.
"""

import numpy as np
from sklearn.gaussian_process.kernels import ConstantKernel

from sklmotion.kernels import ArcSine
from sklmotion.regression import MotionTransferRegressor, block_log_marginal_likelihood

PARTS = ["torso", "left_arm", "right_arm", "left_leg", "right_leg"]


def make_features(n: int, n_coefs: int = 20, seed: int = 0):
    """Source and target features (n, 6 + 5 * n_coefs) and their block dict.

    Random smooth nonlinear maps of a low-dimensional latent pose (a gait phase plus
    3 free dimensions), so inputs lie near a manifold as real motion does; PCA-like
    decaying coefficient scales; 1% noise.
    """
    rng = np.random.RandomState(seed)
    phase = rng.uniform(0, 2 * np.pi, size=(n, 1))
    latent = np.hstack([np.sin(phase), np.cos(phase), np.sin(2 * phase),
                        rng.normal(size=(n, 3)) * 0.5])

    def smooth(d_out, scale):
        W1 = rng.normal(size=(latent.shape[1], 16))
        W2 = rng.normal(size=(16, d_out)) * scale
        return np.tanh(latent @ W1) @ W2 + 0.01 * rng.normal(size=(n, d_out))

    decay = 0.8 ** np.arange(n_coefs)
    sources, targets = [smooth(6, 0.3)], [smooth(6, 0.3)]
    for _ in PARTS:
        sources.append(smooth(n_coefs, decay))
        targets.append(smooth(n_coefs, decay))
    sizes = [6] + [n_coefs] * len(PARTS)
    stops = np.cumsum(sizes)
    blocks = {name: slice(int(stop - size), int(stop))
              for name, size, stop in zip(["rigid", *PARTS], sizes, stops, strict=True)}
    return np.hstack(sources), np.hstack(targets), blocks


class TimeMotionTransferRegressor:
    params = [350, 2000, 5000]
    param_names = ["n_pairs"]
    number = 1
    repeat = 1
    rounds = 1
    warmup_time = 0
    timeout = 3600

    def setup(self, n_pairs):
        self.X, self.Y, self.blocks = make_features(n_pairs)
        self.X_new = make_features(200, seed=1)[0]
        # predict cost does not depend on the hyperparameter values: skip the optimisation
        self.fixed = MotionTransferRegressor(source_blocks=self.blocks,
                                             target_blocks=self.blocks, optimizer=None,
                                             method="exact").fit(self.X, self.Y)
        self.Xb = self.fixed._input_block(self.X, 1)
        self.Yb = (self.Y[:, self.fixed.target_slices_[1]] - self.fixed.y_mean_[1]) \
            / self.fixed.y_scale_[1]

    def time_fit(self, n_pairs):
        MotionTransferRegressor(source_blocks=self.blocks, target_blocks=self.blocks,
                                method="exact").fit(self.X, self.Y)

    def time_predict_200(self, n_pairs):
        self.fixed.predict(self.X_new)

    def time_predict_200_with_std(self, n_pairs):
        self.fixed.predict(self.X_new, return_std=True)

    def time_one_likelihood_and_gradient(self, n_pairs):
        block_log_marginal_likelihood(ConstantKernel(1.0) * ArcSine(1.0), self.Xb, self.Yb, 0.1)

    def peakmem_fit(self, n_pairs):
        MotionTransferRegressor(source_blocks=self.blocks, target_blocks=self.blocks,
                                optimizer=None, method="exact").fit(self.X, self.Y)
