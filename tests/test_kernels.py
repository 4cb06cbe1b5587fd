"""ArcSine kernel: gradients, GPy/GPML equivalence, PSD, sklearn kernel contract."""

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, WhiteKernel, _approx_fprime

from sklmotion.kernels import ArcSine
from sklmotion.regression import conjugate_gradient

RNG = np.random.RandomState(0)
X = RNG.normal(size=(12, 3))
Y = RNG.normal(size=(7, 3))

KERNELS = [
    ArcSine(1.3),
    ArcSine([0.7, 1.2, 2.0]),
    ArcSine(1.3, sigma0=0.4, sigma0_bounds=(1e-3, 1e3)),
    ArcSine([0.7, 1.2, 2.0], sigma0=0.4, sigma0_bounds=(1e-3, 1e3)),
    ArcSine(0.8, sigma0=0.4),  # bias present but fixed
    ArcSine(0.8, length_scale_bounds="fixed", sigma0=0.3, sigma0_bounds=(1e-3, 1e3)),
    ConstantKernel(2.0) * ArcSine(0.9) + WhiteKernel(0.1),
]
IDS = ["iso", "aniso", "iso-bias-free", "aniso-bias-free", "iso-bias-fixed",
       "only-bias-free", "composite"]


def gpml_cov_nn(ell, sf2, A, B):
    """GPML covNNone, written from its formula (bias entry 1, P = ell^-2 I)."""
    sa = 1.0 + np.sum(A * A, axis=1)
    sb = 1.0 + np.sum(B * B, axis=1)
    K = (1.0 + A @ B.T) / np.sqrt(ell**2 + sa)[:, None] / np.sqrt(ell**2 + sb)[None, :]
    return sf2 * np.arcsin(K)


def paper_kernel(ell, A, B):
    """The paper's bias-free form, written elementwise."""
    out = np.empty((len(A), len(B)))
    for i, a in enumerate(A):
        for j, b in enumerate(B):
            num = a @ b / (2 * ell**2)
            den = np.sqrt((1 + a @ a / (2 * ell**2)) * (1 + b @ b / (2 * ell**2)))
            out[i, j] = np.arcsin(num / den)
    return out


@pytest.mark.parametrize("kernel", KERNELS, ids=IDS)
def test_gradient_matches_finite_differences(kernel):
    K, K_grad = kernel(X, eval_gradient=True)
    assert K_grad.shape == (len(X), len(X), kernel.n_dims)
    numeric = _approx_fprime(kernel.theta, lambda t: kernel.clone_with_theta(t)(X), 1e-8)
    np.testing.assert_allclose(K_grad, numeric, atol=1e-5)


def test_gradient_layout_alphabetical():
    kernel = ArcSine([0.7, 1.2, 2.0], sigma0=0.4, sigma0_bounds=(1e-3, 1e3))
    assert [h.name for h in kernel.hyperparameters] == ["length_scale", "sigma0"]
    np.testing.assert_allclose(kernel.theta, np.log([0.7, 1.2, 2.0, 0.4]))
    assert kernel.bounds.shape == (4, 2)
    # only sigma0 free: one gradient column, equal to the sigma0 column of the full one
    only_bias = ArcSine([0.7, 1.2, 2.0], 0.4, length_scale_bounds="fixed",
                        sigma0_bounds=(1e-3, 1e3))
    np.testing.assert_allclose(only_bias(X, eval_gradient=True)[1][..., 0],
                               kernel(X, eval_gradient=True)[1][..., 3])


def test_theta_drops_fixed():
    assert ArcSine(2.0).n_dims == 1
    assert ArcSine(2.0, length_scale_bounds="fixed").n_dims == 0
    assert ArcSine(2.0, length_scale_bounds="fixed")(X, eval_gradient=True)[1].shape == (12, 12, 0)
    kernel = ArcSine(2.0)
    kernel.theta = np.log([3.0])
    assert kernel.length_scale == pytest.approx(3.0)


@pytest.mark.parametrize("kernel", KERNELS[:5], ids=IDS[:5])
def test_diag_auto_cross_and_pairwise(kernel):
    K = kernel(X)
    np.testing.assert_allclose(np.diag(K), kernel.diag(X), rtol=1e-12)
    np.testing.assert_allclose(K, kernel(X, X), atol=1e-12)
    np.testing.assert_allclose(K, K.T)
    K_xy = kernel(X, Y)
    assert K_xy.shape == (12, 7)
    np.testing.assert_allclose(K_xy, kernel(Y, X).T, atol=1e-14)


def test_paper_form_and_gpml_mapping():
    ell = 1.7
    np.testing.assert_allclose(ArcSine(ell)(X, Y), paper_kernel(ell, X, Y), atol=1e-12)
    # GPML covNNone(ell, sf2) == ConstantKernel(sf2) * ArcSine(ell / sqrt 2, sigma0 = 1/ell)
    gpml_ell, sf2 = 0.9, 1.6
    ours = ConstantKernel(sf2) * ArcSine(gpml_ell / np.sqrt(2), sigma0=1 / gpml_ell)
    np.testing.assert_allclose(ours(X, Y), gpml_cov_nn(gpml_ell, sf2, X, Y), atol=1e-12)


