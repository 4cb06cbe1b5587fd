"""Inducing-point (sparse) Gaussian process regression for large training sets.

An exact GP costs O(n^3) time and O(n^2) memory in the number of training pairs. The
variational inducing-point GP of Titsias (2009) summarises the data by ``m << n``
inducing inputs ``Z`` and costs O(n m^2): the hyperparameters maximise the collapsed
variational lower bound ("VFE") of the log marginal likelihood,

.. math::
    \\mathcal F = \\sum_k \\log \\mathcal N(y_k \\mid 0, Q_{ff} + \\sigma^2 I)
    - \\frac{p}{2\\sigma^2} \\operatorname{tr}(K_{ff} - Q_{ff}),
    \\qquad Q_{ff} = K_{fu} K_{uu}^{-1} K_{uf},

summed over the ``p`` target columns, which share one kernel (the lean multi-output model
of :func:`sklmotion.regression.block_log_marginal_likelihood`). With ``Z`` equal to the
training inputs the bound is the exact log marginal likelihood and the predictions are
the exact GP's.

:func:`sparse_log_marginal_likelihood` evaluates the bound and its gradient (kernel
hyperparameters, noise, optionally inducing locations); :class:`SparseGaussianProcessRegressor`
is the scikit-learn estimator on top. Kernels are scikit-learn ``Kernel`` objects: the
gradient is analytic for :class:`~sklmotion.kernels.ArcSine`, ``ConstantKernel``, ``RBF``,
``DotProduct`` and their sums and products, and goes through scikit-learn's own kernel
gradient for any other kernel (then the inducing locations stay at their k-means
initialisation, with a :class:`FixedInducingPointsWarning` if they were to be optimised).
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
import scipy.optimize
from scipy.linalg import LinAlgError, blas, cho_solve, cholesky, solve_triangular
from sklearn.base import BaseEstimator, RegressorMixin, clone
from sklearn.cluster import KMeans, MiniBatchKMeans
from sklearn.gaussian_process.kernels import ConstantKernel, Kernel, Sum, WhiteKernel
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted, validate_data

from sklmotion._kernel_gradients import (
    contains_white_kernel,
    cross_covariance,
    diagonal_covariance,
    supports_input_gradient,
)
from sklmotion._validation import Bool, InstanceOf, Interval, Options, check_params
from sklmotion.kernels import ArcSine

__all__ = ["SparseGaussianProcessRegressor", "sparse_log_marginal_likelihood",
           "inducing_locations_movable", "FixedInducingPointsWarning"]

# Above this many rows, inducing points are initialised by MiniBatchKMeans (KMeans's
# full passes dominate the fit there and the centres serve only as a starting point).
_MINIBATCH_ABOVE = 20_000


class FixedInducingPointsWarning(UserWarning):
    """``optimize_inducing=True`` with a kernel that has no inducing-location gradient.

    The inducing points then stay at their k-means initialisation (the kernel
    hyperparameters and the noise are still optimised).
    """


def inducing_locations_movable(kernel: Kernel) -> bool:
    """Whether ``optimize_inducing=True`` can move the inducing points for ``kernel``.

    True when the kernel's signal part (``WhiteKernel`` summands, taken as noise, set
    aside) is built from :class:`~sklmotion.kernels.ArcSine`, ``ConstantKernel``,
    ``RBF`` and ``DotProduct`` by sums and products: the bound's gradient with respect
    to the inducing locations is analytic for those only.

    Examples
    --------
    >>> from sklearn.gaussian_process.kernels import RBF, Matern, WhiteKernel
    >>> inducing_locations_movable(RBF() + WhiteKernel()), inducing_locations_movable(Matern())
    (True, False)
    """
    return supports_input_gradient(_split_noise(kernel)[0])


def _cholesky_lower(K):
    try:
        return cholesky(K, lower=True, check_finite=False)
    except LinAlgError:
        return None


def _whitened_products(L, U, Y, sigma):
    """A A^T and A Y for the whitened A = L^-1 U / sigma, without forming A.

    ``U U^T`` (one BLAS syrk over the long axis) then two small triangular solves: the
    only O(n m^2) work. A itself is never needed (the gradient applies ``L^-1`` on the
    small side too).
    """
    UUT = U @ U.T
    half = solve_triangular(L, UUT, lower=True, check_finite=False)
    AAT = solve_triangular(L, half.T, lower=True, check_finite=False) / sigma**2
    AAT = 0.5 * (AAT + AAT.T)
    AY = solve_triangular(L, U @ Y, lower=True, check_finite=False) / sigma
    return AAT, AY


def sparse_log_marginal_likelihood(
    kernel: Kernel,
    X: np.ndarray,
    Y: np.ndarray,
    Z: np.ndarray,
    noise_variance: float,
    *,
    jitter: float = 1e-8,
    eval_gradient: bool = False,
    eval_inducing_gradient: bool = False,
):
    """Titsias' collapsed variational lower bound of the log marginal likelihood.

    Outputs are independent given one shared kernel and one Gaussian noise variance;
    the bound is summed over the columns of ``Y``. It equals GPy's
    ``SparseGPRegression(X, Y, kernel, Z=Z).log_likelihood()`` for the same kernel.

    Parameters
    ----------
    kernel : Kernel
        Covariance of the latent function, without a ``WhiteKernel`` (the noise is
        ``noise_variance``).
    X : ndarray of shape (n_samples, n_features)
    Y : ndarray of shape (n_samples, n_outputs) or (n_samples,)
    Z : ndarray of shape (n_inducing, n_features)
        Inducing inputs.
    noise_variance : float
        Gaussian noise variance :math:`\\sigma^2 > 0`.
    jitter : float, default=1e-8
        Added to the diagonal of ``k(Z, Z)`` (absolute), for a stable Cholesky.
    eval_gradient : bool, default=False
        Also return the gradients w.r.t. ``kernel.theta`` and ``log(noise_variance)``.
    eval_inducing_gradient : bool, default=False
        With ``eval_gradient``, also return the gradient w.r.t. ``Z`` (analytic kernels
        only, see the module docstring).

    Returns
    -------
    bound : float
        The lower bound (``-inf`` where ``k(Z, Z) + jitter I`` is not positive definite).
    grad_theta : ndarray of shape (n_dims,)
        Only with ``eval_gradient``.
    grad_log_noise : float
        Only with ``eval_gradient``.
    grad_Z : ndarray of shape (n_inducing, n_features)
        Only with ``eval_inducing_gradient``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.gaussian_process.kernels import ConstantKernel
    >>> from sklmotion.kernels import ArcSine
    >>> from sklmotion.regression import block_log_marginal_likelihood
    >>> rng = np.random.RandomState(0)
    >>> X = rng.normal(size=(50, 2))
    >>> Y = np.tanh(X) + 0.1 * rng.normal(size=(50, 2))
    >>> kernel = ConstantKernel(2.0) * ArcSine(1.0)
    >>> exact = block_log_marginal_likelihood(kernel, X, Y, 0.01, eval_gradient=False)
    >>> bound = sparse_log_marginal_likelihood(kernel, X, Y, X, 0.01, jitter=1e-10)
    >>> bool(np.isclose(bound, exact))
    True
    >>> bool(sparse_log_marginal_likelihood(kernel, X, Y, X[:10], 0.01) < exact)
    True
    """
    if contains_white_kernel(kernel):
        raise ValueError(
            "sparse_log_marginal_likelihood: pass the noise as noise_variance, not as a "
            "WhiteKernel inside the kernel"
        )
    Y = np.asarray(Y, dtype=float)
    Y = Y.reshape(Y.shape[0], -1)
    n, p = Y.shape
    m = Z.shape[0]
    s = float(noise_variance)
    sigma = np.sqrt(s)

    def failed():
        if not eval_gradient:
            return -np.inf
        out = (-np.inf, np.zeros(kernel.n_dims), 0.0)
        return (*out, np.zeros_like(Z)) if eval_inducing_gradient else out

    if eval_gradient:
        Kuu, dKuu = kernel(Z, eval_gradient=True)
    else:
        Kuu = kernel(Z)
    Kuu[np.diag_indices(m)] += jitter
    Luu = _cholesky_lower(Kuu)
    if Luu is None:
        return failed()
    cross = cross_covariance(kernel, Z, X)
    diag = diagonal_covariance(kernel, X)
    U = np.broadcast_to(cross.K, (m, n))
    kdiag_sum = float(np.sum(np.broadcast_to(diag.K, (n,))))

    AAT, AY = _whitened_products(Luu, U, Y, sigma)
    B = AAT.copy()
    B[np.diag_indices(m)] += 1.0
    LB = _cholesky_lower(B)
    if LB is None:
        return failed()
    c = solve_triangular(LB, AY, lower=True, check_finite=False) / sigma
    yy, cc, tr_aat = float(np.sum(Y * Y)), float(np.sum(c * c)), float(np.trace(AAT))
    bound = (
        -0.5 * n * p * np.log(2 * np.pi) - 0.5 * n * p * np.log(s)
        - p * np.log(np.diag(LB)).sum() - 0.5 * yy / s + 0.5 * cc
        - 0.5 * p * kdiag_sum / s + 0.5 * p * tr_aat
    )
    if not eval_gradient:
        return float(bound)

    # Derivatives w.r.t. Kuu, Kuf and diag(Kff) (see Titsias 2009; written with the
    # whitened A = Luu^-1 Kuf / sigma and B = I + A A^T).
    eye = np.eye(m)
    B_inv = cho_solve((LB, True), eye, check_finite=False)
    beta = s * solve_triangular(LB, c, lower=True, trans="T", check_finite=False)  # Luu^T alpha
    alpha = solve_triangular(Luu, beta, lower=True, trans="T", check_finite=False)  # Sigma^-1 Kuf Y
    D = solve_triangular(Luu, eye - B_inv, lower=True, trans="T", check_finite=False)
    E = (p / sigma) * D - (alpha @ beta.T) / s**2.5
    # dF/dKuf = E A + alpha Y^T / s^2, with E A = (E Luu^-1 / sigma) Kuf
    E_Linv = solve_triangular(Luu, E.T, lower=True, trans="T", check_finite=False).T
    dF_dU = (E_Linv / sigma) @ U
    # += (alpha / s^2) Y^T, accumulated by BLAS into the (Fortran) transpose: no temporary
    blas.dgemm(1.0, Y, alpha / s**2, beta=1.0, c=dF_dU.T, trans_b=True, overwrite_c=True)
    inner = 0.5 * p * (eye - AAT - B_inv)
    left = solve_triangular(Luu, inner, lower=True, trans="T", check_finite=False)
    dF_dKuu = solve_triangular(Luu, left.T, lower=True, trans="T", check_finite=False)
    dF_dKuu -= (alpha @ alpha.T) / (2.0 * s**2)
    dF_dKuu = 0.5 * (dF_dKuu + dF_dKuu.T)
    dF_ddiag = np.full(n, -0.5 * p / s)

    grad_theta = (
        np.einsum("ij,ijp->p", dF_dKuu, dKuu)
        + cross.contract(dF_dU)
        + diag.contract(dF_ddiag)
    )
    Ua_sq = s * float(np.sum(beta * (AAT @ beta)))  # ||Kuf^T alpha||^2
    dF_ds = (
        -0.5 * n * p / s + 0.5 * p / s * (m - np.trace(B_inv)) + 0.5 * yy / s**2
        - cc / s + 0.5 * Ua_sq / s**4 + 0.5 * p * kdiag_sum / s**2 - 0.5 * p * tr_aat / s
    )
    out = (float(bound), grad_theta, float(s * dF_ds))
    if not eval_inducing_gradient:
        return out
    grad_Z = cross_covariance(kernel, Z, Z).input_gradient(2.0 * dF_dKuu)
    grad_Z += cross.input_gradient(dF_dU)
    return (*out, grad_Z)


def _fixed_inducing_message(what: str) -> str:
    return (f"optimize_inducing=True, but {what} has no gradient with respect to the "
            "inducing locations (analytic only for ArcSine, ConstantKernel, RBF, "
            "DotProduct and their sums and products): the inducing points stay at their "
            "k-means centres")


def _sum_terms(kernel, offset=0):
    """Top-level summands of a kernel with the offset of their slots in ``kernel.theta``."""
    if isinstance(kernel, Sum):
        left = _sum_terms(kernel.k1, offset)
        return left + _sum_terms(kernel.k2, offset + kernel.k1.n_dims)
    return [(kernel, offset)]


def _split_noise(kernel: Kernel):
    """(signal kernel, [(WhiteKernel, theta slot or None)], signal theta slots)."""
    terms = _sum_terms(kernel)
    whites = [(k, off if k.n_dims else None) for k, off in terms if isinstance(k, WhiteKernel)]
    signal = [(k, off) for k, off in terms if not isinstance(k, WhiteKernel)]
    if not signal:
        raise ValueError("the kernel has no signal part: it is only WhiteKernel noise")
    slots = np.concatenate(
        [np.arange(off, off + k.n_dims, dtype=int) for k, off in signal]
    ).astype(int)
    signal_kernel = signal[0][0]
    for k, _ in signal[1:]:
        signal_kernel = signal_kernel + k
    if contains_white_kernel(signal_kernel):
        raise ValueError(
            "a WhiteKernel is supported only as a summand of the kernel (k + WhiteKernel())"
        )
    return signal_kernel, whites, slots


def _bound(kernel, alpha, learn_alpha, X, Y, Z, jitter, eval_gradient=True, move_Z=False):
    """Bound and gradient over [kernel.theta, log(alpha) if learned, Z if moved].

    The kernel may hold ``WhiteKernel`` summands: their noise levels add to ``alpha``.
    """
    signal, whites, slots = _split_noise(kernel)
    s = alpha + sum(float(w.noise_level) for w, _ in whites)
    out = sparse_log_marginal_likelihood(
        signal, X, Y, Z, s, jitter=jitter, eval_gradient=eval_gradient,
        eval_inducing_gradient=eval_gradient and move_Z,
    )
    if not eval_gradient:
        return out, None
    grad = np.zeros(kernel.n_dims)
    grad[slots] = out[1]
    for white, slot in whites:
        if slot is not None:  # d/dlog(level) = level * dF/ds = level / s * dF/dlog s
            grad[slot] = float(white.noise_level) / s * out[2]
    parts = [grad, [alpha / s * out[2]] if learn_alpha else []]
    if move_Z:
        parts.append(out[3].ravel())
    return out[0], np.concatenate(parts)


def _lbfgs(obj_func, initial_theta, bounds):
    res = scipy.optimize.minimize(
        obj_func, initial_theta, method="L-BFGS-B", jac=True, bounds=bounds
    )
    return res.x, float(res.fun)


class SparseGaussianProcessRegressor(RegressorMixin, BaseEstimator):
    """Variational inducing-point GP regression (Titsias 2009), multi-output.

    All target columns share one kernel and one noise variance. The inducing inputs are
    initialised by k-means on the training inputs (``KMeans``; ``MiniBatchKMeans`` above
    20,000 rows); with ``n_inducing >= n_samples`` they are the (distinct) training
    inputs themselves and the model is the exact GP. The kernel hyperparameters, a
    ``WhiteKernel`` noise level, and with ``optimize_inducing=True`` the inducing
    locations maximise :func:`sparse_log_marginal_likelihood`. Time per bound
    evaluation O(n m^2), memory O(n m).

    Parameters
    ----------
    kernel : Kernel or None, default=None
        None is ``ConstantKernel(1.0, (1e-5, 1e5)) * ArcSine(1.0)``. A ``WhiteKernel``
        summand (``k + WhiteKernel()``) is taken as learned noise, added to ``alpha``.
    alpha : float, default=0.1
        Gaussian noise variance (> 0): fixed, or the starting value when
        ``alpha_bounds`` are given.
    alpha_bounds : pair of floats > 0 or "fixed", default="fixed"
        Bounds of the noise variance, to learn it with the kernel hyperparameters
        (``alpha`` is then the starting value). The same model as a ``WhiteKernel``
        summand with these ``noise_level_bounds``, without changing ``kernel_``.
    n_inducing : int, default=200
        Number of inducing points ``m``.
    optimize_inducing : bool, default=False
        Also optimise the inducing locations (``m * n_features`` more parameters).
        Needs an analytic kernel (ArcSine, ConstantKernel, RBF, DotProduct, sums and
        products of them, see :func:`inducing_locations_movable`); for others the
        locations stay at the k-means centres, with a :class:`FixedInducingPointsWarning`.
    optimizer : "fmin_l_bfgs_b", callable or None, default="fmin_l_bfgs_b"
        As in ``GaussianProcessRegressor``: ``optimizer(obj_func, initial_theta,
        bounds=bounds) -> (theta_opt, func_min)``; None keeps the initial parameters.
        ``obj_func`` is the negative bound divided by ``y.size`` (per target value),
        of the log-hyperparameters followed, with ``optimize_inducing``, by the
        flattened inducing locations.
    jitter : float, default=1e-6
        Relative jitter: ``jitter * mean(diag k(Z, Z))`` (at the initial kernel) is
        added to the diagonal of ``k(Z, Z)``.
    random_state : int, RandomState or None, default=None
        Seeds the k-means initialisation.

    Attributes
    ----------
    kernel_ : Kernel
        Fitted kernel (with its ``WhiteKernel`` noise, if any).
    inducing_points_ : ndarray of shape (m, n_features)
        The ``m`` inducing inputs (at most ``n_inducing``).
    alpha_ : float
        Fitted ``alpha`` (``alpha`` itself unless ``alpha_bounds`` are given).
    noise_variance_ : float
        Total noise variance (``alpha_`` plus any ``WhiteKernel`` noise level).
    log_marginal_likelihood_value_ : float
        The variational lower bound at the fitted parameters.
    n_features_in_ : int

    References
    ----------
    .. [1] Michalis Titsias (2009). "Variational learning of inducing variables in sparse
        Gaussian processes". AISTATS.

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.sparse_gp import SparseGaussianProcessRegressor
    >>> rng = np.random.RandomState(0)
    >>> X = rng.uniform(-2, 2, size=(2000, 2))
    >>> y = np.tanh(X[:, 0]) - 0.5 * X[:, 1] + 0.05 * rng.normal(size=2000)
    >>> gp = SparseGaussianProcessRegressor(n_inducing=50, alpha=2.5e-3, random_state=0)
    >>> mean, std = gp.fit(X, y).predict(X[:3], return_std=True)
    >>> bool(np.abs(mean - y[:3]).max() < 0.2), std.shape, gp.inducing_points_.shape
    (True, (3,), (50, 2))
    """

    def __init__(
        self,
        kernel=None,
        *,
        alpha: float = 0.1,
        alpha_bounds="fixed",
        n_inducing: int = 200,
        optimize_inducing: bool = False,
        optimizer="fmin_l_bfgs_b",
        jitter: float = 1e-6,
        random_state=None,
    ):
        self.kernel = kernel
        self.alpha = alpha
        self.alpha_bounds = alpha_bounds
        self.n_inducing = n_inducing
        self.optimize_inducing = optimize_inducing
        self.optimizer = optimizer
        self.jitter = jitter
        self.random_state = random_state

    _param_rules = {
        "kernel": [None, InstanceOf(Kernel, "a sklearn Kernel")],
        "alpha": [Interval(numbers.Real, 0, None, closed="neither")],
        "alpha_bounds": [Options("fixed"), InstanceOf((tuple, list, np.ndarray), "a pair")],
        "n_inducing": [Interval(numbers.Integral, 1)],
        "optimize_inducing": [Bool()],
        "optimizer": [Options("fmin_l_bfgs_b"), callable, None],
        "jitter": [Interval(numbers.Real, 0)],
    }

    def _initial_inducing(self, X):
        m = int(self.n_inducing)
        distinct = np.unique(X, axis=0) if X.shape[0] <= 4 * m else None
        if distinct is not None and distinct.shape[0] <= m:
            return distinct
        seed = check_random_state(self.random_state).randint(np.iinfo(np.int32).max)
        if X.shape[0] > _MINIBATCH_ABOVE:
            km = MiniBatchKMeans(n_clusters=m, n_init=3, batch_size=4096, random_state=seed)
        else:
            km = KMeans(n_clusters=m, n_init=1, random_state=seed)
        return km.fit(X).cluster_centers_

    def fit(self, X, y):
        """Initialise the inducing points, optimise the bound, store the posterior.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : array-like of shape (n_samples,) or (n_samples, n_targets)

        Returns
        -------
        self : SparseGaussianProcessRegressor
        """
        check_params(self)
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True,
                             ensure_min_samples=2, dtype=np.float64)
        self._y_1d = y.ndim == 1
        Y = y.reshape(y.shape[0], -1)
        kernel = ConstantKernel(1.0, (1e-5, 1e5)) * ArcSine(1.0) if self.kernel is None \
            else clone(self.kernel)
        signal, _, _ = _split_noise(kernel)
        Z = self._initial_inducing(X)
        jitter = float(self.jitter) * float(np.mean(signal.diag(Z)))
        move_Z = bool(self.optimize_inducing) and supports_input_gradient(signal)
        if self.optimize_inducing and not move_Z and self.optimizer is not None:
            warnings.warn(_fixed_inducing_message(f"the kernel {signal!r}"),
                          FixedInducingPointsWarning, stacklevel=2)
        n_theta = kernel.n_dims
        learn_alpha = not (isinstance(self.alpha_bounds, str) and self.alpha_bounds == "fixed")
        n_head = n_theta + learn_alpha

        def unpack(params):
            k = kernel.clone_with_theta(params[:n_theta]) if n_theta else kernel
            alpha = float(np.exp(params[n_theta])) if learn_alpha else float(self.alpha)
            Zp = params[n_head:].reshape(Z.shape) if move_Z else Z
            return k, alpha, Zp

        # The optimiser sees the bound per target value: its size then does not grow
        # with n, and L-BFGS-B's gradient tolerance is relative (on the benchmark
        # features 3x fewer evaluations than on the raw bound, to a bound as high).
        per_value = 1.0 / Y.size

        def obj_func(params, eval_gradient=True):
            k, alpha, Zp = unpack(params)
            value, grad = _bound(k, alpha, learn_alpha, X, Y, Zp, jitter, eval_gradient,
                                 move_Z)
            if not eval_gradient:
                return -value * per_value
            return -value * per_value, -grad * per_value

        head = [kernel.theta, [np.log(self.alpha)] if learn_alpha else []]
        params = np.concatenate([*head, Z.ravel() if move_Z else []])
        if self.optimizer is not None and params.size:
            optimize = _lbfgs if self.optimizer == "fmin_l_bfgs_b" else self.optimizer
            bounds = [kernel.bounds.reshape(-1, 2)]
            if learn_alpha:
                bounds.append(np.log(np.asarray(self.alpha_bounds, dtype=float)).reshape(1, 2))
            bounds.append(np.tile([-np.inf, np.inf], (params.size - n_head, 1)))
            params, _ = optimize(obj_func, params, bounds=np.vstack(bounds))
            params = np.asarray(params, dtype=float)
        kernel, alpha, Z = unpack(params)
        self.kernel_ = kernel
        self.alpha_ = alpha
        self.inducing_points_ = np.array(Z)
        self._jitter = jitter
        self._store_posterior(X, Y)
        return self

    def _store_posterior(self, X, Y):
        signal, whites, _ = _split_noise(self.kernel_)
        s = self.alpha_ + sum(float(w.noise_level) for w, _ in whites)
        Z = self.inducing_points_
        m = Z.shape[0]
        Kuu = signal(Z)
        Kuu[np.diag_indices(m)] += self._jitter
        Luu = _cholesky_lower(Kuu)
        if Luu is None:
            raise ValueError(
                f"k(Z, Z) is not positive definite at the fitted kernel {self.kernel_!r}; "
                "increase jitter or lower n_inducing"
            )
        B, AY = _whitened_products(Luu, signal(Z, X), Y, np.sqrt(s))
        B[np.diag_indices(m)] += 1.0
        LB = cholesky(B, lower=True, check_finite=False)
        c = solve_triangular(LB, AY, lower=True, check_finite=False)
        # mean = k(x, Z) w;  var = k(x, x) - k(x, Z) V k(Z, x)
        w = solve_triangular(LB, c, lower=True, trans="T", check_finite=False)
        self._mean_weights = solve_triangular(Luu, w, lower=True, trans="T",
                                              check_finite=False) / np.sqrt(s)
        Linv = solve_triangular(Luu, np.eye(m), lower=True, check_finite=False)
        LB_Linv = solve_triangular(LB, Linv, lower=True, check_finite=False)
        self._variance_matrix = Linv.T @ Linv - LB_Linv.T @ LB_Linv
        self.noise_variance_ = s
        self.log_marginal_likelihood_value_ = float(sparse_log_marginal_likelihood(
            signal, X, Y, Z, s, jitter=self._jitter))

    def predict(self, X, return_std: bool = False):
        """Posterior mean, and optionally the latent posterior standard deviation.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        return_std : bool, default=False

        Returns
        -------
        y_mean : ndarray of shape (n_samples,) or (n_samples, n_targets)
        y_std : ndarray of shape (n_samples,) or (n_samples, n_targets)
            Only with ``return_std``; noise excluded; the same for every target column
            (they share the kernel), shaped as in ``GaussianProcessRegressor``.
        """
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        signal, _, _ = _split_noise(self.kernel_)
        K_star = signal(X, self.inducing_points_)
        mean = K_star @ self._mean_weights
        if self._y_1d:
            mean = mean[:, 0]
        if not return_std:
            return mean
        var = signal.diag(X) - np.einsum("ij,ij->i", K_star @ self._variance_matrix, K_star)
        std = np.sqrt(np.maximum(var, 0.0))
        if not self._y_1d and self._mean_weights.shape[1] > 1:
            std = np.repeat(std[:, None], self._mean_weights.shape[1], axis=1)
        return mean, std

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

