"""Sparse (variational inducing-point) GP: bound, gradients, exact limit, GPy, estimator."""

import io
import warnings

import joblib
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import (
    RBF,
    ConstantKernel,
    DotProduct,
    Matern,
    WhiteKernel,
)
from sklearn.utils.estimator_checks import parametrize_with_checks

from sklmotion.kernels import ArcSine
from sklmotion.regression import block_log_marginal_likelihood
from sklmotion.sparse_gp import (
    SparseGaussianProcessRegressor,
    _bound,
    sparse_log_marginal_likelihood,
)


def make_data(n=60, d=3, p=2, seed=0, noise=0.1):
    rng = np.random.RandomState(seed)
    X = rng.normal(size=(n, d))
    W = rng.normal(size=(d, p))
    Y = np.tanh(X @ W) + noise * rng.normal(size=(n, p))
    return X, Y, rng


KERNELS = [
    ConstantKernel(2.0) * ArcSine(1.3),
    ConstantKernel(2.0) * ArcSine([1.3, 0.7, 2.0], sigma0=0.5, sigma0_bounds=(1e-3, 10.0)),
    ConstantKernel(1.5) * RBF([1.0, 2.0, 0.5]),
    RBF(1.2) + DotProduct(0.7),
    ConstantKernel(1.0) * Matern(1.1),  # no analytic path: sklearn's gradient on [Z; X]
]


def bound(kernel, X, Y, Z, s, **kwargs):
    return sparse_log_marginal_likelihood(kernel, X, Y, Z, s, **kwargs)


@pytest.mark.parametrize("kernel", KERNELS, ids=repr)
def test_bound_gradient_matches_finite_differences(kernel):
    X, Y, rng = make_data()
    Z = rng.normal(size=(12, 3))
    s, eps = 0.3, 1e-6
    analytic_Z = not isinstance(kernel.k2, Matern) if hasattr(kernel, "k2") else True
    out = bound(kernel, X, Y, Z, s, eval_gradient=True, eval_inducing_gradient=analytic_Z)
    theta = kernel.theta
    fd = [(bound(kernel.clone_with_theta(theta + eps * e), X, Y, Z, s)
           - bound(kernel.clone_with_theta(theta - eps * e), X, Y, Z, s)) / (2 * eps)
          for e in np.eye(theta.size)]
    np.testing.assert_allclose(out[1], fd, rtol=1e-5, atol=1e-5)
    fd_noise = (bound(kernel, X, Y, Z, s * np.exp(eps))
                - bound(kernel, X, Y, Z, s * np.exp(-eps))) / (2 * eps)
    assert out[2] == pytest.approx(fd_noise, rel=1e-5, abs=1e-5)
    if analytic_Z:
        fd_Z = np.zeros_like(Z)
        for idx in np.ndindex(Z.shape):
            step = np.zeros_like(Z)
            step[idx] = eps
            fd_Z[idx] = (bound(kernel, X, Y, Z + step, s) - bound(kernel, X, Y, Z - step, s)) \
                / (2 * eps)
        np.testing.assert_allclose(out[3], fd_Z, rtol=1e-5, atol=1e-5)
    else:
        with pytest.raises(NotImplementedError, match="Matern"):
            bound(kernel, X, Y, Z, s, eval_gradient=True, eval_inducing_gradient=True)


def test_bound_is_exact_likelihood_at_training_inputs_and_below_it_otherwise():
    X, Y, _ = make_data(n=50)
    kernel = ConstantKernel(2.0) * ArcSine(0.8)
    exact, exact_grad = block_log_marginal_likelihood(kernel, X, Y, 0.05)
    value, grad, _ = bound(kernel, X, Y, X, 0.05, jitter=1e-10, eval_gradient=True)
    assert value == pytest.approx(exact, rel=1e-7)
    np.testing.assert_allclose(grad, exact_grad, rtol=1e-5)
    for m in (5, 20, 40):
        assert bound(kernel, X, Y, X[:m], 0.05) < exact


