"""Example-based part correction (paper sec. 6.1; METHOD.md step 5.2).

A part mesh decoded from a regressed PCA code is usually a little shrunk and locally
magnified: PCA and regression average shapes. The correction replaces the prediction's
*local shape* by that of real training meshes of the same subject while keeping its
*pose*:

1. The ``n_neighbors`` training meshes of the part nearest to the prediction by RMS
   vertex-to-vertex distance after rigid alignment (the neighbour's best rotation and
   translation onto the prediction, Kabsch; see :meth:`PartCorrector.kneighbors`).
2. Weights falling with distance (:func:`neighbor_weights`).
3. Per triangle, the deformation gradient ``F`` from each neighbour to the prediction and
   its polar decomposition ``F = R S``; the neighbour's triangles are turned by ``R``
   only (its own edge lengths and angles are kept, the prediction's stretch ``S`` is
   dropped).
4. Vertices rebuilt from those per-triangle maps by a Poisson solve on the part template
   (cotangent Laplacian, factorised once in ``fit``;
   :class:`~sklmotion.reconstruct.poisson.PoissonSolver`), the rebuilt meshes blended by
   the weights. The solve is linear with a fixed matrix, so blending the neighbours'
   target gradients and solving once is *exactly* the blend of the separately rebuilt
   meshes; that is what is done (one solve instead of ``n_neighbors``).
5. Placed onto the prediction: centroid matched, then (``placement="rigid"``, default)
   the rotation about it that best matches the prediction (Kabsch).

Triangles that are degenerate in the prediction (area below ``degenerate_tol`` times the
template's) or flipped relative to a neighbour (``det F <= 0``) have no meaningful
rotation; theirs is replaced by the neighbour's global rigid rotation onto the prediction,
and one warning with the count is emitted per :meth:`PartCorrector.correct` call.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.reconstruct.poisson import PoissonSolver, _inverse_3x3, triangle_frames
from sklmotion.reconstruct.polar import polar_rotation

__all__ = ["PartCorrector", "neighbor_weights", "DegenerateTriangleWarning"]

_WEIGHTINGS = ("inverse", "gaussian", "uniform")
_PLACEMENTS = ("rigid", "centroid")


class DegenerateTriangleWarning(UserWarning):
    """Degenerate or flipped triangles were regularised during a correction."""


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
        raise ValueError(f"weighting must be one of {_WEIGHTINGS}; got {weighting!r}")
    return w / w.sum(axis=-1, keepdims=True)


def _as_frames(X, n_vertices: int | None, what: str) -> np.ndarray:
    A = np.asarray(X, dtype=float)
    if A.ndim == 2 and n_vertices is not None and A.shape == (n_vertices, 3):
        A = A[None]
    elif A.ndim == 2:
        if A.shape[1] % 3:
            raise ValueError(
                f"{what} must be (n_frames, n_vertices, 3) or flattened (n_frames, "
                f"3 * n_vertices); got shape {A.shape}"
            )
        A = A.reshape(len(A), -1, 3)
    if A.ndim != 3 or A.shape[2] != 3:
        raise ValueError(
            f"{what} must be (n_frames, n_vertices, 3) or flattened (n_frames, "
            f"3 * n_vertices); got shape {np.shape(X)}"
        )
    if n_vertices is not None and A.shape[1] != n_vertices:
        raise ValueError(f"{what} has {A.shape[1]} vertices per frame; expected {n_vertices}")
    bad = ~np.isfinite(A).all(axis=(1, 2))
    if bad.any():
        raise ValueError(
            f"{what} contains NaN or infinite values (frame {int(np.flatnonzero(bad)[0])})"
        )
    return A


class PartCorrector(BaseEstimator):
    """Example-based correction of predicted meshes of one body part.

    Fit once per part on the target subject's training meshes of that part (in part
    coordinates); then :meth:`correct` batches of predicted part meshes.

    Parameters
    ----------
    n_neighbors : int, default=3
        Number of nearest training meshes blended (the paper's M).
    weighting : {"inverse", "gaussian", "uniform"}, default="inverse"
        How blend weights fall with distance (see :func:`neighbor_weights`).
    align : bool, default=True
        Measure neighbour distances after rigidly aligning each training mesh to the
        prediction (otherwise plain vertex-to-vertex distance in part coordinates).
    placement : {"rigid", "centroid"}, default="rigid"
        How the rebuilt mesh is placed onto the prediction: centroid matched, plus the
        best rotation about it for ``"rigid"``.
    degenerate_tol : float, default=1e-6
        A predicted triangle with area below this fraction of its template area counts
        as degenerate.
    warn_degenerate : bool, default=True
        Warn (once per :meth:`correct` call, with the count) when triangles were
        regularised. Set False to collect the count with ``return_n_degenerate``.
    batch_size : int, default=64
        Frames processed together (memory ~ batch_size * n_neighbors * n_faces * 1 kB).
    name : str, optional
        Part name used in messages.

    Attributes
    ----------
    training_vertices_ : ndarray of shape (n_train, n_vertices, 3)
    faces_ : ndarray of shape (n_faces, 3)
    reference_vertices_ : ndarray of shape (n_vertices, 3)
        The template geometry of the Poisson system.
    solver_ : PoissonSolver
    n_vertices_ : int

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> m = trimesh.creation.icosphere(1)
    >>> V, F = np.asarray(m.vertices), np.asarray(m.faces)
    >>> train = np.stack([V * [1.0, 1.0, 1.0 + 0.1 * i] for i in range(5)])
    >>> pc = PartCorrector(n_neighbors=3).fit(train, F)
    >>> pred = 0.9 * train[2]                  # a shrunk prediction
    >>> out = pc.correct(pred)
    >>> out.shape
    (1, 42, 3)
    >>> lengths = lambda X: np.linalg.norm(X[F[:, 1]] - X[F[:, 0]], axis=1)
    >>> err = lambda X: np.abs(lengths(X) / lengths(train[2]) - 1).mean()
    >>> bool(err(out[0]) < 0.5 * err(pred))    # edge lengths brought back
    True
    """

    def __init__(self, n_neighbors: int = 3, weighting: str = "inverse", align: bool = True,
                 placement: str = "rigid", degenerate_tol: float = 1e-6,
                 warn_degenerate: bool = True, batch_size: int = 64, name: str | None = None):
        self.n_neighbors = n_neighbors
        self.weighting = weighting
        self.align = align
        self.placement = placement
        self.degenerate_tol = degenerate_tol
        self.warn_degenerate = warn_degenerate
        self.batch_size = batch_size
        self.name = name

    @property
    def _label(self) -> str:
        return f"part {self.name!r}" if self.name else "part"

    def _check_params(self, n_train: int) -> None:
        if not (isinstance(self.n_neighbors, (int, np.integer)) and self.n_neighbors >= 1):
            raise ValueError(f"n_neighbors must be a positive int; got {self.n_neighbors!r}")
        if self.n_neighbors > n_train:
            raise ValueError(
                f"n_neighbors={self.n_neighbors} exceeds the {n_train} training meshes of "
                f"{self._label}"
            )
        if self.weighting not in _WEIGHTINGS:
            raise ValueError(f"weighting must be one of {_WEIGHTINGS}; got {self.weighting!r}")
        if self.placement not in _PLACEMENTS:
            raise ValueError(f"placement must be one of {_PLACEMENTS}; got {self.placement!r}")
        if not (0 <= self.degenerate_tol < 1):
            raise ValueError(f"degenerate_tol must lie in [0, 1); got {self.degenerate_tol!r}")
        if not (isinstance(self.batch_size, (int, np.integer)) and self.batch_size >= 1):
            raise ValueError(f"batch_size must be a positive int; got {self.batch_size!r}")

    def fit(self, X, faces, reference=None) -> PartCorrector:
        """Store the training meshes and factorise the part's Poisson system.

        Parameters
        ----------
        X : array-like of shape (n_train, n_vertices, 3) or (n_train, 3 * n_vertices)
            The target subject's training meshes of this part, in part coordinates.
        faces : array-like of shape (n_faces, 3)
            The part's triangles (local vertex indices).
        reference : array-like of shape (n_vertices, 3), optional
            Template geometry for the Poisson system (cotangent weights, areas). Default:
            the training mesh nearest to the training mean.

        Returns
        -------
        self
        """
        train = _as_frames(X, None, f"training meshes of {self._label}")
        self._check_params(len(train))
        F = np.asarray(faces)
        if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer):
            raise ValueError(f"faces must be an integer array (n_faces, 3); got {F.shape}")
        n_v = train.shape[1]
        if F.min() < 0 or F.max() >= n_v:
            raise ValueError(f"faces of {self._label} index vertices outside [0, {n_v})")
        if reference is None:
            mean = train.mean(axis=0)
            ref = train[np.argmin(((train - mean) ** 2).sum(axis=(1, 2)))]
        else:
            ref = _as_frames(reference, n_v, f"reference of {self._label}")[0]
        try:
            solver = PoissonSolver(ref, F).factorize()
        except ValueError as exc:
            raise ValueError(f"{self._label}: cannot build the Poisson system: {exc}") from exc
        ref_frames = triangle_frames(ref, F)
        ref_inv, _ = _inverse_3x3(ref_frames)
        self.training_vertices_ = train
        self.faces_ = F.astype(np.int64)
        self.reference_vertices_ = ref
        self.solver_ = solver
        self.n_vertices_ = n_v
        self._ref_inv = ref_inv
        self._scale = float(np.linalg.norm(np.ptp(ref, axis=0)))
        self._ref_double_area = np.einsum("fi,fi->f", ref_frames[..., 2], ref_frames[..., 2])
        self._train_centroids = train.mean(axis=1)
        centred = train - self._train_centroids[:, None]
        self._train_sqnorm = np.einsum("tvi,tvi->t", centred, centred)
        # (n_train * 3, n_vertices): one GEMM gives every cross-covariance for a batch
        self._train_centred_t = np.ascontiguousarray(centred.transpose(0, 2, 1)).reshape(
            -1, n_v)
        self._train_flat = train.reshape(len(train), -1)
        return self

    # ------------------------------------------------------------------------------------
    def kneighbors(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Nearest training meshes of each predicted mesh.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_vertices, 3) or (n_frames, 3 * n_vertices)

        Returns
        -------
        distances : ndarray of shape (n_frames, n_neighbors)
            RMS vertex distance (after rigid alignment when ``align``), ascending.
        indices : ndarray of shape (n_frames, n_neighbors)
            Indices into the training meshes.
        """
        check_is_fitted(self, "solver_")
        P = _as_frames(X, self.n_vertices_, f"predicted meshes of {self._label}")
        d, idx, _, _ = self._kneighbors(P)
        return d, idx

    def _kneighbors(self, P: np.ndarray):
        """Distances, indices and the neighbours' rigid maps (R, t) onto the prediction."""
        n_b, n_v = P.shape[:2]
        k = self.n_neighbors
        n_t = len(self.training_vertices_)
        if self.align:
            cp = P.mean(axis=1)
            Pc = P - cp[:, None]
            # H[b, t] = sum_v n_tv p_bv^T: (n_t * 3, n_v) @ (n_v, n_b * 3)
            H = self._train_centred_t @ Pc.transpose(1, 0, 2).reshape(n_v, n_b * 3)
            H = H.reshape(n_t, 3, n_b, 3).transpose(2, 0, 3, 1)  # (b, t, 3_p, 3_n)
            # max over rotations of trace(R^T H) is attained by H's proper polar factor
            R = polar_rotation(H)
            fit = np.einsum("btij,btij->bt", R, H)
            sq = self._train_sqnorm[None] + np.einsum("bvi,bvi->b", Pc, Pc)[:, None] - 2 * fit
        else:
            Pf = P.reshape(n_b, -1)
            sq = ((self._train_flat ** 2).sum(axis=1)[None] + (Pf ** 2).sum(axis=1)[:, None]
                  - 2 * Pf @ self._train_flat.T)
        if k < n_t:
            cand = np.argpartition(sq, k - 1, axis=1)[:, :k]
        else:
            cand = np.broadcast_to(np.arange(n_t), (n_b, n_t))
        # exact distances of the candidates (no cancellation), and their rigid maps
        N = self.training_vertices_[cand]  # (b, k, v, 3)
        Pk = np.broadcast_to(P[:, None], N.shape)
        if self.align:
            Rk, tk = rigid_align(N.reshape(-1, n_v, 3), Pk.reshape(-1, n_v, 3))
            moved = apply_rigid(N.reshape(-1, n_v, 3), Rk, tk).reshape(N.shape)
        else:
            Rk = np.broadcast_to(np.eye(3), (n_b * k, 3, 3))
            tk = np.zeros((n_b * k, 3))
            moved = N
        d = np.sqrt(np.mean(np.sum((moved - Pk) ** 2, axis=-1), axis=-1))
        order = np.argsort(d, axis=1, kind="stable")
        take = np.take_along_axis
        Rk = Rk.reshape(n_b, k, 3, 3)
        tk = tk.reshape(n_b, k, 3)
        return (take(d, order, 1), take(cand, order, 1),
                take(Rk, order[..., None, None], 1), take(tk, order[..., None], 1))

    # ------------------------------------------------------------------------------------
    def correct(self, X, return_n_degenerate: bool = False):
        """Correct predicted part meshes.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_vertices, 3) or (n_frames, 3 * n_vertices)
            Predicted meshes of this part (a single ``(n_vertices, 3)`` mesh is one
            frame), in part coordinates.
        return_n_degenerate : bool, default=False
            Also return the number of (frame, triangle) pairs that were regularised.

        Returns
        -------
        corrected : ndarray of shape (n_frames, n_vertices, 3)
            Always finite.
        n_degenerate : int
            Only if ``return_n_degenerate``.
        """
        check_is_fitted(self, "solver_")
        P = _as_frames(X, self.n_vertices_, f"predicted meshes of {self._label}")
        out = np.empty_like(P)
        n_bad = 0
        for start in range(0, len(P), self.batch_size):
            sl = slice(start, start + self.batch_size)
            out[sl], bad = self._correct_batch(P[sl])
            n_bad += bad
        if n_bad and self.warn_degenerate:
            warnings.warn(
                f"{self._label}: {n_bad} predicted triangle(s) over {len(P)} frame(s) were "
                "degenerate (near-zero area) or flipped relative to their training "
                "neighbours; their rotation was replaced by the neighbour's rigid rotation",
                DegenerateTriangleWarning,
                stacklevel=2,
            )
        return (out, n_bad) if return_n_degenerate else out

    def _correct_batch(self, P: np.ndarray) -> tuple[np.ndarray, int]:
        d, idx, R_rigid, _ = self._kneighbors(P)
        w = neighbor_weights(d, self.weighting, eps=1e-12 * self._scale)  # (b, k)

        F = self.faces_
        E_P = triangle_frames(P, F)  # (b, f, 3, 3)
        E_N = triangle_frames(self.training_vertices_[idx], F)  # (b, k, f, 3, 3)
        inv_N, det_N = _inverse_3x3(E_N)
        D = E_P[:, None] @ inv_N  # neighbour -> prediction, per triangle

        rot = polar_rotation(D)
        tol = self.degenerate_tol * self._ref_double_area
        area_P = np.einsum("bfi,bfi->bf", E_P[..., 2], E_P[..., 2])  # = 2 * area
        area_N = np.einsum("bkfi,bkfi->bkf", E_N[..., 2], E_N[..., 2])
        a, b_, c = D[..., 0], D[..., 1], D[..., 2]
        det_D = np.einsum("...i,...i->...", a, np.cross(b_, c))
        bad = (~(area_P > tol))[:, None] | ~(area_N > tol) | ~(det_D > 0) | (det_N == 0)
        if bad.any():
            fallback = np.broadcast_to(R_rigid[:, :, None], rot.shape)
            rot = np.where(bad[..., None, None], fallback, rot)
        # blended target: sum_k w_k R_k E_Nk, then relative to the template frames
        M = np.einsum("bk,bkfil->bfil", w, rot @ E_N)
        J = M @ self._ref_inv
        X = self.solver_.solve(J, centroid=P.mean(axis=1))
        if self.placement == "rigid":
            R, t = rigid_align(X, P)
            X = apply_rigid(X, R, t)
        return X, int(bad.any(axis=1).sum())
