"""Cross-covariance gradients of scikit-learn kernels, for inducing-point GPs.

scikit-learn's ``Kernel.__call__`` gives ``dK/dlog(theta)`` only for ``k(X, X)`` (an
``(n, n, n_dims)`` array). A sparse GP needs, for ``m`` inducing points ``Z`` and ``n``
inputs ``X``, the *contractions* ``sum_ij G_ij dk(z_i, x_j)/dlog(theta_p)`` of the
``m x n`` cross-covariance with a weight matrix ``G``, the same for the diagonal
``k(x_i, x_i)``, and for inducing-location optimisation ``sum_j G_ij dk(z_i, x_j)/dz_i``.

:func:`cross_covariance` and :func:`diagonal_covariance` return objects holding the
kernel values and the intermediates needed for those contractions. They are analytic for
:class:`~sklmotion.kernels.ArcSine`, ``ConstantKernel``, ``RBF``, ``DotProduct`` and the
``Sum`` / ``Product`` algebra over them; any other kernel is handled by evaluating the
scikit-learn gradient on stacked ``[Z; X_chunk]`` blocks (exact, slower, and without
location gradients).
"""

from __future__ import annotations

import numpy as np
from sklearn.gaussian_process.kernels import (
    RBF,
    ConstantKernel,
    DotProduct,
    Kernel,
    Product,
    Sum,
    WhiteKernel,
)

from sklmotion.kernels import ArcSine

# Keeps sqrt(1 - u**2) away from zero where |u| is rounded to 1 (as sklmotion.kernels).
_MIN_ONE_MINUS_U2 = 1e-12
_CHUNK = 256
# Matched by exact type: a subclass (sklearn's Matern is an RBF) has other values.
_ANALYTIC = (ArcSine, ConstantKernel, RBF, DotProduct)


def _free(kernel: Kernel, name: str) -> bool:
    return not getattr(kernel, f"hyperparameter_{name}").fixed


def _length_scales(kernel, n_features: int) -> np.ndarray:
    scale = np.atleast_1d(np.asarray(kernel.length_scale, dtype=float))
    return np.broadcast_to(scale, (n_features,)) if scale.size == 1 else scale


def supports_input_gradient(kernel: Kernel) -> bool:
    """Whether :meth:`input_gradient` is available for ``kernel`` (analytic kernels only)."""
    if type(kernel) in (Sum, Product):
        return supports_input_gradient(kernel.k1) and supports_input_gradient(kernel.k2)
    return type(kernel) in _ANALYTIC


def contains_white_kernel(kernel: Kernel) -> bool:
    if isinstance(kernel, WhiteKernel):
        return True
    if isinstance(kernel, Sum | Product):
        return contains_white_kernel(kernel.k1) or contains_white_kernel(kernel.k2)
    return any(contains_white_kernel(v) for v in kernel.get_params(deep=False).values()
               if isinstance(v, Kernel))


# ----------------------------------------------------------------------- cross k(Z, X)
class _Cross:
    """k(Z, X) values ``K`` (array, or a scalar for constants) and its contractions."""

    K: np.ndarray | float

    def contract(self, G: np.ndarray) -> np.ndarray:
        """sum_ij G_ij dK_ij/dlog(theta), shape (n_dims,)."""
        raise NotImplementedError

    def input_gradient(self, G: np.ndarray) -> np.ndarray:
        """sum_j G_ij dK_ij/dz_i, shape (m, n_features)."""
        raise NotImplementedError


