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
from collections.abc import Mapping

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Kernel
from sklearn.utils import check_random_state

from sklmotion._affine_mapping import AffineMappingRegressor
from sklmotion._gp_likelihood import block_log_marginal_likelihood
from sklmotion._gp_optimizers import OPTIMIZERS, conjugate_gradient, get_optimizer
from sklmotion._regression_blocks import WHOLE_BODY as WHOLE_BODY
from sklmotion._regression_blocks import BlockwiseRegressor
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

# The likelihood (_gp_likelihood), its optimisers (_gp_optimizers), the block handling
# shared by both regressors (_regression_blocks) and the affine baseline (_affine_mapping)
# live in private modules; this module fits the Gaussian processes. AffineMappingRegressor
# is named from here, the module it was defined in before, so that model files saved
# earlier (skops and joblib record a class by its module) load, and new ones keep the name.
AffineMappingRegressor.__module__ = __name__

_NOISE_START = 0.1  # alpha="learn" starts each block's search at the former fixed noise
_METHODS = ("exact", "sparse", "auto")
# method="auto" fits a block by the sparse GP above this many training pairs.
SPARSE_ABOVE = 3000
# A fitted hyperparameter on a bound is reported when moving the bound outwards would raise
# the log marginal likelihood by more than this many nats per unit of log-hyperparameter.
_BINDING_GAIN = 0.1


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

        optimize = get_optimizer(optimizer)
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


class MotionTransferRegressor(BlockwiseRegressor):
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
        "optimizer": [Options(*OPTIMIZERS), callable, None],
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


