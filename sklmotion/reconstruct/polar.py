"""Batched polar decomposition ``F = R S`` of many 3 x 3 matrices, vectorised in numpy.

Rotation factors of tens of thousands of 3 x 3 matrices per frame (per-triangle
deformation gradients; Kabsch cross-covariances of a prediction against every training
mesh). ``np.linalg.svd`` on an ``(n, 3, 3)`` stack makes one LAPACK call per matrix and
dominates such a frame when profiled, so the common case is done by Higham's scaled Newton
iteration

.. math::

    X_{k+1} = \\tfrac12 \\left(\\zeta_k X_k + \\zeta_k^{-1} X_k^{-T}\\right),
    \\qquad \\zeta_k = \\left(\\|X_k^{-1}\\|_F / \\|X_k\\|_F\\right)^{1/2},

with the 3 x 3 inverse written out by cofactors (cross products of columns) and all
matrices advanced together on component arrays. It converges quadratically to the
orthogonal polar factor, which is a proper rotation when ``det F > 0``.

Matrices for which that path is unsuitable -- ``det F <= 0`` (a flipped triangle: the
orthogonal factor would be a reflection), nearly singular ones, or any that did not
converge -- go to a batched SVD fallback, which returns the *proper* polar factor
``R = U diag(1, 1, det(U V^T)) V^T``: the rotation closest to ``F`` (it maximises
``trace(R^T F)``). For those ``S = R^T F`` is still symmetric but has one negative
eigenvalue when ``det F < 0``; everywhere else ``S`` is symmetric positive semidefinite.
"""

from __future__ import annotations

import numpy as np

__all__ = ["polar_decomposition", "polar_rotation"]

# det(F) / (|F|_F / sqrt(3))^3 is 1 for a scaled rotation and the product of the singular
# values over their RMS cubed in general; below this the Newton path is not used.
_WELL_CONDITIONED = 1e-6
_NEWTON_MAX_ITER = 30