class _ArcSineCross(_Cross):
    def __init__(self, kernel: ArcSine, Z, X):
        self.kernel, self.Z, self.X = kernel, Z, X
        d = Z.shape[1]
        self.w = 0.5 / _length_scales(kernel, d) ** 2
        self.b = float(kernel.sigma0) ** 2
        p_z = np.einsum("ij,ij->i", Z * self.w, Z) + self.b
        p_x = np.einsum("ij,ij->i", X * self.w, X) + self.b
        self.a_z, self.a_x = 1.0 + p_z, 1.0 + p_x
        self.s, self.t = 1.0 / np.sqrt(self.a_z), 1.0 / np.sqrt(self.a_x)
        u = (Z * self.w) @ X.T
        u += self.b
        u *= self.s[:, None]
        u *= self.t[None, :]
        np.clip(u, -1.0, 1.0, out=u)
        self.u = u
        self.K = np.arcsin(u)

    def _weighted(self, G):
        """H = G * darcsin(u)/du, and the row and column sums of H * u."""
        H = np.multiply(self.u, self.u)
        np.subtract(1.0, H, out=H)
        np.maximum(H, _MIN_ONE_MINUS_U2, out=H)
        np.sqrt(H, out=H)
        np.divide(G, H, out=H)
        return H, np.einsum("ij,ij->i", H, self.u), np.einsum("ij,ij->j", H, self.u)

    def contract(self, G):
        kernel = self.kernel
        free_l, free_b = _free(kernel, "length_scale"), _free(kernel, "sigma0")
        if not (free_l or free_b):
            return np.zeros(0)
        H, row_hu, col_hu = self._weighted(G)
        sHt = self.s @ H @ self.t
        parts = []
        if free_l:
            # du/dlog l_d = -2 w_d [x_d y_d s t - u/2 (x_d^2 / a_x + y_d^2 / a_y)]
            Z, X, w = self.Z, self.X, self.w
            if kernel.anisotropic:
                cross = np.einsum("id,id->d", Z * self.s[:, None], H @ (X * self.t[:, None]))
                sq = row_hu @ (Z * Z / self.a_z[:, None]) + col_hu @ (X * X / self.a_x[:, None])
                parts.append(-2.0 * w * (cross - 0.5 * sq))
            else:
                # sum_d w_d x_d y_d s t = u - b s t
                hq_z = 0.5 * (self.a_z - 1.0 - self.b) / self.a_z
                hq_x = 0.5 * (self.a_x - 1.0 - self.b) / self.a_x
                total = row_hu.sum() - self.b * sHt - row_hu @ hq_z - col_hu @ hq_x
                parts.append(np.array([-2.0 * total]))
        if free_b:
            # du/dlog sigma0 = 2 b [s t - u/2 (1/a_x + 1/a_y)]
            total = sHt - 0.5 * (row_hu @ (1.0 / self.a_z) + col_hu @ (1.0 / self.a_x))
            parts.append(np.array([2.0 * self.b * total]))
        return np.concatenate(parts)

    def input_gradient(self, G):
        # du/dz = w * (x s t - u z / a_z)
        H, row_hu, _ = self._weighted(G)
        term = self.s[:, None] * (H @ (self.X * self.t[:, None]))
        term -= (row_hu / self.a_z)[:, None] * self.Z
        return term * self.w


class _ConstantCross(_Cross):
    def __init__(self, kernel: ConstantKernel, Z, X):
        self.kernel, self.shape = kernel, (Z.shape[0], Z.shape[1])
        self.K = float(kernel.constant_value)

    def contract(self, G):
        if not _free(self.kernel, "constant_value"):
            return np.zeros(0)
        return np.array([self.K * np.sum(G)])

    def input_gradient(self, G):
        return np.zeros(self.shape)


class _RBFCross(_Cross):
    def __init__(self, kernel: RBF, Z, X):
        self.kernel, self.Z, self.X = kernel, Z, X
        self.ell = _length_scales(kernel, Z.shape[1])
        Zs, Xs = Z / self.ell, X / self.ell
        d2 = np.einsum("ij,ij->i", Zs, Zs)[:, None] + np.einsum("ij,ij->i", Xs, Xs)[None, :]
        d2 -= 2.0 * Zs @ Xs.T
        np.maximum(d2, 0.0, out=d2)
        self.d2 = d2
        self.K = np.exp(-0.5 * d2)

    def contract(self, G):
        if not _free(self.kernel, "length_scale"):
            return np.zeros(0)
        HK = G * self.K
        if not self.kernel.anisotropic:
            return np.array([np.sum(HK * self.d2)])
        Z, X = self.Z, self.X
        sq = HK.sum(axis=1) @ (Z * Z) + HK.sum(axis=0) @ (X * X)
        sq -= 2.0 * np.einsum("id,id->d", Z, HK @ X)
        return sq / self.ell**2

    def input_gradient(self, G):
        HK = G * self.K
        return -(HK.sum(axis=1)[:, None] * self.Z - HK @ self.X) / self.ell**2


