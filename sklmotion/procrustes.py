"""Rigid (rotation + translation, no scale) Procrustes alignment, batched over frames.

Every stage that aligns point sets (frames to a reference, parts to their reference,
children to the root on their band, neighbours to a prediction) uses these functions.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rigid_align", "apply_rigid", "generalized_procrustes"]


def rigid_align(
    source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation and translation taking ``source`` onto ``target`` (Kabsch).

    Parameters
    ----------
    source : ndarray of shape (n_points, 3) or (n_frames, n_points, 3)
    target : ndarray of shape (n_points, 3) or (n_frames, n_points, 3)
        Broadcast against ``source`` over the frame axis.
    weights : ndarray of shape (n_points,), optional
        Non-negative point weights.

    Returns
    -------
    R : ndarray of shape (3, 3) or (n_frames, 3, 3)
        Proper rotations (det = +1).
    t : ndarray of shape (3,) or (n_frames, 3)
        So that ``source @ R.T + t`` best matches ``target``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> P = np.random.default_rng(0).normal(size=(10, 3))
    >>> R0 = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    >>> R, t = rigid_align(P, P @ R0.T + 1.0)
    >>> bool(np.allclose(R, R0)), bool(np.allclose(t, 1.0))
    (True, True)
    """
    S = np.asarray(source, dtype=float)
    T = np.asarray(target, dtype=float)
    single = S.ndim == 2 and T.ndim == 2
    S3 = S[None] if S.ndim == 2 else S
    T3 = T[None] if T.ndim == 2 else T
    if S3.shape[-2:] != T3.shape[-2:] or S3.shape[-1] != 3:
        raise ValueError(
            f"source and target must be (n_points, 3) point sets of equal size; got "
            f"{S.shape} and {T.shape}"
        )
    if weights is None:
        w = np.full(S3.shape[-2], 1.0 / S3.shape[-2])
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != (S3.shape[-2],) or np.any(w < 0) or not w.sum() > 0:
            raise ValueError("weights must be non-negative, one per point, not all zero")
        w = w / w.sum()
    cs = w @ S3  # (n_frames or 1, 3) weighted centroids
    ct = w @ T3
    # Cross-covariance sum_v w_v (s_v - cs)(t_v - ct)^T = S^T W T - cs ct^T: one batched
    # matmul on the inputs as they are (centring copies of every frame first took 5x as
    # long). The subtraction costs the rotation about 1e-16 (distance from the origin /
    # size)^2: 1e-10 for a body a thousand sizes away.
    H = np.matmul(S3.transpose(0, 2, 1), T3 * w[:, None]) - cs[:, :, None] * ct[:, None, :]
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("fab,fbc->fac", U, Vt)))
    d[d == 0] = 1.0
    D = np.zeros_like(H)
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.einsum("fba,fbc,fdc->fad", Vt, D, U)  # V D U^T
    t = ct - np.einsum("fab,fb->fa", R, cs)
    if single:
        return R[0], t[0]
    return R, t


def apply_rigid(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``points @ R.T + t``, batched over a leading frame axis when ``R`` has one."""
    P = np.asarray(points, dtype=float)
    if np.ndim(R) == 2:
        return P @ np.asarray(R).T + t
    return np.matmul(P, np.swapaxes(R, -1, -2)) + np.asarray(t)[:, None, :]


def generalized_procrustes(
    frames: np.ndarray, max_iter: int = 20, tol: float = 1e-10
) -> np.ndarray:
    """Generalized Procrustes mean shape (rigid, no scale) of ``(n_frames, n_points, 3)``.

    Starts from the first frame; the mean is returned in the first frame's placement so
    that it stays in the capture's coordinates.
    """
    F = np.asarray(frames, dtype=float)
    mean = F[0].copy()
    for _ in range(max_iter):
        R, t = rigid_align(F, mean)
        # the mean of the aligned frames, without building them
        new = np.einsum("fvk,fjk->vj", F, R, optimize=True) / len(F) + t.mean(axis=0)
        R0, t0 = rigid_align(new, F[0])
        new = apply_rigid(new, R0, t0)
        shift = np.sqrt(np.mean(np.sum((new - mean) ** 2, axis=1)))
        mean = new
        if shift < tol:
            break
    return mean