def _newton_polar(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scaled Newton iteration on component arrays; ``X`` is (3, 3, n) with ``det > 0``.

    Frobenius-norm scaling ``zeta = (|X^-1|_F / |X|_F)^(1/2)`` (Higham 1986) until the
    update is below 1e-2, then plain Newton; once the largest update is below 1e-6 the
    quadratic convergence makes one more step exact to rounding. Returns the rotations
    as (3, 3, n) and a mask of the matrices that converged.
    """
    x = [[X[i, j].copy() for j in range(3)] for i in range(3)]
    n = X.shape[-1]
    scale_on = True
    last = False
    delta = np.zeros(n)
    for _ in range(_NEWTON_MAX_ITER):
        # k_j = column j of det(X) * X^-T: cross products of the other two columns
        k0 = (x[1][1] * x[2][2] - x[2][1] * x[1][2],
              x[2][1] * x[0][2] - x[0][1] * x[2][2],
              x[0][1] * x[1][2] - x[1][1] * x[0][2])
        k1 = (x[1][2] * x[2][0] - x[2][2] * x[1][0],
              x[2][2] * x[0][0] - x[0][2] * x[2][0],
              x[0][2] * x[1][0] - x[1][2] * x[0][0])
        k2 = (x[1][0] * x[2][1] - x[2][0] * x[1][1],
              x[2][0] * x[0][1] - x[0][0] * x[2][1],
              x[0][0] * x[1][1] - x[1][0] * x[0][1])
        det = x[0][0] * k0[0] + x[1][0] * k0[1] + x[2][0] * k0[2]
        if scale_on:
            nx = sum(x[i][j] ** 2 for i in range(3) for j in range(3))
            nk = sum(k[i] ** 2 for k in (k0, k1, k2) for i in range(3))
            zeta = np.sqrt(np.sqrt(nk / nx) / det)
            a, b = 0.5 * zeta, 0.5 / (zeta * det)
        else:
            a, b = 0.5, 0.5 / det
        delta = np.zeros(n) if not last else delta
        for j, k in enumerate((k0, k1, k2)):
            for i in range(3):
                new = a * x[i][j]
                new += b * k[i]
                if not last:
                    np.maximum(delta, np.abs(new - x[i][j]), out=delta)
                x[i][j] = new
        if last:
            break
        worst = delta.max(initial=0.0)
        if worst < 1e-2:
            scale_on = False
        if worst < 1e-6:
            last = True
    converged = np.ones(n, dtype=bool) if last else delta < 1e-10
    return np.array(x), converged


def _svd_polar(F: np.ndarray) -> np.ndarray:
    """Proper polar factors of (m, 3, 3) by SVD (robust to flips and rank loss)."""
    U, _, Vt = np.linalg.svd(F)
    d = np.sign(np.linalg.det(U @ Vt))
    d[d == 0] = 1.0
    U[:, :, 2] *= d[:, None]
    return U @ Vt


def _as_stack(F: np.ndarray) -> np.ndarray:
    A = np.asarray(F, dtype=float)
    if A.ndim < 2 or A.shape[-2:] != (3, 3):
        raise ValueError(f"F must have shape (..., 3, 3); got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("F contains NaN or infinite values")
    return A


def polar_rotation(F: np.ndarray) -> np.ndarray:
    """The rotation factor ``R`` of :func:`polar_decomposition` only (skips ``S``).

    Parameters
    ----------
    F : ndarray of shape (..., 3, 3)

    Returns
    -------
    ndarray of shape (..., 3, 3)
        Proper rotations.

    Examples
    --------
    >>> import numpy as np
    >>> R = polar_rotation(np.diag([2.0, 3.0, -1.0]))  # a reflection: flip is undone
    >>> bool(np.allclose(R, np.diag([1.0, 1.0, 1.0])))
    True
    """
    A = _as_stack(F)
    shape = A.shape
    A = A.reshape(-1, 3, 3)
    if len(A) == 0:
        return A.reshape(shape).copy()
    a, b, c = A[:, :, 0], A[:, :, 1], A[:, :, 2]
    det = np.einsum("ni,ni->n", a, np.cross(b, c))
    norm2 = np.einsum("nij,nij->n", A, A)
    slow = ~(det > _WELL_CONDITIONED * (norm2 / 3.0) ** 1.5)
    R = np.empty_like(A)
    if slow.all():
        fast_idx = np.empty(0, dtype=np.intp)
    elif slow.any():
        fast_idx = np.flatnonzero(~slow)
        Xc, ok = _newton_polar(np.ascontiguousarray(A[fast_idx].transpose(1, 2, 0)))
        R[fast_idx] = Xc.transpose(2, 0, 1)
        slow[fast_idx[~ok]] = True
    else:
        Xc, ok = _newton_polar(np.ascontiguousarray(A.transpose(1, 2, 0)))
        R[:] = Xc.transpose(2, 0, 1)
        slow = ~ok
    if slow.any():
        R[slow] = _svd_polar(A[slow])
    return R.reshape(shape)


def polar_decomposition(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation times stretch, ``F = R @ S``, for a batch of 3 x 3 matrices.

    Parameters
    ----------
    F : ndarray of shape (..., 3, 3)
        Finite matrices.

    Returns
    -------
    R : ndarray of shape (..., 3, 3)
        Proper rotations (``det R = +1``), the rotation nearest to ``F``; for
        ``det F > 0`` this is the orthogonal polar factor.
    S : ndarray of shape (..., 3, 3)
        ``R^T F``, symmetrised; positive semidefinite unless ``det F < 0`` (then one
        eigenvalue is negative). For a rank-deficient ``F`` the rotation is one of the
        equally near ones, always finite.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.linalg import polar
    >>> F = np.random.default_rng(0).normal(size=(5, 3, 3)) + 2 * np.eye(3)
    >>> R, S = polar_decomposition(F)
    >>> bool(np.allclose(R @ S, F)), bool(np.allclose(np.linalg.det(R), 1.0))
    (True, True)
    >>> bool(np.allclose(R[0], polar(F[0])[0]))
    True
    """
    A = _as_stack(F)
    R = polar_rotation(A)
    S = np.matmul(np.swapaxes(R, -1, -2), A)
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    return R, S
