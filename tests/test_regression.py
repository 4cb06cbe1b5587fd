"""MotionTransferRegressor, AffineMappingRegressor and the block GP likelihood."""

import io
import warnings

import joblib
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, DotProduct, WhiteKernel
from sklearn.model_selection import cross_val_score
from sklearn.utils.estimator_checks import parametrize_with_checks

from sklmotion.kernels import ArcSine
from sklmotion.metrics import vertex_rmse, vertex_rmse_scorer
from sklmotion.regression import (
    AffineMappingRegressor,
    MotionTransferRegressor,
    block_log_marginal_likelihood,
    conjugate_gradient,
)

SOURCE_BLOCKS = {"rigid": slice(0, 6), "torso": slice(6, 11), "left_arm": slice(11, 15)}
TARGET_BLOCKS = {"rigid": slice(0, 6), "torso": slice(6, 10), "left_arm": slice(10, 13)}


def smooth_map(rng, X, n_out):
    """A random smooth nonlinear map of X with decaying output scales (PCA-like)."""
    W1 = rng.normal(size=(X.shape[1], 8)) / np.sqrt(X.shape[1])
    W2 = rng.normal(size=(8, n_out)) * (0.6 ** np.arange(n_out))
    return np.tanh(X @ W1 + 0.3) @ W2


def make_pairs(n=80, seed=0, noise=0.01):
    rng = np.random.RandomState(seed)
    X = rng.normal(size=(n, 15)) * (0.8 ** np.arange(15))
    parts = []
    for name, columns in SOURCE_BLOCKS.items():
        t = TARGET_BLOCKS[name]
        parts.append(smooth_map(rng, X[:, columns], t.stop - t.start))
    Y = np.hstack(parts) + noise * rng.normal(size=(n, 13))
    return X, Y


def blocked(**kwargs):
    return MotionTransferRegressor(source_blocks=SOURCE_BLOCKS, target_blocks=TARGET_BLOCKS,
                                   **kwargs)


def test_checks_run_at_all():
    # guards against the input-tag trap that silently runs zero estimator checks
    tags = MotionTransferRegressor().__sklearn_tags__()
    assert tags.input_tags.two_d_array and tags.target_tags.multi_output


@parametrize_with_checks([MotionTransferRegressor(), AffineMappingRegressor()])
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


# ----------------------------------------------------------------- likelihood vs sklearn
@pytest.mark.parametrize("kernel", [
    ConstantKernel(2.0) * ArcSine(0.7),
    ConstantKernel(1.0) * ArcSine([1.0, 2.0, 0.5, 0.3], 0.3, sigma0_bounds=(1e-3, 10)),
    ConstantKernel(0.5) * RBF(1.3) + WhiteKernel(0.05),
    DotProduct(1.0),
    ConstantKernel(2.0, "fixed") * ArcSine(0.7),
    ConstantKernel(2.0) * ArcSine(0.7, length_scale_bounds="fixed"),
    ArcSine(0.7) * ConstantKernel(2.0),
], ids=["arcsine", "arcsine-ard-bias", "rbf-white", "linear", "fixed-constant",
        "fixed-length-scale", "constant-right"])
def test_block_lml_and_gradient_equal_sklearn(kernel):
    rng = np.random.RandomState(0)
    X = rng.normal(size=(40, 4))
    Y = np.tanh(X @ rng.normal(size=(4, 5)))
    gpr = GaussianProcessRegressor(kernel, alpha=0.1, optimizer=None).fit(X, Y)
    lml_ref, grad_ref = gpr.log_marginal_likelihood(kernel.theta, eval_gradient=True)
    lml, grad = block_log_marginal_likelihood(kernel, X, Y, 0.1)
    assert lml == pytest.approx(lml_ref, rel=1e-12)
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-9, atol=1e-10)
    assert block_log_marginal_likelihood(kernel, X, Y, 0.1, eval_gradient=False) == \
        pytest.approx(lml_ref, rel=1e-12)


