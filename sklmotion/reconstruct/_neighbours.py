"""Steps 1-2 of the part correction (:mod:`sklmotion.reconstruct.correction`): which
training meshes are a prediction's neighbours, and how much each one weighs.

:func:`aligned_sq_distances` measures a batch of predictions against every training mesh
after the best rotation (Kabsch, without moving vertices), :func:`screen_subsample` the
vertices the first screening reads; :func:`spread_subset` picks the training meshes a
corrector keeps, :func:`neighbor_weights` blends the neighbours found. Private module;
the public names are re-exported by :mod:`sklmotion.reconstruct.correction`.
"""

from __future__ import annotations

import numpy as np

from sklmotion.reconstruct.polar import polar_rotation

__all__ = ["WEIGHTINGS", "aligned_sq_distances", "screen_subsample", "spread_subset",
           "neighbor_weights"]

WEIGHTINGS = ("inverse", "gaussian", "uniform")
# neighbour screening uses at most this many vertices (then exact on a shortlist)
_SCREEN_VERTICES = 256


def screen_subsample(n_vertices: int) -> np.ndarray:
    """At most ``_SCREEN_VERTICES`` evenly taken vertex indices."""
    return np.unique(np.linspace(0, n_vertices - 1,
                                 min(n_vertices, _SCREEN_VERTICES)).astype(int))


def spread_subset(meshes: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` of ``meshes`` ``(m, n_vertices, 3)`` spread over their shapes.

    Greedy farthest point: starting from the mesh nearest to the mean, each next one is
    the mesh farthest (RMS over at most 256 evenly taken vertices, each mesh centred)
    from all chosen so far, so of two near-duplicates at most one is kept while the
    rarest poses stay. Sorted.

    Examples
    --------
    >>> import numpy as np
    >>> meshes = np.zeros((5, 4, 3)); meshes[:, 0, 0] = [0.0, 0.01, 1.0, 1.01, 2.0]
    >>> spread_subset(meshes, 3).tolist()
    [0, 2, 4]
    """
    m, n_v = meshes.shape[:2]
    sub = screen_subsample(n_v)
    X = meshes[:, sub] - meshes[:, sub].mean(axis=1, keepdims=True)
    X = X.reshape(m, -1)
    first = int(np.argmin(np.sum((X - X.mean(axis=0)) ** 2, axis=1)))
    chosen = [first]
    nearest = np.sum((X - X[first]) ** 2, axis=1)
    for _ in range(min(n, m) - 1):
        i = int(np.argmax(nearest))
        chosen.append(i)
        nearest = np.minimum(nearest, np.sum((X - X[i]) ** 2, axis=1))
    return np.sort(np.asarray(chosen, dtype=np.int64))


def neighbor_weights(distances: np.ndarray, weighting: str = "inverse",
                     eps: float = 1e-12) -> np.ndarray:
    """Blend weights for the nearest neighbours, falling with distance, summing to one.

    Parameters
    ----------
    distances : ndarray of shape (..., n_neighbors)
        Non-negative distances, one row per query.
    weighting : {"inverse", "gaussian", "uniform"}, default="inverse"
        ``"inverse"``: ``w_k ~ 1 / max(d_k, eps)`` (an exact match takes all the weight).
        ``"gaussian"``: ``w_k ~ exp(-d_k^2 / (2 s^2))`` with ``s`` the mean of the row's
        distances (at least ``eps``). ``"uniform"``: equal weights.
    eps : float, default=1e-12
        Distance floor, in the units of ``distances``.

    Returns
    -------
    ndarray of the shape of ``distances``

    Examples
    --------
    >>> neighbor_weights(np.array([1.0, 2.0, 4.0]))
    array([0.571..., 0.285..., 0.142...])
    """
    d = np.asarray(distances, dtype=float)
    if np.any(~(d >= 0)):
        raise ValueError("distances must be non-negative and not NaN")
    if weighting == "inverse":
        w = 1.0 / np.maximum(d, eps)
    elif weighting == "gaussian":
        s = np.maximum(d.mean(axis=-1, keepdims=True), eps)
        w = np.exp(-0.5 * (d / s) ** 2)
    elif weighting == "uniform":
        w = np.ones_like(d)
    else:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}; got {weighting!r}")
    return w / w.sum(axis=-1, keepdims=True)


def aligned_sq_distances(Pc: np.ndarray, train_t: np.ndarray, train_sq: np.ndarray):
    """Summed squared distances after the best rotation, and those rotations.

    ``Pc``: (b, v, 3) centred predictions; ``train_t``: centred training meshes as
    (n * 3, v) rows shared by the batch, or (b, n * 3, v) per frame; ``train_sq``:
    their squared norms (n,) or (b, n). Kabsch: the rotation maximising
    ``sum_v p_v . R n_v`` is the proper polar factor of ``H = sum_v p_v n_v^T`` (what
    ``rigid_align`` finds by SVD), and the distance follows without moving vertices.
    """
    n_b = len(Pc)
    P = Pc.astype(train_t.dtype, copy=False)  # a GEMM in the training meshes' precision
    if train_t.ndim == 2:
        n = len(train_t) // 3
        H = train_t @ P.transpose(1, 0, 2).reshape(P.shape[1], n_b * 3)
        H = H.reshape(n, 3, n_b, 3).transpose(2, 0, 3, 1)  # (b, n, 3_p, 3_n)
    else:
        n = train_t.shape[1] // 3
        H = (train_t @ P).reshape(n_b, n, 3, 3).swapaxes(-1, -2)
    H = H.astype(np.float64, copy=False)
    R = polar_rotation(H)
    fit = np.einsum("bnij,bnij->bn", R, H)
    sq = train_sq + np.einsum("bvi,bvi->b", Pc, Pc)[:, None] - 2 * fit
    return sq, R
