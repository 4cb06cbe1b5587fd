"""Pose mapping: one Gaussian process per feature block (paper sec. 5.2).

:class:`MotionTransferRegressor` maps source pose features (the encoders' named column
blocks: ``"rigid"`` then one block of PCA coefficients per body part) to target pose
features, fitting one Gaussian process per block whose target columns share one kernel.
:class:`AffineMappingRegressor` is the key-pose affine baseline of Baran et al. (2009)
with the same block interface. :func:`conjugate_gradient` is the paper's optimiser with
scikit-learn's optimizer signature.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Callable, Mapping

import numpy as np
import scipy.optimize
from joblib import Parallel, delayed
from scipy.linalg import lapack
from scipy.special import expit, logit
from sklearn.base import BaseEstimator, RegressorMixin, clone
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.frozen import FrozenEstimator
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Kernel, Product
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted, validate_data

from sklmotion._blocks import block_columns
from sklmotion._validation import Bool, InstanceOf, Interval, Options, check_params
from sklmotion.kernels import ArcSine
from sklmotion.sparse_gp import (
    FixedInducingPointsWarning,
    SparseGaussianProcessRegressor,
    inducing_locations_movable,
    sparse_log_marginal_likelihood,
)

__all__ = [
    "AffineMappingRegressor",
    "MotionTransferRegressor",
    "block_log_marginal_likelihood",
    "conjugate_gradient",
]

WHOLE_BODY = "body"
_NOISE_START = 0.1  # alpha="learn" starts each block's search at the former fixed noise
_METHODS = ("exact", "sparse", "auto")
# method="auto" fits a block by the sparse GP above this many training pairs.
SPARSE_ABOVE = 3000
_OPTIMIZERS = ("fmin_l_bfgs_b", "cg")
# A fitted hyperparameter on a bound is reported when moving the bound outwards would raise
# the log marginal likelihood by more than this many nats per unit of log-hyperparameter.
_BINDING_GAIN = 0.1


# ----------------------------------------------------------------------------- optimizers
def conjugate_gradient(
    obj_func: Callable,
    initial_theta: np.ndarray,
    bounds: np.ndarray | None = None,
    *,
    maxiter: int = 200,
    gtol: float = 1e-5,
) -> tuple[np.ndarray, float]:
    """Minimise a GP objective by nonlinear conjugate gradients inside box bounds.

    Has scikit-learn's optimizer signature, so it can be passed as
    ``GaussianProcessRegressor(optimizer=conjugate_gradient)``. scipy's CG
    (Polak-Ribiere, ``scipy.optimize.minimize(method="CG", jac=True)``) is
    unconstrained, so the bounds are enforced by a smooth reparametrisation: each
    finite box ``[lo, hi]`` is reached through ``theta = lo + (hi - lo) * expit(s)`` and
    CG runs on ``s`` (half-bounded or unbounded coordinates are left as they are and
    clipped to their bound at the end). The result therefore always lies inside the
    bounds, and the gradient stays exact (chain rule).

    Parameters
    ----------
    obj_func : callable
        ``obj_func(theta, eval_gradient=True) -> (value, gradient)``, as passed by
        scikit-learn (the negative log marginal likelihood in log-hyperparameters).
    initial_theta : ndarray of shape (n_dims,)
        Starting point.
    bounds : ndarray of shape (n_dims, 2), default=None
        Lower and upper bounds of ``theta``; None for unbounded.
    maxiter : int, default=200
        Maximum number of CG iterations.
    gtol : float, default=1e-5
        Gradient-norm tolerance of scipy's CG.

    Returns
    -------
    theta_opt : ndarray of shape (n_dims,)
        The minimiser found.
    func_min : float
        ``obj_func`` at ``theta_opt``.

    Examples
    --------
    >>> import numpy as np
    >>> f = lambda t, eval_gradient=True: (float(np.sum((t - 3.0) ** 2)), 2 * (t - 3.0))
    >>> theta, value = conjugate_gradient(f, np.zeros(2), np.array([[-1.0, 2.0]] * 2))
    >>> np.round(theta, 3), value > 1.99
    (array([2., 2.]), True)
    """
    theta0 = np.asarray(initial_theta, dtype=float)
    if bounds is None:
        bounds = np.tile([-np.inf, np.inf], (theta0.size, 1))
    bounds = np.asarray(bounds, dtype=float).reshape(theta0.size, 2)
    lo, hi = bounds[:, 0], bounds[:, 1]
    boxed = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    width = np.where(boxed, hi - lo, 1.0)

    def to_theta(s):
        theta = s.copy()
        theta[boxed] = lo[boxed] + width[boxed] * expit(s[boxed])
        return theta

    def objective(s):
        theta = to_theta(s)
        value, grad = obj_func(np.clip(theta, lo, hi), eval_gradient=True)
        if not np.isfinite(value):
            return np.inf, np.zeros_like(s)
        sig = expit(s[boxed])
        grad = np.array(grad, dtype=float)
        grad[boxed] *= width[boxed] * sig * (1.0 - sig)
        return value, grad

    frac = np.clip((theta0 - lo) / width, 1e-6, 1.0 - 1e-6)
    s0 = np.where(boxed, logit(frac), theta0)
    res = scipy.optimize.minimize(
        objective, s0, method="CG", jac=True, options={"maxiter": maxiter, "gtol": gtol}
    )
    theta_opt = np.clip(to_theta(res.x), lo, hi)
    return theta_opt, float(res.fun)


def _lbfgs(obj_func, initial_theta, bounds):
    res = scipy.optimize.minimize(
        obj_func, initial_theta, method="L-BFGS-B", jac=True, bounds=bounds
    )
    return res.x, float(res.fun)


def _get_optimizer(optimizer):
    if callable(optimizer):
        return optimizer
    if optimizer == "fmin_l_bfgs_b":
        return _lbfgs
    if optimizer == "cg":
        return conjugate_gradient
    raise ValueError(
        f"optimizer must be one of {_OPTIMIZERS}, a callable or None, got {optimizer!r}"
    )


# ------------------------------------------------------------------------ block GP core
def _cholesky(K: np.ndarray):
    """Lower Cholesky factor of a symmetric K (overwritten), or None if not positive definite.

    ``K.T`` is the same matrix in Fortran order, so LAPACK factors it in place (no copy).
    """
    c, info = lapack.dpotrf(K.T, lower=1, clean=1, overwrite_a=1)
    return c if info == 0 else None


def block_log_marginal_likelihood(
    kernel: Kernel, X: np.ndarray, Y: np.ndarray, alpha: float, eval_gradient: bool = True,
    *, alpha_gradient: bool = False,
):
    """Log marginal likelihood of a multi-output GP whose outputs share one kernel.

    Same model and value as ``GaussianProcessRegressor(kernel, alpha=alpha,
    normalize_y=False).log_marginal_likelihood(kernel.theta)`` (outputs independent
    given the kernel, likelihoods summed), computed leanly: one Cholesky (LAPACK
    ``potrf``) and, for the gradient, ``potri`` and the ``n x n`` matrix
    ``W = sum_k a_k a_k^T - n_outputs K^{-1}`` (``a_k = K^{-1} y_k``) contracted once with
    each ``dK/dlog(theta_p)``. scikit-learn forms an ``(n, n, n_outputs)`` array there.

    Parameters
    ----------
    kernel : Kernel
        The kernel at the hyperparameters to evaluate.
    X : ndarray of shape (n_samples, n_features)
    Y : ndarray of shape (n_samples, n_outputs)
    alpha : float
        Noise variance added to the diagonal.
    eval_gradient : bool, default=True
    alpha_gradient : bool, default=False
        Append the derivative w.r.t. ``log(alpha)`` to the gradient (the noise variance
        as one more log-hyperparameter): ``alpha/2 (sum_k |a_k|^2 - n_outputs tr K^-1)``,
        almost free once ``K^-1`` is formed.

    Returns
    -------
    lml : float
        Log marginal likelihood (``-inf`` if ``K + alpha I`` is not positive definite).
    grad : ndarray of shape (n_dims,) or (n_dims + 1,)
        Gradient w.r.t. ``kernel.theta`` (then ``log(alpha)`` with ``alpha_gradient``);
        only when ``eval_gradient``.
    """
    Y = Y.reshape(Y.shape[0], -1)
    n, n_out = Y.shape
    scale, base = _split_constant(kernel)
    if eval_gradient:
        K_base, dK = base(X, eval_gradient=True)
    else:
        K_base = base(X)
    K = K_base * scale if base is not kernel else K_base  # K_base is kept for dK/dlog c
    K[np.diag_indices_from(K)] += alpha
    n_kernel = kernel.n_dims  # sklearn rebuilds theta from the hyperparameters: ask once
    n_grad = n_kernel + int(alpha_gradient)
    L = _cholesky(K)
    if L is None:
        return (-np.inf, np.zeros(n_grad)) if eval_gradient else -np.inf
    a, _ = lapack.dpotrs(L, Y, lower=1)
    lml = _lml_from_factor(L, Y, a)
    if not eval_gradient:
        return lml
    if n_grad == 0:
        return lml, np.zeros(0)
    # potri writes the lower triangle T of K^-1 (the upper stays zero: potrf cleaned it),
    # so K^-1 = T + T^T - diag(T). With every dK_p symmetric:
    #   grad_p = 1/2 sum_ij (a a^T - n_out K^-1)_ij dK_p,ij
    #          = 1/2 [ sum_ij M_ij dK_p,ij + n_out sum_i T_ii dK_p,ii ],  M = a a^T - 2 n_out T.
    T, _ = lapack.dpotri(L, lower=1, overwrite_c=1)
    d = np.diag(T).copy()
    # dK/dlog(alpha) = alpha I: grad = alpha/2 tr(a a^T - n_out K^-1), diag(K^-1) = d
    noise_grad = [0.5 * alpha * (np.einsum("ij,ij->", a, a) - n_out * d.sum())] \
        if alpha_gradient else []
    if n_kernel == 0:
        return lml, np.array(noise_grad)
    T *= -2.0 * n_out
    M = T
    M += a @ a.T

    def contract(G):
        G = G.reshape(n, n, -1)
        return 0.5 * (M.reshape(1, -1) @ G.reshape(n * n, -1)).ravel() \
            + 0.5 * n_out * (d @ np.diagonal(G, axis1=0, axis2=1).T)

    parts = []
    if base is not kernel:
        if not kernel.k1.hyperparameter_constant_value.fixed:
            parts.append(scale * contract(K_base))  # dK/dlog c = c K_base
        if dK.shape[2]:
            parts.append(scale * contract(dK))
    else:
        parts.append(contract(dK))
    return lml, np.concatenate([*parts, noise_grad])


def _lml_from_factor(L: np.ndarray, Y: np.ndarray, a: np.ndarray) -> float:
    """Summed Gaussian log likelihood of the columns of Y given chol(K) and a = K^-1 Y."""
    n, n_out = Y.shape
    return float(
        -0.5 * np.einsum("ij,ij->", Y, a)
        - n_out * np.log(np.diag(L)).sum()
        - 0.5 * n * n_out * np.log(2 * np.pi)
    )


def _split_constant(kernel):
    """(c, k) when kernel is ConstantKernel(c) * k, else (1.0, kernel).

    Lets the likelihood avoid sklearn's Product bookkeeping (full arrays of the constant
    and a stacked copy of every gradient) for the default s_f^2 * ArcSine form.
    """
    if isinstance(kernel, Product) and isinstance(kernel.k1, ConstantKernel) \
            and not isinstance(kernel.k2, ConstantKernel):
        return float(kernel.k1.constant_value), kernel.k2
    return 1.0, kernel


def _fit_block_gp(kernel, X, Y, alpha, optimizer, n_restarts, seed):
    """Fit one block: hyperparameters by the lean likelihood, then sklearn's GP.

    ``alpha`` is a float (fixed noise variance) or ``(start, (low, high))``: the noise
    variance is then one more log-hyperparameter, searched with the kernel's. Returns the
    fitted ``GaussianProcessRegressor`` (``optimizer=None``; its ``fit`` factors
    ``K + alpha I`` twice, for ``log_marginal_likelihood_value_`` and for ``L_``, which
    is small next to the search's many likelihood evaluations).
    """
    kernel = clone(kernel)
    learn = not isinstance(alpha, numbers.Real)
    noise, noise_bounds = (alpha[0], alpha[1]) if learn else (float(alpha), None)
    theta0 = kernel.theta
    bounds = kernel.bounds.reshape(-1, 2)
    if learn:
        theta0 = np.append(theta0, np.log(noise))
        bounds = np.vstack([bounds, np.log(noise_bounds)])
    if optimizer is not None and theta0.size > 0:
        n_kernel = kernel.n_dims

        def obj_func(theta, eval_gradient=True):
            lml, grad = block_log_marginal_likelihood(
                kernel.clone_with_theta(theta[:n_kernel]), X, Y,
                float(np.exp(theta[-1])) if learn else noise, alpha_gradient=learn,
            )
            return -lml, -grad

        optimize = _get_optimizer(optimizer)
        starts = [theta0]
        if n_restarts > 0:
            if not np.isfinite(bounds).all():
                raise ValueError("n_restarts_optimizer > 0 requires finite hyperparameter bounds")
            rng = np.random.RandomState(seed)
            starts += [rng.uniform(bounds[:, 0], bounds[:, 1]) for _ in range(n_restarts)]
        optima = [optimize(obj_func, start, bounds=bounds) for start in starts]
        theta = np.asarray(optima[int(np.argmin([value for _, value in optima]))][0])
        kernel = kernel.clone_with_theta(theta[:n_kernel])
        if learn:
            noise = float(np.exp(theta[-1]))
    gp = GaussianProcessRegressor(kernel, alpha=noise, optimizer=None, normalize_y=False,
                                  copy_X_train=False)
    try:
        gp.fit(X, Y)
    except np.linalg.LinAlgError:
        raise ValueError(
            "the kernel matrix plus noise is not positive definite at the fitted "
            f"hyperparameters {kernel!r} (noise variance {noise:.3g}); increase alpha or "
            "its lower bound"
        ) from None
    return gp


def _fit_block_sparse(kernel, X, Y, alpha, optimizer, n_inducing, optimize_inducing, seed):
    """Fit one block by the variational inducing-point GP; ``alpha`` as in _fit_block_gp."""
    learn = not isinstance(alpha, numbers.Real)
    gp = SparseGaussianProcessRegressor(
        kernel, alpha=alpha[0] if learn else float(alpha),
        alpha_bounds=alpha[1] if learn else "fixed", n_inducing=n_inducing,
        optimize_inducing=optimize_inducing,
        optimizer=conjugate_gradient if optimizer == "cg" else optimizer, random_state=seed,
    )
    return gp.fit(X, Y)


def _warn_noise_at_upper_bound(noise, high, names) -> None:
    """A noise variance at its upper bound: the block's targets look like pure noise."""
    for name, value in zip(names, noise, strict=True):
        if np.isclose(np.log(value), np.log(high), rtol=0, atol=1e-5):
            warnings.warn(
                f"block {name!r}: the learned noise variance {value:.3g} is at its upper "
                f"bound {high:.3g} (normalised units): the inputs explain almost none of "
                "the targets; check the pairs or raise noise_bounds", ConvergenceWarning,
                stacklevel=3)


def _objective_gradient(gp, X, Y, noise: float):
    """Gradient over ``gp.kernel_.theta`` of what the block's fit maximised, or None.

    The log marginal likelihood for the exact GP, the variational bound for the sparse
    one (None when its kernel holds ``WhiteKernel`` noise, which the bound takes apart).
    """
    kernel = gp.kernel_
    if not isinstance(gp, SparseGaussianProcessRegressor):
        return block_log_marginal_likelihood(kernel, X, Y, noise)[1]
    Z = gp.inducing_points_
    try:
        bound, grad, _ = sparse_log_marginal_likelihood(
            kernel, X, Y, Z, noise, jitter=gp.jitter * float(np.mean(kernel.diag(Z))),
            eval_gradient=True)
    except ValueError:
        return None
    return grad if np.isfinite(bound) else None


def _warn_at_bounds(kernel: Kernel, block: str, gradient=None) -> None:
    """Warn (naming the block) for fitted hyperparameters that ended on a bound.

    ``gradient``: None, or a callable returning the gradient of the fit's objective (log
    marginal likelihood or its sparse bound) over ``kernel.theta``, or None when it is not
    available; called only if a bound is reached. With it, a
    bound is reported only if it holds the fit back: pushing it outwards would raise the
    likelihood by more than ``_BINDING_GAIN`` nats per unit of log-hyperparameter. A
    hyperparameter that drifts along a flat direction of the likelihood is not: a bias
    variance on centred data running to zero, or the signal variance of an arcsine kernel
    at the top while its length scale grows so long that the kernel is linear and only
    their ratio matters.
    """
    free = [h for h in kernel.hyperparameters if not h.fixed]
    if not free:
        return
    theta, bounds = kernel.theta, kernel.bounds
    at_low = np.isclose(theta, bounds[:, 0], rtol=0, atol=1e-5)
    at_high = np.isclose(theta, bounds[:, 1], rtol=0, atol=1e-5)
    grad = gradient() if gradient is not None and (at_low | at_high).any() else None
    if grad is not None:
        at_low &= grad[:len(theta)] < -_BINDING_GAIN
        at_high &= grad[:len(theta)] > _BINDING_GAIN
    names = [h.name for h in free for _ in range(h.n_elements)]
    for k in np.flatnonzero(at_low | at_high):
        side = "lower" if at_low[k] else "upper"
        bound = np.exp(bounds[k, 0 if at_low[k] else 1])
        warnings.warn(
            f"block {block!r}: the fitted hyperparameter {names[k]} = "
            f"{np.exp(theta[k]):.3g} is at its {side} bound {bound:.3g}; "
            "widen the kernel's bounds or consider another kernel",
            ConvergenceWarning, stacklevel=3)


# -------------------------------------------------------------------------------- blocks
_CLONE_HINT = (
    "clone() (used by cross_validate, GridSearchCV, learning_curve) resets estimator "
    "parameters to unfitted copies: pass the fitted encoder wrapped in "
    "sklearn.frozen.FrozenEstimator, or pass the block dict (encoder.blocks_)"
)


def _unfrozen(encoder):
    """The wrapped estimator of a ``FrozenEstimator``, else the object itself."""
    return encoder.estimator if isinstance(encoder, FrozenEstimator) else encoder


def _blocks_from(spec, what: str) -> dict | None:
    """A block dict from a dict, a fitted encoder with ``blocks_``, or a Pipeline."""
    if spec is None:
        return None
    if isinstance(spec, Mapping):
        return dict(spec)
    spec = _block_encoder(_unfrozen(spec))
    if hasattr(spec, "blocks_"):
        return dict(spec.blocks_)
    if isinstance(spec, BaseEstimator):
        raise ValueError(f"{what} is an unfitted {type(spec).__name__}: {_CLONE_HINT}")
    raise TypeError(
        f"{what} must be None, a dict name -> slice or column indices, or a fitted encoder "
        f"with a blocks_ attribute; got {type(spec).__name__}"
    )


def _resolve_blocks(source_spec, target_spec, n_source: int, n_target: int):
    """Matched (names, source slices, target slices), target order; validated."""
    source = _blocks_from(source_spec, "source_blocks")
    target = _blocks_from(target_spec, "target_blocks")
    if source is None:
        source = {WHOLE_BODY: slice(0, n_source)} if target is None or len(target) == 1 \
            else None
    if target is None:
        target = {WHOLE_BODY: slice(0, n_target)} if len(source) == 1 else None
    if source is None or target is None:
        raise ValueError(
            "give both source_blocks and target_blocks (or neither for whole-body mode): "
            "one side has several blocks and the other none"
        )
    if len(source) == 1 and len(target) == 1 and WHOLE_BODY in (*source, *target):
        # whole-body mode on one side: the single block takes the other side's name
        name = next(n for n in (*target, *source) if n != WHOLE_BODY) \
            if set(source) | set(target) != {WHOLE_BODY} else WHOLE_BODY
        source = {name: next(iter(source.values()))}
        target = {name: next(iter(target.values()))}
    missing_t = [name for name in source if name not in target]
    missing_s = [name for name in target if name not in source]
    if missing_t or missing_s:
        raise ValueError(
            "source and target blocks do not match by name: "
            f"only in source {missing_t}, only in target {missing_s}"
        )
    names = list(target)
    src = [block_columns(name, source[name], n_source, "source_blocks") for name in names]
    tgt = [block_columns(name, target[name], n_target, "target_blocks") for name in names]
    covered = np.zeros(n_target, dtype=int)
    for sl in tgt:
        covered[sl] += 1
    if np.any(covered != 1):
        bad = np.flatnonzero(covered != 1)
        raise ValueError(
            f"target blocks must cover each of the {n_target} target columns exactly once; "
            f"columns {bad[:10].tolist()}{'...' if bad.size > 10 else ''} are "
            "uncovered or overlapping"
        )
    return names, src, tgt


def _common_scale(A: np.ndarray) -> float:
    """Root of the mean column variance of a centred block (1 for a constant block)."""
    scale = float(np.sqrt(np.mean(A * A)))
    return scale if scale > 0 else 1.0


def _block_encoder(encoder):
    """The encoder itself, or the last Pipeline step exposing ``blocks_``."""
    encoder = _unfrozen(encoder)
    if hasattr(encoder, "blocks_") or not hasattr(encoder, "steps"):
        return encoder
    for _, step in reversed(encoder.steps):
        step = _unfrozen(step)
        if hasattr(step, "blocks_"):
            return step
    return encoder


def _check_decoder_fitted(decoder) -> None:
    if isinstance(decoder, BaseEstimator):
        try:
            check_is_fitted(decoder)
        except NotFittedError:
            raise ValueError(
                f"target_encoder is an unfitted {type(decoder).__name__}: {_CLONE_HINT}"
            ) from None


def _decode_vertices(encoder, Y: np.ndarray) -> np.ndarray:
    """Target features -> flattened (aligned) target vertices (n, 3V)."""
    if encoder is None:
        return Y
    decoder = _block_encoder(encoder)
    _check_decoder_fitted(decoder)
    out = np.asarray(decoder.inverse_transform(Y), dtype=float)
    if out.ndim == 3:
        return out.reshape(out.shape[0], -1)
    n_rigid = int(getattr(decoder, "rigid_columns", 0) or 0)
    return out[:, n_rigid:]


# ---------------------------------------------------------------------------- estimators
class _BlockwiseRegressor(RegressorMixin, BaseEstimator):
    """Shared block handling: validation, per-block normalisation, decoding."""

    def _validate_fit(self, X, y):
        X, y = validate_data(
            self, X, y, multi_output=True, y_numeric=True, ensure_min_samples=2,
            dtype=np.float64,
        )
        self._y_1d = y.ndim == 1
        Y = y.reshape(y.shape[0], -1)
        self.n_targets_ = Y.shape[1]
        names, src, tgt = _resolve_blocks(
            self.source_blocks, self._target_block_spec(), X.shape[1], Y.shape[1]
        )
        self.block_names_ = names
        self.source_slices_ = src
        self.target_slices_ = tgt
        return X, Y

    def _target_block_spec(self):
        """target_blocks, else the target encoder's blocks_, else None (one block)."""
        if self.target_blocks is not None or self.target_encoder is None:
            return self.target_blocks
        decoder = _block_encoder(self.target_encoder)
        if hasattr(decoder, "blocks_"):
            return decoder.blocks_
        _check_decoder_fitted(decoder)
        return None

    def _normalised_blocks(self, X, Y):
        """Centre each block; divide by one common scale per block (inputs and targets)."""
        self.x_mean_, self.x_scale_, self.y_mean_, self.y_scale_ = [], [], [], []
        blocks = []
        for src, tgt in zip(self.source_slices_, self.target_slices_, strict=True):
            Xb, Yb = X[:, src], Y[:, tgt]
            xm, ym = Xb.mean(axis=0), Yb.mean(axis=0)
            xs, ys = _common_scale(Xb - xm), _common_scale(Yb - ym)
            self.x_mean_.append(xm)
            self.x_scale_.append(xs)
            self.y_mean_.append(ym)
            self.y_scale_.append(ys)
            blocks.append(((Xb - xm) / xs, (Yb - ym) / ys))
        return blocks

    def _input_block(self, X, b):
        return (X[:, self.source_slices_[b]] - self.x_mean_[b]) / self.x_scale_[b]

    def _validate_predict(self, X):
        check_is_fitted(self)
        return validate_data(self, X, reset=False, dtype=np.float64)

    def _assemble(self, parts):
        Y = np.empty((parts[0].shape[0], self.n_targets_))
        for b, part in enumerate(parts):
            Y[:, self.target_slices_[b]] = part * self.y_scale_[b] + self.y_mean_[b]
        return Y[:, 0] if self._y_1d else Y

    def decode_vertices(self, Y) -> np.ndarray:
        """Target features -> flattened target vertices ``(n_samples, 3 * n_vertices)``.

        Decodes with ``target_encoder``, or with the last step of a ``target_encoder``
        Pipeline that exposes ``blocks_`` (``BodyPartPCA``): its ``inverse_transform``
        without its ``rigid_columns`` pass-through columns, i.e. the target shape in
        the aligned (reference) frame. The global placement is not part of a single
        frame's decoding: it integrates the rigid displacements over a sequence.
        Without a target encoder the features are taken as flattened vertices.
        """
        Y = np.asarray(Y, dtype=float)
        return _decode_vertices(self.target_encoder, Y.reshape(Y.shape[0], -1))

    def predict_vertices(self, X) -> np.ndarray:
        """Predict target features and decode them to flattened target vertices.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_source_features)

        Returns
        -------
        vertices : ndarray of shape (n_samples, 3 * n_target_vertices)
        """
        return self.decode_vertices(self.predict(X))

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


class MotionTransferRegressor(_BlockwiseRegressor):
    """One Gaussian process per feature block, source block k -> target block k.

    The pose mapping of the paper (sec. 5.2). Source and target
    columns are split into named blocks (``"rigid"`` = the 6 displacement numbers, then
    one block of PCA coefficients per body part), matched by name. Each block is an
    independent zero-mean GP regression whose target columns share one kernel and one
    set of hyperparameters (optimised by maximising the summed log marginal likelihood).

    **Normalisation.** Per block, the inputs and the targets are each centred on their
    training mean and divided by one common scale, the root of the mean column
    variance ``sqrt(mean_j var(y_j))``. Columns are *not* standardised one by one
    (that blows trailing PCA coefficients up into noise), so the relative sizes of the
    coefficients are kept. After this, the average target column has unit variance
    and the noise variance ``alpha`` is in those units (0.1 = 10% of the mean
    per-coefficient variance of the block). The kernel's length scale likewise acts on
    inputs whose mean column variance is 1.

    **The fitted GPs.** The hyperparameters (and, with ``alpha="learn"``, the noise
    variance) of each block are found on the lean multi-output likelihood
    :func:`block_log_marginal_likelihood`; then ``estimators_[b]`` is a scikit-learn
    :class:`~sklearn.gaussian_process.GaussianProcessRegressor` fitted with that kernel
    and noise (``optimizer=None``), so ``sample_y``, ``predict(return_cov=True)``,
    ``log_marginal_likelihood(theta)``, ``kernel_``, ``alpha_`` and ``L_`` are there.
    It works in the normalised units above (sklearn's ``normalize_y`` standardises
    each column, which this model avoids)::

        Xb = (X[:, model.source_slices_[b]] - model.x_mean_[b]) / model.x_scale_[b]
        Yb = model.estimators_[b].predict(Xb) * model.y_scale_[b] + model.y_mean_[b]

    gives the block's columns of ``model.predict(X)``.

    Parameters
    ----------
    kernel : Kernel, dict of str to Kernel, or None, default=None
        The kernel of every block, or a dict giving one per block name. None is
        ``ConstantKernel(1.0, (1e-5, 1e5)) * ArcSine(1.0)`` (the paper's
        :math:`s_f^2 \\arcsin(\\dots)`). ``DotProduct`` (linear) and ``RBF``
        (squared exponential) give the paper's other baselines.
    alpha : float or "learn", default="learn"
        Noise variance added to the kernel diagonal, on normalised targets (above).
        ``"learn"`` (the default): one more hyperparameter of each block's likelihood,
        started at 0.1 and kept within ``noise_bounds``, found with the kernel's by the
        same optimiser, so nearly noise-free pairs get a small noise and noisy ones a
        larger one. It is the default because a fixed 0.1 over-smooths clean pairs
        (ground-truth correspondences), where learning the noise brings the model level
        with a ridge and with GPy's GP that learns its noise (``asv_bench/RESULTS.md``).
    noise_bounds : pair of float, default=(1e-3, 10.0)
        Bounds of the learned noise variance (normalised units) with ``alpha="learn"``.
        The lower bound matters: with a few dozen pairs the likelihood can drive the
        noise of a block so low that the GP all but interpolates its training pairs and
        predicts held-out poses worse; 1e-3 (0.1% of the block's mean coefficient
        variance) measured best on the synthetic clean pairs before their 2026-12-15
        change (on today's, 1e-5 is 5% better source->target and equal target->source,
        ``asv_bench/RESULTS.md``). Densified pairs (DTW) need a higher floor: see
        :class:`~sklmotion.transfer.MotionTransfer`.
    source_blocks : dict, fitted encoder or None, default=None
        Column blocks of X: a dict name -> ``slice`` or column indices (read as
        ``X[:, block]``: ``(0, 2)`` is columns 0 and 2, ``slice(0, 2)`` columns 0 and 1;
        the same reading as every sklmotion estimator's ``*_blocks``), or a fitted
        encoder (or Pipeline) exposing ``blocks_`` (e.g. ``BodyPartPCA``). None with
        one target block (or none) is whole-body mode: all columns form one block.
        ``clone`` (hence ``cross_validate``, ``GridSearchCV``) replaces estimator
        parameters by unfitted copies, so wrap fitted encoders in
        :class:`sklearn.frozen.FrozenEstimator` (an unfitted one raises a clear error).
    target_blocks : dict, fitted encoder or None, default=None
        Column blocks of y, as ``source_blocks``; they must cover every target column
        once. None reads ``target_encoder.blocks_`` when it exists, else one block.
    target_encoder : fitted transformer or None, default=None
        The target subject's encoder (e.g. ``FrozenEstimator(body_part_pca)``);
        ``predict_vertices`` and the vertex scorer decode features with it (see
        :meth:`decode_vertices`).
    optimizer : {"fmin_l_bfgs_b", "cg"}, callable or None, default="fmin_l_bfgs_b"
        Maximiser of the log marginal likelihood. ``"cg"`` is
        :func:`conjugate_gradient`, the paper's choice. L-BFGS-B is the default: both
        reach the same log marginal likelihood, L-BFGS-B with fewer likelihood
        evaluations (``asv_bench/RESULTS.md``). None keeps the kernel's hyperparameters.
    n_restarts_optimizer : int, default=0
        Extra optimiser runs per block from log-uniform random starts in the bounds
        (exact GP only).
    method : {"exact", "sparse", "auto"}, default="auto"
        ``"exact"``: the full GP, O(n^3) time and O(n^2) memory in the number of pairs.
        ``"sparse"``: the variational inducing-point GP of
        :class:`~sklmotion.sparse_gp.SparseGaussianProcessRegressor` (Titsias 2009),
        O(n m^2) time and O(n m) memory for ``m = n_inducing`` inducing points
        initialised by k-means, same kernels and block model. ``"auto"``: exact up to
        ``SPARSE_ABOVE`` (3000) pairs, sparse above.
    n_inducing : int, default=300
        Inducing points per block of the sparse GP.
    optimize_inducing : bool, default=False
        Also optimise the inducing locations of the sparse GP (analytic kernels only;
        blocks with another kernel keep theirs, with one
        :class:`~sklmotion.sparse_gp.FixedInducingPointsWarning` naming them).
    n_jobs : int or None, default=None
        Blocks fitted in parallel with joblib (any joblib backend, e.g. dask's:
        ``with joblib.parallel_backend("dask"): model.fit(X, y)``).
    random_state : int, RandomState or None, default=None
        Seeds the restarts (one derived seed per block, so results do not depend on
        ``n_jobs``).

    Attributes
    ----------
    block_names_ : list of str
        Block names, in target column order.
    source_slices_, target_slices_ : list of slice or ndarray
        Columns of each block in X and in y (a slice when contiguous, else indices).
    estimators_ : list of GaussianProcessRegressor or SparseGaussianProcessRegressor
        The fitted GP of each block, on normalised data (above).
    kernels_ : list of Kernel
        Fitted kernel of each block (``estimators_[b].kernel_``).
    noise_variance_ : ndarray of shape (n_blocks,)
        Noise variance of each block, normalised units.
    method_ : {"exact", "sparse"}
        The GP used (``method`` with ``"auto"`` resolved); with ``"sparse"``
        ``estimators_`` are :class:`~sklmotion.sparse_gp.SparseGaussianProcessRegressor`.
    log_marginal_likelihood_ : ndarray of shape (n_blocks,)
        Log marginal likelihood of each block (on normalised data) at its kernel and
        noise; for the sparse GP its variational lower bound.
    x_mean_, x_scale_, y_mean_, y_scale_ : list
        Per-block centring vectors and common scales.
    n_features_in_ : int
    n_targets_ : int

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.regression import MotionTransferRegressor
    >>> rng = np.random.RandomState(0)
    >>> X = rng.normal(size=(60, 4))
    >>> Y = np.column_stack([np.tanh(X[:, :2]), np.sin(X[:, 2:])])
    >>> blocks = {"left": slice(0, 2), "right": slice(2, 4)}
    >>> model = MotionTransferRegressor(source_blocks=blocks, target_blocks=blocks)
    >>> mean, std = model.fit(X, Y).predict(X[:3], return_std=True)
    >>> mean.shape, std.shape, model.block_names_
    ((3, 4), (3, 2), ['left', 'right'])
    """

    def __init__(
        self,
        kernel=None,
        *,
        alpha="learn",
        noise_bounds=(1e-3, 10.0),
        source_blocks=None,
        target_blocks=None,
        target_encoder=None,
        optimizer="fmin_l_bfgs_b",
        n_restarts_optimizer: int = 0,
        method: str = "auto",
        n_inducing: int = 300,
        optimize_inducing: bool = False,
        n_jobs=None,
        random_state=None,
    ):
        self.kernel = kernel
        self.alpha = alpha
        self.noise_bounds = noise_bounds
        self.source_blocks = source_blocks
        self.target_blocks = target_blocks
        self.target_encoder = target_encoder
        self.optimizer = optimizer
        self.n_restarts_optimizer = n_restarts_optimizer
        self.method = method
        self.n_inducing = n_inducing
        self.optimize_inducing = optimize_inducing
        self.n_jobs = n_jobs
        self.random_state = random_state

    def _block_kernel(self, name: str) -> Kernel:
        if self.kernel is None:
            return ConstantKernel(1.0, (1e-5, 1e5)) * ArcSine(1.0)
        if isinstance(self.kernel, Mapping):
            if name not in self.kernel:
                raise ValueError(
                    f"kernel dict has no entry for block {name!r} "
                    f"(blocks: {self.block_names_})"
                )
            kernel = self.kernel[name]
        else:
            kernel = self.kernel
        if not isinstance(kernel, Kernel):
            raise TypeError(f"kernel for block {name!r} must be a sklearn Kernel, got {kernel!r}")
        return clone(kernel)

    _param_rules = {
        "kernel": [None, InstanceOf((Kernel, Mapping), "a Kernel or a dict of Kernels")],
        "alpha": [Interval(numbers.Real, 0, None, closed="neither"), Options("learn")],
        "optimizer": [Options(*_OPTIMIZERS), callable, None],
        "n_restarts_optimizer": [Interval(numbers.Integral, 0)],
        "method": [Options(*_METHODS)],
        "n_inducing": [Interval(numbers.Integral, 1)],
        "optimize_inducing": [Bool()],
        "n_jobs": [None, Interval(numbers.Integral)],
    }

    def _check_params(self):
        check_params(self)
        if self.alpha == "learn":
            try:
                low, high = (float(v) for v in self.noise_bounds)
            except (TypeError, ValueError):
                low = high = np.nan
            if not 0 < low <= high < np.inf:
                raise ValueError("noise_bounds must be a pair 0 < low <= high of floats; "
                                 f"got {self.noise_bounds!r}")

    def _noise(self):
        """alpha as ``_fit_block_gp`` takes it: a float, or (start, bounds) to learn."""
        if self.alpha != "learn":
            return float(self.alpha)
        low, high = (float(v) for v in self.noise_bounds)
        return float(np.clip(_NOISE_START, low, high)), (low, high)

    def fit(self, X, y):
        """Fit one GP per block.

        Parameters
        ----------
        X : array-like of shape (n_pairs, n_source_features)
            Source pose features.
        y : array-like of shape (n_pairs, n_target_features) or (n_pairs,)
            Target pose features of the matching frames.

        Returns
        -------
        self : MotionTransferRegressor
        """
        self._check_params()
        X, Y = self._validate_fit(X, y)
        blocks = self._normalised_blocks(X, Y)
        rng = check_random_state(self.random_state)
        seeds = rng.randint(np.iinfo(np.int32).max, size=len(blocks))
        noise = self._noise()
        self.method_ = "sparse" if self.method == "sparse" or (
            self.method == "auto" and X.shape[0] > SPARSE_ABOVE) else "exact"
        if self.method_ == "sparse":
            kernels = [self._block_kernel(name) for name in self.block_names_]
            move = [bool(self.optimize_inducing) and inducing_locations_movable(k)
                    for k in kernels]
            fixed = [n for n, m in zip(self.block_names_, move, strict=True) if not m]
            if self.optimize_inducing and fixed and self.optimizer is not None:
                # once here, not per block (nor lost in a joblib worker process)
                warnings.warn(
                    f"optimize_inducing=True, but the kernel of blocks {fixed} has no "
                    "gradient with respect to the inducing locations (see "
                    "sklmotion.sparse_gp.inducing_locations_movable): their inducing points "
                    "stay at the k-means centres", FixedInducingPointsWarning, stacklevel=2)
            fits = (delayed(_fit_block_sparse)(
                kernel, Xb, Yb, noise, self.optimizer, int(self.n_inducing), m, int(seed))
                for kernel, m, seed, (Xb, Yb) in zip(kernels, move, seeds, blocks, strict=True))
        else:
            fits = (delayed(_fit_block_gp)(self._block_kernel(name), Xb, Yb, noise,
                                           self.optimizer, self.n_restarts_optimizer, int(seed))
                    for name, seed, (Xb, Yb) in zip(self.block_names_, seeds, blocks, strict=True))
        self.estimators_ = Parallel(n_jobs=self.n_jobs)(fits)
        self.kernels_ = [gp.kernel_ for gp in self.estimators_]
        self.noise_variance_ = np.array(
            [getattr(gp, "noise_variance_", gp.alpha) for gp in self.estimators_], dtype=float)
        if self.optimizer is not None:
            for b, (name, gp) in enumerate(zip(self.block_names_, self.estimators_,
                                               strict=True)):
                _warn_at_bounds(gp.kernel_, name, lambda b=b, gp=gp: _objective_gradient(
                    gp, *blocks[b], self.noise_variance_[b]))
            if self.alpha == "learn":
                _warn_noise_at_upper_bound(self.noise_variance_, self.noise_bounds[1],
                                           self.block_names_)
        self.log_marginal_likelihood_ = np.array(
            [gp.log_marginal_likelihood_value_ for gp in self.estimators_], dtype=float)
        return self

    def predict(self, X, return_std: bool = False):
        """Posterior mean of the target features, and optionally its standard deviation.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_source_features)
        return_std : bool, default=False
            Also return the posterior standard deviation of each block.

        Returns
        -------
        y_mean : ndarray of shape (n_samples, n_target_features) or (n_samples,)
            Predicted target features in the target column layout.
        y_std : ndarray of shape (n_samples, n_blocks)
            Only with ``return_std``: the latent posterior standard deviation of each
            block (noise excluded), in target feature units. It is the same for every
            column of a block (they share the kernel); it grows as a pose moves away
            from the training poses.
        """
        X = self._validate_predict(X)
        means, stds = [], []
        for b, gp in enumerate(self.estimators_):
            out = gp.predict(self._input_block(X, b), return_std=return_std)
            mean, std = out if return_std else (out, None)
            means.append(mean.reshape(len(X), -1))
            if return_std:  # sklearn repeats the shared std for every output column
                stds.append((std[:, 0] if std.ndim == 2 else std) * self.y_scale_[b])
        Y = self._assemble(means)
        if return_std:
            return Y, np.column_stack(stds)
        return Y


class AffineMappingRegressor(_BlockwiseRegressor):
    """Key-pose affine mapping of semantic deformation transfer (Baran et al. 2009).

    Per block, a source pose x is expressed as an affine combination of the training
    source poses x_i, weights w with sum(w) = 1 minimising the regularised least squares

    .. math:: \\|\\textstyle\\sum_i w_i x_i - x\\|^2 + \\lambda \\|w\\|^2,
        \\qquad \\lambda = \\text{regularization} \\cdot \\tfrac{1}{n}
        \\textstyle\\sum_i \\|x_i - \\bar x\\|^2,

    and the prediction is the same combination of the training target poses,
    sum_i w_i y_i. The ridge term makes the weights unique when there are more training
    poses than input dimensions (the usual case) and spreads them over similar poses;
    it is relative to the mean squared distance of the training poses from their mean,
    so it does not depend on the units. Blocks, normalisation and decoding are as in
    :class:`MotionTransferRegressor`.

    Parameters
    ----------
    regularization : float, default=1e-3
        Relative ridge weight (above).
    source_blocks, target_blocks, target_encoder
        As in :class:`MotionTransferRegressor`.

    Attributes
    ----------
    block_names_, source_slices_, target_slices_, n_features_in_, n_targets_
        As in :class:`MotionTransferRegressor`.

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.regression import AffineMappingRegressor
    >>> rng = np.random.RandomState(0)
    >>> X = rng.normal(size=(30, 3))
    >>> A = rng.normal(size=(3, 2))
    >>> Y = X @ A + 1.0
    >>> model = AffineMappingRegressor(regularization=1e-9).fit(X, Y)
    >>> X_new = rng.normal(size=(2, 3))
    >>> bool(np.allclose(model.predict(X_new), X_new @ A + 1.0, atol=1e-3))
    True
    >>> model.affine_weights(X_new).sum(axis=1)
    array([1., 1.])
    """

    _param_rules = {"regularization": [Interval(numbers.Real, 0, None, closed="neither")]}

    def __init__(
        self,
        regularization: float = 1e-3,
        *,
        source_blocks=None,
        target_blocks=None,
        target_encoder=None,
    ):
        self.regularization = regularization
        self.source_blocks = source_blocks
        self.target_blocks = target_blocks
        self.target_encoder = target_encoder

    def fit(self, X, y):
        """Store the training poses of each block and factor the weight system.

        Parameters
        ----------
        X : array-like of shape (n_pairs, n_source_features)
        y : array-like of shape (n_pairs, n_target_features) or (n_pairs,)

        Returns
        -------
        self : AffineMappingRegressor
        """
        check_params(self)
        X, Y = self._validate_fit(X, y)
        self.block_models_ = []
        for Xb, Yb in self._normalised_blocks(X, Y):
            n = Xb.shape[0]
            gram = Xb @ Xb.T
            lam = self.regularization * max(np.trace(gram) / n, np.finfo(float).tiny)
            gram[np.diag_indices(n)] += lam
            L = _cholesky(gram)
            ones_sol, _ = lapack.dpotrs(L, np.ones((n, 1)), lower=1)
            self.block_models_.append((Xb, Yb, L, ones_sol[:, 0]))
        return self

    def affine_weights(self, X, block: int = 0) -> np.ndarray:
        """Affine weights of each row of X over the training poses of one block.

        Returns
        -------
        weights : ndarray of shape (n_samples, n_training_pairs)
            Each row sums to one.
        """
        X = self._validate_predict(X)
        return self._weights(self._input_block(X, block), block)

    def _weights(self, Xb, b):
        X_train, _, L, ones_sol = self.block_models_[b]
        v, _ = lapack.dpotrs(L, X_train @ Xb.T, lower=1)  # (n_train, n_samples)
        mu = (1.0 - v.sum(axis=0)) / ones_sol.sum()
        return (v + ones_sol[:, None] * mu[None, :]).T

    def predict(self, X):
        """Apply the affine weights of each block to its training target poses.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_source_features)

        Returns
        -------
        y_pred : ndarray of shape (n_samples, n_target_features) or (n_samples,)
        """
        X = self._validate_predict(X)
        parts = [
            self._weights(self._input_block(X, b), b) @ Yb
            for b, (_, Yb, _, _) in enumerate(self.block_models_)
        ]
        return self._assemble(parts)