def test_diag_stable_for_large_inputs():
    kernel = ArcSine(1e-3)
    big = RNG.normal(size=(5, 3)) * 1e3
    K, K_grad = kernel(big, eval_gradient=True)
    assert np.all(np.isfinite(K)) and np.all(np.isfinite(K_grad))
    assert np.all(np.abs(K) <= np.pi / 2)
    np.testing.assert_allclose(np.diag(K), kernel.diag(big))


@pytest.mark.parametrize("seed", range(4))
def test_positive_semidefinite(seed):
    rng = np.random.RandomState(seed)
    A = rng.normal(size=(40, 5)) * rng.uniform(0.1, 10)
    kernel = ArcSine(rng.uniform(0.1, 5, size=5), sigma0=rng.uniform(0, 2))
    eigenvalues = np.linalg.eigvalsh(kernel(A))
    assert eigenvalues.min() > -1e-10 * eigenvalues.max()


def test_clone_repr_params():
    kernel = ArcSine([1.0, 2.0], sigma0=0.5, sigma0_bounds=(1e-2, 1e2))
    assert repr(kernel) == "ArcSine(length_scale=[1, 2], sigma0=0.5)"
    assert repr(ArcSine()) == "ArcSine(length_scale=1, sigma0=0)"
    params = kernel.get_params()
    assert params == {"length_scale": [1.0, 2.0], "sigma0": 0.5,
                      "length_scale_bounds": (1e-5, 1e5), "sigma0_bounds": (1e-2, 1e2)}
    copy = clone(kernel)
    assert copy == kernel and copy is not kernel
    kernel.set_params(length_scale=3.0, sigma0=0.1)
    assert kernel.length_scale == 3.0 and not kernel.anisotropic
    assert clone(kernel).get_params() == kernel.get_params()
    assert not kernel.is_stationary()
    assert kernel.requires_vector_input


def test_bad_length_scale_raises():
    with pytest.raises(ValueError, match="anisotropic length_scale has 2 entries"):
        ArcSine([1.0, 2.0])(X)
    with pytest.raises(ValueError, match="must be > 0"):
        ArcSine(-1.0)(X)
    with pytest.raises(ValueError, match="Gradient can only be evaluated"):
        ArcSine()(X, Y, eval_gradient=True)


def test_inside_gaussian_process_regressor():
    rng = np.random.RandomState(1)
    A = rng.normal(size=(60, 2))
    y = np.tanh(2 * A[:, 0]) + 0.3 * A[:, 1] + 0.01 * rng.normal(size=60)
    kernel = ConstantKernel(1.0) * ArcSine(1.0) + WhiteKernel(1e-2)
    fitted = {}
    for name, optimizer in [("lbfgs", "fmin_l_bfgs_b"), ("cg", conjugate_gradient)]:
        gpr = GaussianProcessRegressor(kernel, optimizer=optimizer, random_state=0).fit(A, y)
        fitted[name] = gpr.log_marginal_likelihood_value_
        assert gpr.log_marginal_likelihood_value_ > gpr.log_marginal_likelihood(kernel.theta)
        assert gpr.kernel_.k1.k2.length_scale != 1.0
        assert gpr.score(A, y) > 0.99
    assert fitted["cg"] == pytest.approx(fitted["lbfgs"], abs=1e-2)


@pytest.mark.parametrize("ard", [False, True])
@pytest.mark.parametrize("bias", [0.0, 0.6])
def test_equals_gpy_mlp(ard, bias):
    GPy = pytest.importorskip("GPy")
    length_scale = np.array([0.7, 1.2, 2.0]) if ard else 1.3
    s_f2 = 1.7
    ours = ConstantKernel(s_f2) * ArcSine(
        length_scale, sigma0=bias, sigma0_bounds=(1e-3, 1e3) if bias else "fixed")
    gpy = GPy.kern.MLP(3, variance=s_f2 * np.pi / 2,
                       weight_variance=0.5 / np.asarray(length_scale) ** 2,
                       bias_variance=max(bias**2, 1e-300), ARD=ard)
    np.testing.assert_allclose(ours(X), gpy.K(X), atol=1e-12)
    np.testing.assert_allclose(ours(X, Y), gpy.K(X, Y), atol=1e-12)
    np.testing.assert_allclose(ours.diag(X), gpy.Kdiag(X), atol=1e-12)
    # gradients: contract with a random symmetric dL/dK; ours are d/dlog(theta)
    R = RNG.normal(size=(12, 12))
    R = R + R.T
    gpy.update_gradients_full(R, X)
    _, K_grad = ours(X, eval_gradient=True)
    contracted = np.einsum("ij,ijp->p", R, K_grad)
    # layout: [log s_f2, log length_scale..., (log sigma0)]
    n_ls = np.size(length_scale)
    np.testing.assert_allclose(contracted[0], gpy.variance.gradient[0] * gpy.variance[0])
    # log l = -1/2 log(2 w) => d/dlog l = -2 w d/dw
    w = np.asarray(gpy.weight_variance)
    np.testing.assert_allclose(contracted[1:1 + n_ls],
                               -2 * w * np.asarray(gpy.weight_variance.gradient), rtol=1e-8)
    if bias:
        # b = sigma0^2 => d/dlog sigma0 = 2 b d/db
        np.testing.assert_allclose(
            contracted[1 + n_ls],
            2 * gpy.bias_variance[0] * gpy.bias_variance.gradient[0], rtol=1e-8)
