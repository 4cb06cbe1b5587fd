"""Maximisers of a Gaussian process likelihood with scikit-learn's optimizer signature.

Private module: :func:`conjugate_gradient` is re-exported by :mod:`sklmotion.regression`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.optimize
from scipy.special import expit, logit

__all__ = ["conjugate_gradient", "get_optimizer", "OPTIMIZERS"]


OPTIMIZERS = ("fmin_l_bfgs_b", "cg")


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


def get_optimizer(optimizer):
    if callable(optimizer):
        return optimizer
    if optimizer == "fmin_l_bfgs_b":
        return _lbfgs
    if optimizer == "cg":
        return conjugate_gradient
    raise ValueError(
        f"optimizer must be one of {OPTIMIZERS}, a callable or None, got {optimizer!r}"
    )
