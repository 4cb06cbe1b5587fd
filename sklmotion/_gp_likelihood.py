"""The lean log marginal likelihood of a multi-output GP whose outputs share one kernel.

Private module: :func:`block_log_marginal_likelihood` is re-exported by
:mod:`sklmotion.regression`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack
from sklearn.gaussian_process.kernels import ConstantKernel, Kernel, Product

__all__ = ["block_log_marginal_likelihood", "cholesky"]


# ------------------------------------------------------------------------ block GP core
def cholesky(K: np.ndarray):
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
    L = cholesky(K)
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