def test_noise_gradient_equals_finite_differences():
    rng = np.random.RandomState(1)
    X = rng.normal(size=(30, 3))
    Y = np.tanh(X @ rng.normal(size=(3, 4)))
    kernel = ConstantKernel(1.5) * ArcSine(0.8)
    lml, grad = block_log_marginal_likelihood(kernel, X, Y, 0.05, alpha_gradient=True)
    assert grad.shape == (3,)
    np.testing.assert_array_equal(grad[:2], block_log_marginal_likelihood(kernel, X, Y, 0.05)[1])
    h = 1e-6
    up = block_log_marginal_likelihood(kernel, X, Y, 0.05 * np.exp(h), eval_gradient=False)
    down = block_log_marginal_likelihood(kernel, X, Y, 0.05 * np.exp(-h), eval_gradient=False)
    assert grad[2] == pytest.approx((up - down) / (2 * h), rel=1e-6)
    # a kernel without hyperparameters: the gradient is the noise's alone
    fixed = ConstantKernel(1.5, "fixed") * ArcSine(0.8, length_scale_bounds="fixed")
    np.testing.assert_allclose(
        block_log_marginal_likelihood(fixed, X, Y, 0.05, alpha_gradient=True)[1], grad[2:])


def test_learned_noise_equals_sklearn_white_kernel_optimum():
    """alpha="learn" is sklearn's GPR with a WhiteKernel term, at the same optimum."""
    X, Y = make_pairs(60, noise=0.05)
    model = MotionTransferRegressor(noise_bounds=(1e-5, 10.0)).fit(X, Y)
    Xn = (X - X.mean(0)) / np.sqrt(np.mean((X - X.mean(0)) ** 2))
    Yn = (Y - Y.mean(0)) / np.sqrt(np.mean((Y - Y.mean(0)) ** 2))
    white = ConstantKernel(1.0, (1e-5, 1e5)) * ArcSine(1.0) + WhiteKernel(0.1, (1e-5, 10.0))
    gpr = GaussianProcessRegressor(white, alpha=1e-12, n_restarts_optimizer=2,
                                   random_state=0).fit(Xn, Yn)
    assert model.log_marginal_likelihood_[0] == pytest.approx(
        gpr.log_marginal_likelihood_value_, abs=1e-3)
    assert model.noise_variance_[0] == pytest.approx(gpr.kernel_.k2.noise_level, rel=1e-2)
    assert model.estimators_[0].alpha == model.noise_variance_[0]


def test_learned_noise_follows_the_data():
    """Clean pairs get a small noise variance, noisy pairs a large one."""
    clean = blocked().fit(*make_pairs(80, noise=0.0))
    noisy = blocked().fit(*make_pairs(80, noise=0.3))
    assert np.all(clean.noise_variance_ < 0.05)  # below the 0.1 it starts from
    assert np.all(noisy.noise_variance_ > 5 * clean.noise_variance_)
    fixed = blocked(alpha=0.1).fit(*make_pairs(80, noise=0.0))
    np.testing.assert_array_equal(fixed.noise_variance_, 0.1)
    assert np.all(clean.log_marginal_likelihood_ > fixed.log_marginal_likelihood_)
    with pytest.raises(ValueError, match="noise_bounds must be a pair"):
        blocked(noise_bounds=(0.0, 1.0)).fit(*make_pairs(20))


def test_estimators_are_sklearn_gps_that_predict_the_same():
    X, Y = make_pairs(60)
    model = blocked().fit(X, Y)
    X_new = make_pairs(7, seed=3)[0]
    mean, std = model.predict(X_new, return_std=True)
    assert len(model.estimators_) == 3
    for b, gp in enumerate(model.estimators_):
        assert isinstance(gp, GaussianProcessRegressor) and gp.optimizer is None
        assert gp.kernel_ is model.kernels_[b]
        Xb = (X_new[:, model.source_slices_[b]] - model.x_mean_[b]) / model.x_scale_[b]
        m_b, s_b = gp.predict(Xb, return_std=True)
        np.testing.assert_allclose(mean[:, model.target_slices_[b]],
                                   m_b * model.y_scale_[b] + model.y_mean_[b], rtol=1e-12)
        np.testing.assert_allclose(std[:, b], s_b[:, 0] * model.y_scale_[b], rtol=1e-12)
        # the lean likelihood and sklearn's agree at the fitted hyperparameters
        assert gp.log_marginal_likelihood(gp.kernel_.theta) == pytest.approx(
            model.log_marginal_likelihood_[b], rel=1e-10)
        assert gp.sample_y(Xb[:2], n_samples=3, random_state=0).shape[0] == 2
        assert gp.predict(Xb[:3], return_cov=True)[1].shape[:2] == (3, 3)
        # the GP holds the normalised training block once (no copy besides it)
        assert not gp.copy_X_train
        np.testing.assert_allclose(gp.y_train_ * model.y_scale_[b] + model.y_mean_[b],
                                   Y[:, model.target_slices_[b]], rtol=1e-12, atol=1e-12)


