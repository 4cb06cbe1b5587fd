"""asv benchmarks: the sparse (inducing-point) GP mode of MotionTransferRegressor.

The paper's block layout of ``bench_regression.make_features`` (rigid 6 -> 6 and 5 parts x
20 -> 20 coefficients) at 2000 to 30,000 pairs, 300 inducing points per block. One round,
one repeat. ``asv_bench/compare_gpy_sparse.py`` runs the exact GP and GPy's sparse GP on
the same features in the same run.
"""

from sklearn.gaussian_process.kernels import ConstantKernel

from sklmotion.kernels import ArcSine
from sklmotion.regression import MotionTransferRegressor
from sklmotion.sparse_gp import sparse_log_marginal_likelihood

from .bench_regression import make_features


class TimeSparseMotionTransferRegressor:
    params = [2000, 5000, 10000, 30000]
    param_names = ["n_pairs"]
    number = 1
    repeat = 1
    rounds = 1
    warmup_time = 0
    timeout = 1800

    def setup(self, n_pairs):
        self.X, self.Y, self.blocks = make_features(n_pairs)
        self.X_new = make_features(200, seed=1)[0]
        self.fixed = MotionTransferRegressor(source_blocks=self.blocks, target_blocks=self.blocks,
                                             method="sparse", optimizer=None,
                                             random_state=0).fit(self.X, self.Y)
        sl = self.fixed.source_slices_[1]
        self.Xb = (self.X[:, sl] - self.fixed.x_mean_[1]) / self.fixed.x_scale_[1]
        self.Yb = (self.Y[:, sl] - self.fixed.y_mean_[1]) / self.fixed.y_scale_[1]
        self.Z = self.Xb[:: max(1, n_pairs // 300)][:300]

    def _model(self):
        return MotionTransferRegressor(source_blocks=self.blocks, target_blocks=self.blocks,
                                       method="sparse", n_inducing=300, random_state=0)

    def time_fit(self, n_pairs):
        self._model().fit(self.X, self.Y)

    def peakmem_fit(self, n_pairs):
        self._model().fit(self.X, self.Y)

    def time_predict_200_with_std(self, n_pairs):
        self.fixed.predict(self.X_new, return_std=True)

    def time_one_bound_and_gradient(self, n_pairs):
        sparse_log_marginal_likelihood(ConstantKernel(1.0) * ArcSine(1.0), self.Xb, self.Yb,
                                       self.Z, 0.1, jitter=1e-6, eval_gradient=True)