class _DotProductCross(_Cross):
    def __init__(self, kernel: DotProduct, Z, X):
        self.kernel, self.X = kernel, X
        self.K = Z @ X.T + float(kernel.sigma_0) ** 2

    def contract(self, G):
        if not _free(self.kernel, "sigma_0"):
            return np.zeros(0)
        return np.array([2.0 * float(self.kernel.sigma_0) ** 2 * np.sum(G)])

    def input_gradient(self, G):
        return G @ self.X


class _SumCross(_Cross):
    def __init__(self, kernel: Sum, Z, X):
        self.c1, self.c2 = cross_covariance(kernel.k1, Z, X), cross_covariance(kernel.k2, Z, X)
        self.K = self.c1.K + self.c2.K

    def contract(self, G):
        return np.concatenate([self.c1.contract(G), self.c2.contract(G)])

    def input_gradient(self, G):
        return self.c1.input_gradient(G) + self.c2.input_gradient(G)


class _ProductCross(_Cross):
    def __init__(self, kernel: Product, Z, X):
        self.c1, self.c2 = cross_covariance(kernel.k1, Z, X), cross_covariance(kernel.k2, Z, X)
        self.K = self.c1.K * self.c2.K

    def contract(self, G):
        return np.concatenate([_contract_times(self.c1, G, self.c2.K),
                               _contract_times(self.c2, G, self.c1.K)])

    def input_gradient(self, G):
        return self.c1.input_gradient(G * self.c2.K) + self.c2.input_gradient(G * self.c1.K)


def _contract_times(cross: _Cross, G, W):
    """cross.contract(G * W) without an (m, n) temporary where W or cross is a constant."""
    if np.ndim(W) == 0:  # contract is linear in G
        return cross.contract(G) * float(W)
    if isinstance(cross, _ConstantCross):
        if not _free(cross.kernel, "constant_value"):
            return np.zeros(0)
        return np.array([cross.K * np.einsum("ij,ij->", G, W)])
    return cross.contract(G * W)


class _GenericCross(_Cross):
    """Any kernel: sklearn's gradient of k([Z; X_chunk]) restricted to the Z-X block."""

    def __init__(self, kernel: Kernel, Z, X):
        self.kernel, self.Z, self.X = kernel, Z, X
        self.K = kernel(Z, X)

    def contract(self, G):
        m, out = self.Z.shape[0], np.zeros(self.kernel.n_dims)
        if not out.size:
            return out
        for start in range(0, self.X.shape[0], _CHUNK):
            chunk = slice(start, start + _CHUNK)
            _, dK = self.kernel(np.vstack([self.Z, self.X[chunk]]), eval_gradient=True)
            out += np.einsum("ij,ijp->p", G[:, chunk], dK[:m, m:])
        return out

    def input_gradient(self, G):
        raise NotImplementedError(
            f"inducing-location gradients are not available for {type(self.kernel).__name__}"
        )


def cross_covariance(kernel: Kernel, Z: np.ndarray, X: np.ndarray) -> _Cross:
    """k(Z, X) with its gradient contractions (``.K``, ``.contract``, ``.input_gradient``)."""
    return _CROSS.get(type(kernel), _GenericCross)(kernel, Z, X)


_CROSS = {ArcSine: _ArcSineCross, ConstantKernel: _ConstantCross, RBF: _RBFCross,
          DotProduct: _DotProductCross, Sum: _SumCross, Product: _ProductCross}