def test_whole_body_equals_sklearn_gpr_on_normalised_data():
    X, Y = make_pairs(60)
    model = MotionTransferRegressor(alpha=0.1).fit(X, Y)
    assert model.block_names_ == ["body"]
    # the documented normalisation: centre, divide by the root mean column variance
    Xn = (X - X.mean(0)) / np.sqrt(np.mean((X - X.mean(0)) ** 2))
    y_scale = np.sqrt(np.mean((Y - Y.mean(0)) ** 2))
    Yn = (Y - Y.mean(0)) / y_scale
    gpr = GaussianProcessRegressor(ConstantKernel(1.0, (1e-5, 1e5)) * ArcSine(1.0), alpha=0.1)
    gpr.fit(Xn, Yn)
    assert model.log_marginal_likelihood_[0] == pytest.approx(
        gpr.log_marginal_likelihood_value_, abs=1e-4)
    X_new = make_pairs(10, seed=5)[0]
    Xn_new = (X_new - X.mean(0)) / np.sqrt(np.mean((X - X.mean(0)) ** 2))
    mean_ref, std_ref = gpr.predict(Xn_new, return_std=True)
    mean, std = model.predict(X_new, return_std=True)
    np.testing.assert_allclose(mean, mean_ref * y_scale + Y.mean(0), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(std[:, 0], std_ref[:, 0] * y_scale, rtol=1e-4, atol=1e-8)


@pytest.mark.parametrize("alpha", [0.1, "learn"])
def test_cg_and_lbfgs_reach_the_same_likelihood(alpha):
    X, Y = make_pairs(80)
    lbfgs = blocked(alpha=alpha).fit(X, Y)
    cg = blocked(optimizer="cg", alpha=alpha).fit(X, Y)
    np.testing.assert_allclose(cg.log_marginal_likelihood_, lbfgs.log_marginal_likelihood_,
                               atol=1e-3)
    fixed = blocked(optimizer=None, alpha=alpha).fit(X, Y)
    assert np.all(fixed.log_marginal_likelihood_ < lbfgs.log_marginal_likelihood_)
    # the callable optimizer path gives the same as the "cg" string
    callable_cg = blocked(optimizer=conjugate_gradient, alpha=alpha).fit(X, Y)
    np.testing.assert_array_equal(callable_cg.predict(X), cg.predict(X))


def test_conjugate_gradient_respects_bounds():
    def objective(theta, eval_gradient=True):
        return float(np.sum((theta - 5.0) ** 2)), 2 * (theta - 5.0)

    bounds = np.array([[-1.0, 2.0], [0.0, 10.0], [-np.inf, np.inf]])
    theta, value = conjugate_gradient(objective, np.array([0.0, 1.0, 0.0]), bounds)
    assert np.all(theta >= bounds[:, 0]) and np.all(theta <= bounds[:, 1])
    np.testing.assert_allclose(theta, [2.0, 5.0, 5.0], atol=1e-3)
    assert value == pytest.approx(9.0, abs=1e-3)


# ---------------------------------------------------------------------------- behaviour
def test_blocks_layout_and_training_fit_within_noise():
    X, Y = make_pairs(80, noise=0.01)
    model = blocked().fit(X, Y)
    assert model.block_names_ == ["rigid", "torso", "left_arm"]
    assert [s.stop - s.start for s in model.target_slices_] == [6, 4, 3]
    pred, std = model.predict(X, return_std=True)
    assert pred.shape == Y.shape and std.shape == (80, 3)
    for b, tgt in enumerate(model.target_slices_):
        residual = (pred[:, tgt] - Y[:, tgt]) / model.y_scale_[b]
        # normalised residual RMS is below the learned noise level sqrt(alpha)
        assert np.sqrt(np.mean(residual**2)) < np.sqrt(model.noise_variance_[b])
    # a block's prediction depends only on its own source columns
    X_changed = X.copy()
    X_changed[:, 11:15] += 1.0
    changed = model.predict(X_changed)
    np.testing.assert_array_equal(changed[:, :10], pred[:, :10])
    assert not np.allclose(changed[:, 10:], pred[:, 10:])


def test_posterior_std_grows_away_from_training_poses():
    X, Y = make_pairs(80)
    model = blocked().fit(X, Y)
    rng = np.random.RandomState(3)
    direction = rng.normal(size=15)
    direction /= np.linalg.norm(direction)
    ray = X[:1] + np.outer([0.0, 2.0, 5.0, 20.0], direction) * 3
    _, std = model.predict(ray, return_std=True)
    assert np.all(np.diff(std, axis=0) > 0)
    _, std_train = model.predict(X, return_std=True)
    assert np.all(std[-1] > 3 * std_train.max(axis=0))


def test_kernel_per_block_and_baseline_kernels():
    X, Y = make_pairs(60)
    kernels = {"rigid": ConstantKernel() * RBF(1.0), "torso": DotProduct(1.0),
               "left_arm": ConstantKernel() * ArcSine(1.0)}
    model = blocked(kernel=kernels).fit(X, Y)
    assert isinstance(model.kernels_[1], DotProduct)
    assert isinstance(model.kernels_[0].k2, RBF)
    assert kernels["torso"].sigma_0 == 1.0  # user kernels are cloned, not fitted in place
    with pytest.raises(ValueError, match="no entry for block 'left_arm'"):
        blocked(kernel={"rigid": RBF(), "torso": RBF()}).fit(X, Y)


def test_joblib_round_trip_and_clone():
    X, Y = make_pairs(60)
    model = blocked(n_restarts_optimizer=1, random_state=0).fit(X, Y)
    buffer = io.BytesIO()
    joblib.dump(model, buffer)
    buffer.seek(0)
    loaded = joblib.load(buffer)
    mean, std = model.predict(X[:7], return_std=True)
    mean2, std2 = loaded.predict(X[:7], return_std=True)
    np.testing.assert_array_equal(mean, mean2)
    np.testing.assert_array_equal(std, std2)
    assert clone(model).get_params()["source_blocks"] == SOURCE_BLOCKS


def test_random_state_determinism_and_n_jobs():
    X, Y = make_pairs(60)
    a = blocked(n_restarts_optimizer=2, random_state=7).fit(X, Y)
    b = blocked(n_restarts_optimizer=2, random_state=7).fit(X, Y)
    c = blocked(n_restarts_optimizer=2, random_state=7, n_jobs=2).fit(X, Y)
    # the same process: bit for bit
    np.testing.assert_array_equal(a.predict(X), b.predict(X))
    assert [k.theta.tolist() for k in a.kernels_] == [k.theta.tolist() for k in b.kernels_]
    # worker processes may run BLAS with another number of threads (summation order),
    # and L-BFGS then stops a few 1e-7 away: the same optimum (with one BLAS thread
    # everywhere, as in CI, bit for bit; with two in this process, 4e-7 in a
    # log-hyperparameter and 8e-8 in predictions of size 2.6)
    pa = a.predict(X)
    np.testing.assert_allclose(pa, c.predict(X), rtol=1e-6, atol=1e-6 * np.abs(pa).max())
    for ka, kc in zip(a.kernels_, c.kernels_, strict=True):
        np.testing.assert_allclose(ka.theta, kc.theta, rtol=1e-6, atol=1e-5)


# --------------------------------------------------------------------------- bad inputs
def test_bad_inputs_raise_clear_errors():
    X, Y = make_pairs(40)
    with pytest.raises(ValueError, match="only in source \\['left_arm'\\]"):
        MotionTransferRegressor(source_blocks=SOURCE_BLOCKS,
                                target_blocks={"rigid": slice(0, 6), "torso": slice(6, 13)}
                                ).fit(X, Y)
    with pytest.raises(ValueError,
                       match="\\['left_arm'\\] spans columns 11:15 but the data has only 12"):
        blocked().fit(X[:, :12], Y)
    with pytest.raises(ValueError, match="cover each of the 14 target columns"):
        blocked().fit(X, np.hstack([Y, Y[:, :1]]))
    with pytest.raises(ValueError, match="one side has several blocks"):
        MotionTransferRegressor(source_blocks=SOURCE_BLOCKS).fit(X, Y)
    X_nan = X.copy()
    X_nan[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        blocked().fit(X_nan, Y)
    with pytest.raises(ValueError, match="1 sample"):
        blocked().fit(X[:1], Y[:1])
    with pytest.raises(ValueError, match="alpha must be a float > 0"):
        blocked(alpha=0.0).fit(X, Y)
    with pytest.raises(ValueError, match="optimizer must be one of"):
        blocked(optimizer="newton").fit(X, Y)
    model = blocked().fit(X, Y)
    with pytest.raises(ValueError, match="15 features"):
        model.predict(X[:, :14])
    with pytest.raises(ValueError, match="NaN"):
        model.predict(X_nan)


# --------------------------------------------------------------------------- baselines
def test_affine_mapping_weights_and_affine_reproduction():
    rng = np.random.RandomState(0)
    X = rng.normal(size=(50, 4))
    A = rng.normal(size=(4, 3))
    Y = X @ A - 2.0
    model = AffineMappingRegressor(regularization=1e-10).fit(X, Y)
    X_new = rng.normal(size=(6, 4))
    weights = model.affine_weights(X_new)
    assert weights.shape == (6, 50)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0)
    np.testing.assert_allclose(weights @ X, X_new, atol=1e-5)  # x expressed exactly
    np.testing.assert_allclose(model.predict(X_new), X_new @ A - 2.0, atol=1e-5)
    # the ridge spreads weights: larger regularisation -> smaller weight norm
    strong = AffineMappingRegressor(regularization=1.0).fit(X, Y).affine_weights(X_new)
    assert np.all(np.linalg.norm(strong, axis=1) < np.linalg.norm(weights, axis=1))
    np.testing.assert_allclose(strong.sum(axis=1), 1.0)


def test_affine_mapping_blocks_and_errors():
    X, Y = make_pairs(60)
    model = AffineMappingRegressor(source_blocks=SOURCE_BLOCKS,
                                   target_blocks=TARGET_BLOCKS).fit(X, Y)
    assert model.predict(X).shape == Y.shape
    with pytest.raises(ValueError, match="regularization must be a float > 0"):
        AffineMappingRegressor(regularization=-1).fit(X, Y)


def test_arcsine_beats_affine_and_linear_on_smooth_maps():
    X, Y = make_pairs(200, seed=2, noise=0.0)
    scores = {}
    for name, est in [("arcsine", blocked()), ("linear", blocked(kernel=DotProduct())),
                      ("affine", AffineMappingRegressor(source_blocks=SOURCE_BLOCKS,
                                                        target_blocks=TARGET_BLOCKS))]:
        scores[name] = -cross_val_score(est, X, Y, scoring="neg_root_mean_squared_error",
                                        cv=3).mean()
    print("synthetic smooth maps, CV RMSE:", scores)
    assert scores["arcsine"] < scores["affine"] and scores["arcsine"] < scores["linear"]


# ------------------------------------------------------------------- decoding to vertices
class _LinearDecoder:
    """A stand-in fitted encoder: features -> 6 pass-through rigid numbers + vertices."""

    rigid_columns = 6

    def __init__(self, n_features, n_vertices, seed=0):
        self.basis = np.random.RandomState(seed).normal(size=(n_features - 6, 3 * n_vertices))
        self.blocks_ = dict(TARGET_BLOCKS)

    def inverse_transform(self, Z):
        return np.hstack([Z[:, :6], Z[:, 6:] @ self.basis])


def test_predict_vertices_and_scorer_use_the_target_encoder():
    X, Y = make_pairs(60)
    decoder = _LinearDecoder(13, 5)
    model = MotionTransferRegressor(source_blocks=SOURCE_BLOCKS, target_encoder=decoder)
    model.fit(X, Y)
    assert model.block_names_ == ["rigid", "torso", "left_arm"]  # blocks read from encoder
    vertices = model.predict_vertices(X[:4])
    assert vertices.shape == (4, 15)
    np.testing.assert_allclose(vertices, model.predict(X[:4])[:, 6:] @ decoder.basis)
    pred = model.predict(X[:20])
    expected = -vertex_rmse(Y[:20, 6:] @ decoder.basis, pred[:, 6:] @ decoder.basis)
    assert vertex_rmse_scorer(model, X[:20], Y[:20]) == pytest.approx(expected)


def test_fitted_encoders_survive_clone_only_when_frozen():
    from sklearn.decomposition import PCA
    from sklearn.frozen import FrozenEstimator

    X, Y = make_pairs(60)
    encoder = PCA(n_components=3).fit(Y[:, :9])  # a fitted sklearn estimator, no blocks_
    encoder.blocks_ = {"rigid": slice(0, 6), "torso": slice(6, 10), "left_arm": slice(10, 13)}
    plain = MotionTransferRegressor(source_blocks=SOURCE_BLOCKS, target_encoder=encoder)
    assert plain.fit(X, Y).block_names_ == ["rigid", "torso", "left_arm"]
    with pytest.raises(ValueError, match="unfitted PCA: clone.*FrozenEstimator"):
        clone(plain).fit(X, Y)
    frozen = MotionTransferRegressor(source_blocks=SOURCE_BLOCKS,
                                     target_encoder=FrozenEstimator(encoder))
    assert clone(frozen).fit(X, Y).block_names_ == ["rigid", "torso", "left_arm"]
    source_encoder = FrozenEstimator(encoder)
    with pytest.raises(ValueError, match="only in source"):
        # the encoder's blocks describe 13 target columns, not the source layout
        MotionTransferRegressor(source_blocks=source_encoder, target_blocks={"x": slice(0, 13)}
                                ).fit(X, Y)


# ------------------------------------------------------------ the synthetic benchmark
@pytest.fixture(scope="module")
def ground_truth_pairs():
    """Dense ground-truth frame pairs of the default dataset, encoded (about 350 pairs)."""
    from sklmotion.datasets.transfer import make_transfer_dataset
    from sklmotion.evaluation import encode_subject
    from sklmotion.evaluation import ground_truth_pairs as true_pairs

    dataset = make_transfer_dataset(random_state=0, test_kinds=())
    source = encode_subject([p.source for p in dataset.train], dataset.source.segmentation)
    target = encode_subject([p.target for p in dataset.train], dataset.target.segmentation)
    rows = true_pairs(dataset.train, source, target)
    return rows.X, rows.Y, rows.input_encoder, rows.output_encoder


def test_ordering_on_synthetic_dataset(ground_truth_pairs):
    """Paper fig. 7 ordering: the ArcSine GP beats the affine mapping and the linear kernel.

    70/30 random split of the ground-truth frame pairs (seed 0). The GPs use noise variance
    0.01 on normalised targets: on this noise-free synthetic capture the paper's 0.1 (10% of
    the mean coefficient variance here) over-smooths every GP alike, and 0.01 is what a
    grid search picks (examples/plot_kernel_comparison.py); the 0.1 numbers are printed too.
    """
    from sklearn.frozen import FrozenEstimator
    from sklearn.model_selection import train_test_split

    X, Y, source_pca, target_pca = ground_truth_pairs
    assert X.shape[1] == 106 and Y.shape[1] == 106 and 300 < len(X) < 400
    X_tr, X_cv, Y_tr, Y_cv = train_test_split(X, Y, test_size=0.3, random_state=0)
    shared = {"source_blocks": FrozenEstimator(source_pca),
              "target_encoder": FrozenEstimator(target_pca)}
    models = {
        "affine": AffineMappingRegressor(**shared),
        "linear": MotionTransferRegressor(DotProduct(1.0), alpha=0.01, **shared),
        "squared exponential": MotionTransferRegressor(
            ConstantKernel(1.0, (1e-5, 1e5)) * RBF(1.0), alpha=0.01, **shared),
        "arcsine": MotionTransferRegressor(alpha=0.01, **shared),
    }
    cv_rmse = {}
    for name, model in models.items():
        model.fit(X_tr, Y_tr)
        cv_rmse[name] = -vertex_rmse_scorer(model, X_cv, Y_cv)
        train = -vertex_rmse_scorer(model, X_tr, Y_tr)
        print(f"{name:>20}: train vertex RMSE {train:.5f}, cross-validation {cv_rmse[name]:.5f}")
    paper_noise = clone(models["arcsine"]).set_params(alpha=0.1).fit(X_tr, Y_tr)
    print(f"{'arcsine, alpha=0.1':>20}: cross-validation "
          f"{-vertex_rmse_scorer(paper_noise, X_cv, Y_cv):.5f}")
    assert cv_rmse["arcsine"] < cv_rmse["affine"]
    assert cv_rmse["arcsine"] < cv_rmse["linear"]
    assert models["arcsine"].block_names_ == list(target_pca.blocks_)
    vertices = models["arcsine"].predict_vertices(X_cv[:2])
    assert vertices.shape == (2, 3 * target_pca.n_vertices_)
    # features that do not match the fitted encoders' blocks
    with pytest.raises(ValueError, match="source_blocks\\['right_leg'\\] spans columns 86:106 "
                                         "but the data has only 100 columns; do the features"):
        clone(models["affine"]).fit(X_tr[:, :100], Y_tr)
    with pytest.raises(ValueError, match="target_blocks\\['right_leg'\\] spans columns 86:106"):
        clone(models["affine"]).fit(X_tr, Y_tr[:, :100])


@pytest.mark.parametrize("method", ["exact", "sparse"])
def test_bound_reached_along_a_flat_direction_is_not_reported(method):
    # Centred linear data: DotProduct's bias variance only adds variance the data do not
    # have, so it runs to its lower bound. At 1e-2 that bound still costs likelihood (it
    # is reported); at 1e-3 the likelihood has all but stopped depending on it (it is not).
    rng = np.random.RandomState(0)
    X = rng.normal(size=(60, 3))
    Y = X @ rng.normal(size=(3, 2)) + 0.1 * rng.normal(size=(60, 2))
    from sklearn.exceptions import ConvergenceWarning

    gp = {"method": method, "n_inducing": 20}  # the sparse GP: its bound's gradient
    with pytest.warns(ConvergenceWarning, match="sigma_0 = 0.01 is at its lower bound"):
        MotionTransferRegressor(DotProduct(1.0, (1e-2, 1e2)), **gp).fit(X, Y)
    model = MotionTransferRegressor(DotProduct(1.0, (1e-3, 1e2)), **gp)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.fit(X, Y)
    np.testing.assert_allclose(model.kernels_[0].theta, np.log(1e-3))  # on its bound


def test_hyperparameter_at_bound_warns_with_block_name():
    from sklearn.exceptions import ConvergenceWarning

    rng = np.random.RandomState(0)
    X = rng.normal(size=(40, 3))
    Y = X @ rng.normal(size=(3, 2))  # linear: an RBF length scale runs to its upper bound
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(1.0, (1e-2, 1e1))
    blocks = {"arm": slice(0, 3)}
    with pytest.warns(ConvergenceWarning, match="block 'arm'.*length_scale.*upper bound"):
        MotionTransferRegressor(kernel, source_blocks=blocks,
                                target_blocks={"arm": [0, 1]}).fit(X, Y)