def test_bound_equals_gpy_sparse_gp_regression():
    GPy = pytest.importorskip("GPy")
    X, Y, rng = make_data(n=80)
    Z = rng.normal(size=(15, 3))
    v, w, bb, noise = 1.3, 0.4, 0.2, 0.05
    gpy = GPy.models.SparseGPRegression(
        X, Y, kernel=GPy.kern.MLP(3, variance=v, weight_variance=w, bias_variance=bb),
        Z=Z.copy())
    gpy.likelihood.variance = noise
    # GPy MLP(v, w, b) == ConstantKernel(2 v / pi) * ArcSine(1 / sqrt(2 w), sqrt(b))
    ours = ConstantKernel(2 * v / np.pi) * ArcSine(1 / np.sqrt(2 * w), sigma0=np.sqrt(bb))
    # GPy adds a constant 1e-8 jitter to Kuu
    value = bound(ours, X, Y, Z, noise, jitter=1e-8)
    assert value == pytest.approx(np.asarray(gpy.log_likelihood()).item(), abs=1e-6)


def test_inducing_at_training_inputs_predicts_as_exact_gp():
    X, Y, rng = make_data(n=70)
    kernel = ConstantKernel(1.7) * ArcSine(0.9)
    X_new = rng.normal(size=(10, 3))
    exact = GaussianProcessRegressor(kernel, alpha=0.05, optimizer=None).fit(X, Y)
    sparse = SparseGaussianProcessRegressor(kernel, alpha=0.05, n_inducing=70,
                                            optimizer=None, jitter=1e-12).fit(X, Y)
    np.testing.assert_array_equal(np.sort(sparse.inducing_points_, axis=0), np.sort(X, axis=0))
    mean, std = sparse.predict(X_new, return_std=True)
    mean_exact, std_exact = exact.predict(X_new, return_std=True)
    np.testing.assert_allclose(mean, mean_exact, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(std, std_exact, rtol=1e-5, atol=1e-7)
    # optimised: the same optimum as the exact GP's likelihood
    exact = GaussianProcessRegressor(kernel, alpha=0.05).fit(X, Y)
    sparse = SparseGaussianProcessRegressor(kernel, alpha=0.05, n_inducing=70,
                                            jitter=1e-12).fit(X, Y)
    assert sparse.log_marginal_likelihood_value_ == pytest.approx(
        exact.log_marginal_likelihood_value_, rel=1e-6)
    np.testing.assert_allclose(sparse.predict(X_new), exact.predict(X_new), atol=1e-4)


def test_few_inducing_points_approximate_the_exact_gp_on_a_smooth_map():
    rng = np.random.RandomState(1)
    X = rng.uniform(-2, 2, size=(400, 2))
    Y = np.column_stack([np.tanh(X[:, 0]) - 0.5 * X[:, 1], np.sin(X[:, 1])])
    Y += 0.05 * rng.normal(size=Y.shape)
    X_test = rng.uniform(-2, 2, size=(200, 2))
    truth = np.column_stack([np.tanh(X_test[:, 0]) - 0.5 * X_test[:, 1], np.sin(X_test[:, 1])])
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * ArcSine(1.0)
    exact = GaussianProcessRegressor(kernel, alpha=2.5e-3).fit(X, Y)
    sparse = SparseGaussianProcessRegressor(kernel, alpha=2.5e-3, n_inducing=40,
                                            random_state=0).fit(X, Y)
    err_exact = np.sqrt(np.mean((exact.predict(X_test) - truth) ** 2))
    err_sparse = np.sqrt(np.mean((sparse.predict(X_test) - truth) ** 2))
    assert err_sparse < 1.1 * err_exact
    moved = clone(sparse).set_params(optimize_inducing=True).fit(X, Y)
    assert moved.log_marginal_likelihood_value_ > sparse.log_marginal_likelihood_value_
    assert not np.allclose(moved.inducing_points_, sparse.inducing_points_)
    # posterior std: small near the data, large far from it
    _, std = sparse.predict(np.vstack([X[:5], 10 * X[:5]]), return_std=True)
    assert std.shape == (10, 2) and np.all(std[:5, 0] < 0.5 * std[5:, 0].min())


def test_inducing_locations_that_cannot_move_are_told_once():
    # Matern has no analytic inducing-location gradient: optimize_inducing=True keeps the
    # k-means centres, and says so, once per fit (the regressor: once, naming the blocks).
    from sklearn.gaussian_process.kernels import Matern

    from sklmotion.regression import MotionTransferRegressor
    from sklmotion.sparse_gp import FixedInducingPointsWarning, inducing_locations_movable

    rng = np.random.RandomState(3)
    X = rng.uniform(-2, 2, size=(120, 2))
    Y = np.column_stack([np.tanh(X[:, 0]), np.sin(X[:, 1])])
    assert inducing_locations_movable(RBF(1.0) + WhiteKernel())
    assert not inducing_locations_movable(Matern(1.0) + WhiteKernel())
    kept = SparseGaussianProcessRegressor(Matern(1.0), alpha=1e-2, n_inducing=10,
                                          random_state=0).fit(X, Y)
    with pytest.warns(FixedInducingPointsWarning, match="Matern") as caught:
        moved = clone(kept).set_params(optimize_inducing=True).fit(X, Y)
    assert len([w for w in caught if w.category is FixedInducingPointsWarning]) == 1
    np.testing.assert_array_equal(moved.inducing_points_, kept.inducing_points_)
    blocks = {"a": [0], "b": [1]}
    model = MotionTransferRegressor({"a": Matern(1.0), "b": RBF(1.0)}, source_blocks=blocks,
                                    target_blocks=blocks, method="sparse", n_inducing=10,
                                    optimize_inducing=True, random_state=0)
    with pytest.warns(FixedInducingPointsWarning, match=r"blocks \['a'\]") as caught:
        model.fit(X, Y)
    assert len([w for w in caught if w.category is FixedInducingPointsWarning]) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error", FixedInducingPointsWarning)
        clone(kept).fit(X, Y)  # not asked to move them: nothing to say


def test_white_kernel_summand_is_learned_noise():
    rng = np.random.RandomState(2)
    X = rng.uniform(-2, 2, size=(800, 2))
    y = np.tanh(X[:, 0]) - 0.5 * X[:, 1] + 0.2 * rng.normal(size=800)
    kernel = ConstantKernel() * ArcSine() + WhiteKernel(0.5, (1e-5, 10.0))
    model = SparseGaussianProcessRegressor(kernel, alpha=1e-6, n_inducing=30,
                                           random_state=0).fit(X, y)
    assert model.noise_variance_ == pytest.approx(0.04, rel=0.15)
    assert isinstance(model.kernel_.k2, WhiteKernel)
    # the gradient slot of the noise level is mapped correctly: the fit is at a maximum
    _, grad = _bound(model.kernel_, model.alpha_, False, X, y[:, None],
                     model.inducing_points_, model._jitter)
    assert np.max(np.abs(grad)) < 1e-2 * len(X)
    # alpha_bounds: the same model with the noise as a parameter of its own
    learned = SparseGaussianProcessRegressor(ConstantKernel() * ArcSine(), alpha=0.5,
                                             alpha_bounds=(1e-5, 10.0), n_inducing=30,
                                             random_state=0).fit(X, y)
    assert learned.alpha_ == pytest.approx(model.noise_variance_, rel=1e-3)
    assert learned.noise_variance_ == learned.alpha_
    assert learned.log_marginal_likelihood_value_ == pytest.approx(
        model.log_marginal_likelihood_value_, rel=1e-6)
    with pytest.raises(ValueError, match="only as a summand"):
        SparseGaussianProcessRegressor(ConstantKernel() * (ArcSine() + WhiteKernel())).fit(X, y)
    with pytest.raises(ValueError, match="noise_variance, not as a WhiteKernel"):
        sparse_log_marginal_likelihood(ArcSine() + WhiteKernel(), X, y, X[:5], 0.1)


def test_determinism_persistence_and_errors():
    X, Y, rng = make_data(n=300)
    model = SparseGaussianProcessRegressor(n_inducing=20, random_state=3).fit(X, Y)
    again = clone(model).fit(X, Y)
    np.testing.assert_array_equal(model.inducing_points_, again.inducing_points_)
    X_new = rng.normal(size=(5, 3))
    np.testing.assert_array_equal(model.predict(X_new), again.predict(X_new))
    buffer = io.BytesIO()
    joblib.dump(model, buffer)
    buffer.seek(0)
    np.testing.assert_array_equal(joblib.load(buffer).predict(X_new), model.predict(X_new))
    for params, message in [({"n_inducing": 0}, "n_inducing must be an int >= 1"),
                            ({"alpha": 0.0}, "alpha must be a float > 0"),
                            ({"optimizer": "adam"}, "optimizer must be"),
                            ({"kernel": "rbf"}, "kernel must be None or a sklearn Kernel")]:
        with pytest.raises((ValueError, TypeError), match=message):
            clone(model).set_params(**params).fit(X, Y)


@parametrize_with_checks([SparseGaussianProcessRegressor(n_inducing=10)])
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def test_kernel_subclasses_take_the_generic_path():
    # sklearn's Matern subclasses RBF: the RBF formulas must not be used for it
    X, Y, rng = make_data(n=40)
    Z = rng.normal(size=(8, 3))
    kernel = ConstantKernel(1.0) * Matern(1.1, nu=1.5)
    U = kernel(Z, X)
    reference = bound(kernel, X, Y, Z, 0.2)
    exact = ConstantKernel(1.0) * Matern(1.1, nu=1.5)
    assert np.allclose(U, exact(Z, X))
    # reference value computed from dense matrices
    Kuu = kernel(Z) + 1e-8 * np.eye(8)
    Q = U.T @ np.linalg.solve(Kuu, U) + 0.2 * np.eye(40)
    _, logdet = np.linalg.slogdet(Q)
    direct = (-0.5 * np.sum(Y * np.linalg.solve(Q, Y)) - logdet - 40 * np.log(2 * np.pi)
              - (np.trace(kernel(X)) - np.trace(Q - 0.2 * np.eye(40))) / 0.2)
    assert reference == pytest.approx(direct, rel=1e-8)


# ------------------------------------------------- MotionTransferRegressor(method="sparse")
def test_regressor_sparse_method_equals_exact_with_inducing_at_every_pair(monkeypatch):
    from sklmotion import regression
    from sklmotion.regression import MotionTransferRegressor

    rng = np.random.RandomState(0)
    X = rng.normal(size=(80, 5))
    Y = np.column_stack([np.tanh(X[:, :2] @ rng.normal(size=(2, 3))),
                         np.sin(X[:, 2:] @ rng.normal(size=(3, 2)))])
    blocks = {"a": slice(0, 2), "b": slice(2, 5)}
    target = {"a": slice(0, 3), "b": slice(3, 5)}
    exact = MotionTransferRegressor(source_blocks=blocks, target_blocks=target,
                                    method="exact").fit(X, Y)
    sparse = clone(exact).set_params(method="sparse", n_inducing=80).fit(X, Y)
    assert (exact.method_, sparse.method_) == ("exact", "sparse")
    X_new = rng.normal(size=(6, 5))
    mean, std = sparse.predict(X_new, return_std=True)
    mean_exact, std_exact = exact.predict(X_new, return_std=True)
    np.testing.assert_allclose(mean, mean_exact, atol=1e-3)
    np.testing.assert_allclose(std, std_exact, rtol=1e-2, atol=1e-4)
    np.testing.assert_allclose(sparse.log_marginal_likelihood_,
                               exact.log_marginal_likelihood_, rtol=1e-4, atol=1e-2)
    np.testing.assert_allclose(sparse.noise_variance_, exact.noise_variance_, rtol=1e-3)
    few = clone(sparse).set_params(n_inducing=10).fit(X, Y)
    assert np.all(few.log_marginal_likelihood_ < exact.log_marginal_likelihood_)
    # "auto" switches to the sparse GP above the documented size
    monkeypatch.setattr(regression, "SPARSE_ABOVE", 50)
    assert clone(exact).set_params(method="auto").fit(X, Y).method_ == "sparse"
    assert clone(exact).set_params(method="auto").fit(X[:50], Y[:50]).method_ == "exact"
    for params, message in [({"method": "fitc"}, "method must be one of"),
                            ({"n_inducing": 0}, "n_inducing must be an int >= 1")]:
        with pytest.raises(ValueError, match=message):
            clone(exact).set_params(**params).fit(X, Y)