# ---------------------------------------------------------------------- diagonal k(x, x)
class _Diag:
    """k(x_i, x_i) values ``K`` and ``contract(g) = sum_i g_i dK_ii/dlog(theta)``."""

    K: np.ndarray | float

    def contract(self, g: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class _ArcSineDiag(_Diag):
    def __init__(self, kernel: ArcSine, X):
        self.kernel, self.X = kernel, X
        self.w = 0.5 / _length_scales(kernel, X.shape[1]) ** 2
        self.b = float(kernel.sigma0) ** 2
        self.p = np.einsum("ij,ij->i", X * self.w, X) + self.b
        self.K = np.arcsin(self.p / (1.0 + self.p))

    def contract(self, g):
        # d arcsin(p / (1 + p)) / dp = 1 / ((1 + p) sqrt(1 + 2 p))
        dk_dp = g / ((1.0 + self.p) * np.sqrt(1.0 + 2.0 * self.p))
        parts = []
        if _free(self.kernel, "length_scale"):
            per_dim = -2.0 * self.w * (dk_dp @ (self.X * self.X))  # dp/dlog l_d = -2 w_d x_d^2
            parts.append(per_dim if self.kernel.anisotropic else np.array([per_dim.sum()]))
        if _free(self.kernel, "sigma0"):
            parts.append(np.array([2.0 * self.b * dk_dp.sum()]))
        return np.concatenate(parts) if parts else np.zeros(0)


class _ConstantDiag(_Diag):
    def __init__(self, kernel: ConstantKernel, X):
        self.kernel, self.K = kernel, float(kernel.constant_value)

    def contract(self, g):
        if not _free(self.kernel, "constant_value"):
            return np.zeros(0)
        return np.array([self.K * np.sum(g)])


class _RBFDiag(_Diag):
    def __init__(self, kernel: RBF, X):
        self.kernel, self.K = kernel, 1.0

    def contract(self, g):
        return np.zeros(self.kernel.n_dims)


class _DotProductDiag(_Diag):
    def __init__(self, kernel: DotProduct, X):
        self.kernel = kernel
        self.K = np.einsum("ij,ij->i", X, X) + float(kernel.sigma_0) ** 2

    def contract(self, g):
        if not _free(self.kernel, "sigma_0"):
            return np.zeros(0)
        return np.array([2.0 * float(self.kernel.sigma_0) ** 2 * np.sum(g)])


class _SumDiag(_Diag):
    def __init__(self, kernel: Sum, X):
        self.d1, self.d2 = diagonal_covariance(kernel.k1, X), diagonal_covariance(kernel.k2, X)
        self.K = self.d1.K + self.d2.K

    def contract(self, g):
        return np.concatenate([self.d1.contract(g), self.d2.contract(g)])


class _ProductDiag(_Diag):
    def __init__(self, kernel: Product, X):
        self.d1, self.d2 = diagonal_covariance(kernel.k1, X), diagonal_covariance(kernel.k2, X)
        self.K = self.d1.K * self.d2.K

    def contract(self, g):
        return np.concatenate([self.d1.contract(g * self.d2.K), self.d2.contract(g * self.d1.K)])


class _GenericDiag(_Diag):
    def __init__(self, kernel: Kernel, X):
        self.kernel, self.X = kernel, X
        self.K = kernel.diag(X)

    def contract(self, g):
        out = np.zeros(self.kernel.n_dims)
        if not out.size:
            return out
        for start in range(0, self.X.shape[0], _CHUNK):
            chunk = slice(start, start + _CHUNK)
            _, dK = self.kernel(self.X[chunk], eval_gradient=True)
            out += g[chunk] @ np.diagonal(dK, axis1=0, axis2=1).T
        return out


def diagonal_covariance(kernel: Kernel, X: np.ndarray) -> _Diag:
    """k(x_i, x_i) with its gradient contraction (``.K``, ``.contract``)."""
    return _DIAG.get(type(kernel), _GenericDiag)(kernel, X)


_DIAG = {ArcSine: _ArcSineDiag, ConstantKernel: _ConstantDiag, RBF: _RBFDiag,
         DotProduct: _DotProductDiag, Sum: _SumDiag, Product: _ProductDiag}
