"""Example-based part correction (paper sec. 6.1).

A part mesh decoded from a regressed PCA code is usually a little shrunk and locally
magnified: PCA and regression average shapes. The correction replaces the prediction's
*local shape* by that of real training meshes of the same subject while keeping its
*pose*:

1. The ``n_neighbors`` training meshes of the part nearest to the prediction by RMS
   vertex-to-vertex distance after rigid alignment (each neighbour's best rotation and
   translation onto the prediction, Kabsch; see :meth:`PartCorrector.kneighbors`). All
   training meshes are screened on a subsample of at most 256 vertices, the best
   ``max(4 n_neighbors, n_neighbors + 8)`` are then ranked on every vertex.
2. Weights falling with distance (:func:`neighbor_weights`; inverse distance by
   default).
3. Per triangle, the deformation gradient ``D`` from each neighbour to the prediction
   (fourth vertex along the normal, as in
   :func:`~sklmotion.reconstruct.poisson.deformation_gradients`) and its polar
   decomposition ``D = R S``; the neighbour's triangles are turned by ``R`` only (its
   own edge lengths and angles are kept, the prediction's stretch ``S`` is dropped).
   ``R`` is computed in closed form: in the two triangles' local orthonormal frames
   ``D`` is block diagonal (a 2 x 2 in-plane map and a positive normal scale), so ``R``
   is the frames' change times a 2-D polar rotation
   (:meth:`PartCorrector.triangle_rotations` returns the 3 x 3 matrices; the tests
   check them against ``scipy.linalg.polar``; the arithmetic is in the private
   ``_triangle_rotations`` module).
4. Vertices rebuilt from the turned edges by a Poisson solve on the part template
   (cotangent Laplacian, factorised once in ``fit``;
   :class:`~sklmotion.reconstruct.poisson.PoissonSolver`), the rebuilt meshes blended by
   the weights. The solve is linear with a fixed matrix and a linear translation gauge,
   so blending the neighbours' target edges and solving once is *exactly* the blend of
   the separately rebuilt meshes; that is what is done (one solve instead of
   ``n_neighbors``; all frames of a batch share one back substitution).
5. Placed onto the prediction: centroid matched, then (``placement="rigid"``, default)
   the rotation about it that best matches the prediction (Kabsch). With ``fixed``
   vertices (:meth:`PartCorrector.fit`) these keep the prediction's positions instead
   (Dirichlet condition of the Poisson solve) and place the rebuilt mesh.

Two options the paper does not have (both off by default):

- ``fixed`` vertices, e.g. the part's overlap bands. Stitching aligns a child to its
  parent by Procrustes on their shared band, so any change of a band's shape tilts the
  whole limb (the band error grows about linearly along the limb). On novel motions the
  neighbours' band shapes are further from the truth than the prediction's, and
  correcting the bands made the whole-body error worse; keeping them as predicted
  leaves the child's placement exactly that of the raw output.
- ``prediction_weight`` ``beta``: the prediction's own edges take part in the blend with
  weight ``beta`` (the neighbours share ``1 - beta``). The solve is linear, so this is
  exactly ``beta * prediction + (1 - beta) * correction`` when both are placed alike. It
  is meant for poses far from the training meshes, whose local shape the neighbours
  reproduce less well than the regression does (see ``examples/correction_study.py``).

Robustness: a predicted triangle that is degenerate (area below ``degenerate_tol`` times
its template area) or folded over (its normal opposes the area-weighted normals of the
triangles sharing its vertices, where on the template it does not: the sides of a sharp
tip pass that test at rest) where the neighbour's triangle is not folded alike, and a
degenerate neighbour triangle, have no meaningful rotation; there the neighbour's global
rigid rotation onto the prediction is used. A crease that the training meshes share
(skinned captures fold where the thighs or the buttocks press together) keeps its
per-triangle rotation and is not counted. One
:class:`DegenerateTriangleWarning` with the count is emitted per
:meth:`PartCorrector.correct` call. The Poisson matrix comes from the template, so a bad
prediction can never make the solve singular; the output is always finite.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from sklmotion._mesh import face_adjacency
from sklmotion._validation import Bool, Interval, Options, check_params
from sklmotion._warnings import user_stacklevel
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.reconstruct._neighbours import (
    WEIGHTINGS,
    aligned_sq_distances,
    neighbor_weights,
    screen_subsample,
    spread_subset,
)
from sklmotion.reconstruct._triangle_rotations import edges_soa, in_plane_rotation, local_frames
from sklmotion.reconstruct.poisson import PoissonSolver, triangle_frames

__all__ = ["PartCorrector", "neighbor_weights", "spread_subset", "DegenerateTriangleWarning",
           "degenerate_triangles_message"]

_PLACEMENTS = ("rigid", "centroid")


class DegenerateTriangleWarning(UserWarning):
    """Degenerate or flipped triangles were regularised during a correction."""


def degenerate_triangles_message(counts: dict, n_frames: int) -> str:
    """The text of a :class:`DegenerateTriangleWarning`: ``counts`` maps each part's label
    to ``(regularised (frame, triangle) pairs, its triangles)`` over ``n_frames`` frames;
    one message for all the parts of a motion."""
    def share(n_bad, n_faces):
        return f"{100 * n_bad / max(n_frames * n_faces, 1):.2g}% of its {n_faces} triangles"

    what = "were degenerate (near-zero area) or flipped relative to their training neighbours"
    then = "their rotation was replaced by the neighbour's rigid rotation"
    if len(counts) == 1:
        (label, (n_bad, n_faces)), = counts.items()
        return (f"{label}: {n_bad} predicted triangle(s) over {n_frames} frame(s) "
                f"({share(n_bad, n_faces)} in those frames) {what}; {then}")
    per_part = ", ".join(f"{label} {n_bad} ({share(n_bad, n_faces)})"
                         for label, (n_bad, n_faces) in counts.items())
    total = sum(n_bad for n_bad, _ in counts.values())
    return (f"{total} predicted triangle(s) over {n_frames} frame(s) {what}, per part in "
            f"those frames: {per_part}; {then}")


def _face_cross(V: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Un-normalised triangle normals ``e1 x e2`` of meshes ``(b, n_vertices, 3)``, as
    ``(b, 3, n_faces)`` (the layout of :meth:`PartCorrector._folded`)."""
    return np.cross(V[:, faces[:, 1]] - V[:, faces[:, 0]],
                    V[:, faces[:, 2]] - V[:, faces[:, 0]]).transpose(0, 2, 1)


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
    prediction_weight : float, default=0.0
        Weight ``beta`` in [0, 1) of the prediction's own triangle edges in the blend
        (the neighbours share ``1 - beta``); 0 is the paper. Triangles regularised as
        degenerate or folded do not use the prediction's edges.
    max_training_meshes : int or None, default=1000
        At most this many training meshes are kept as neighbours: when there are more, a
        spread subset (greedy farthest point: each next mesh the one farthest from those
        kept, on the screening vertices), so the near-duplicate frames of long captures
        go first (memory and model files stop growing with the capture's length). None:
        all. On two realistic pairs (431-690 training frames) a cap of 200 changed the
        transfers' shape error by 0.02% on average (at most 0.9%).
    batch_size : int, default=8
        Frames processed together (vectorised; memory about
        ``batch_size * n_neighbors * n_faces * 0.5 kB``). 4-16 is fastest; larger
        batches leave the CPU cache.
    name : str, optional
        Part name used in messages.

    Attributes
    ----------
    training_vertices_ : ndarray of shape (n_kept, n_vertices, 3)
        The training meshes kept as neighbours (``max_training_meshes``), in single
        precision (half the memory of the model's largest array; a model saved with
        double precision keeps it).
    training_indices_ : ndarray of int of shape (n_kept,)
        Which of the given training meshes they are.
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
                 warn_degenerate: bool = True, prediction_weight: float = 0.0,
                 max_training_meshes: int | None = 1000, batch_size: int = 8,
                 name: str | None = None):
        self.n_neighbors = n_neighbors
        self.weighting = weighting
        self.align = align
        self.placement = placement
        self.degenerate_tol = degenerate_tol
        self.warn_degenerate = warn_degenerate
        self.prediction_weight = prediction_weight
        self.max_training_meshes = max_training_meshes
        self.batch_size = batch_size
        self.name = name

    @property
    def _label(self) -> str:
        return f"part {self.name!r}" if self.name else "part"

    _param_rules = {
        "n_neighbors": [Interval(numbers.Integral, 1)],
        "weighting": [Options(*WEIGHTINGS)],
        "align": [Bool()],
        "placement": [Options(*_PLACEMENTS)],
        "degenerate_tol": [Interval(numbers.Real, 0, 1, closed="left")],
        "warn_degenerate": [Bool()],
        "prediction_weight": [Interval(numbers.Real, 0, 1, closed="left")],
        "max_training_meshes": [None, Interval(numbers.Integral, 1)],
        "batch_size": [Interval(numbers.Integral, 1)],
    }

    def _check_params(self, n_train: int) -> None:
        check_params(self)
        if self.n_neighbors > n_train:
            raise ValueError(
                f"n_neighbors={self.n_neighbors} exceeds the {n_train} training meshes of "
                f"{self._label}"
            )
        if self.max_training_meshes is not None and self.max_training_meshes < \
                self.n_neighbors:
            raise ValueError(f"max_training_meshes={self.max_training_meshes} keeps fewer "
                             f"meshes than n_neighbors={self.n_neighbors} blends")

    def fit(self, X, faces, reference=None, fixed=None) -> PartCorrector:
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
        fixed : array-like of int, optional
            Local vertex indices kept at the prediction's positions by every correction
            (Dirichlet vertices of the Poisson solve, e.g. the part's overlap bands); the
            rebuilt mesh is then placed by them rather than by ``placement``.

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
        fixed_idx = self._check_fixed(fixed, n_v)
        keep = np.arange(len(train))
        if self.max_training_meshes is not None and len(train) > self.max_training_meshes:
            keep = spread_subset(train, self.max_training_meshes)
            train = train[keep]
        try:
            solver = PoissonSolver(ref, F, fixed=fixed_idx).factorize()
        except ValueError as exc:
            raise ValueError(f"{self._label}: cannot build the Poisson system: {exc}") from exc
        # single precision: half the memory and model file of the largest array a
        # transfer model holds (7 significant digits, a micrometre on a body)
        self.training_vertices_ = np.ascontiguousarray(train, dtype=np.float32)
        self.training_indices_ = keep
        self.faces_ = F.astype(np.int64)
        self.reference_vertices_ = np.ascontiguousarray(ref)
        self.solver_ = solver
        self.fixed_ = fixed_idx
        self.n_vertices_ = n_v
        self._build_caches()
        return self

    # Everything _build_caches derives from the fitted attributes: left out of pickles and
    # skops files (about half of a model file) and rebuilt, identically, on load.
    _CACHES = ("_scale", "_ref_double_area", "_train_centroids", "_train_sqnorm",
               "_train_centred_t", "_screen_vertices", "_screen_centred_t", "_screen_sqnorm",
               "_face_adjacency", "_folded_at_rest", "_folded_train")

    def _build_caches(self) -> None:
        """Arrays derived from the training meshes and the template, for fast queries."""
        train, ref, F, n_v = (self.training_vertices_, self.reference_vertices_, self.faces_,
                              self.n_vertices_)
        ref_frames = triangle_frames(ref, F)
        self._scale = float(np.linalg.norm(np.ptp(ref, axis=0)))
        self._ref_double_area = np.einsum("fi,fi->f", ref_frames[..., 2], ref_frames[..., 2])
        self._train_centroids = train.mean(axis=1, dtype=np.float64)
        centred = train - self._train_centroids[:, None]
        self._train_sqnorm = np.einsum("tvi,tvi->t", centred, centred)
        # (n_train * 3, n_vertices): one GEMM gives every cross-covariance for a batch
        # (stored as the training meshes are: the cast is exact for them)
        self._train_centred_t = np.ascontiguousarray(
            centred.transpose(0, 2, 1), dtype=train.dtype).reshape(-1, n_v)
        sub = screen_subsample(n_v)
        sub_c = train[:, sub] - train[:, sub].mean(axis=1, keepdims=True, dtype=np.float64)
        self._screen_vertices = sub
        self._screen_centred_t = np.ascontiguousarray(
            sub_c.transpose(0, 2, 1), dtype=train.dtype).reshape(-1, len(sub))
        self._screen_sqnorm = np.einsum("tvi,tvi->t", sub_c, sub_c)
        # faces sharing a vertex (weighted by the count), self excluded: fold detection
        self._face_adjacency = face_adjacency(F, shared="vertex", n_vertices=n_v)
        # a triangle folded by that test on the template itself (the sides of a sharp
        # tip, a valence-3 vertex) is the mesh's shape, not a failed prediction
        self._folded_at_rest = self._folded(_face_cross(ref[None], F))[0]
        # the same test on every training mesh (64 at a time: their normals are floats)
        self._folded_train = np.concatenate([
            self._folded(_face_cross(b, F))
            for b in np.array_split(train, max(1, len(train) // 64))])

    def __getstate__(self) -> dict:
        state = dict(super().__getstate__())
        for name in self._CACHES:
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        if "training_vertices_" in state and any(n not in state for n in self._CACHES):
            self._build_caches()

    def _check_fixed(self, fixed, n_v: int) -> np.ndarray:
        if fixed is None:
            return np.zeros(0, np.int64)
        idx = np.asarray(fixed)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise ValueError(f"fixed vertices of {self._label} must be a 1-D integer array")
        if idx.size and (idx.min() < 0 or idx.max() >= n_v):
            raise ValueError(f"fixed vertices of {self._label} must lie in [0, {n_v})")
        if len(np.unique(idx)) != len(idx):
            raise ValueError(f"fixed vertices of {self._label} contain duplicates")
        return idx.astype(np.int64)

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
        cp = P.mean(axis=1)
        Pc = P - cp[:, None]
        if self.align:
            # screen all training meshes on a vertex subsample, then rank a shortlist on
            # every vertex (exact when the part has at most _SCREEN_VERTICES vertices)
            sub = self._screen_vertices
            n_c = n_t if len(sub) == n_v else min(n_t, max(4 * k, k + 8))
            if n_c < n_t:
                sq = aligned_sq_distances(Pc[:, sub], self._screen_centred_t,
                                                self._screen_sqnorm)[0]
                cand = np.argpartition(sq, n_c - 1, axis=1)[:, :n_c]
                rows = (3 * cand[..., None] + np.arange(3)).reshape(n_b, -1)  # (b, n_c * 3)
                sq, R_c = aligned_sq_distances(
                    Pc, self._train_centred_t[rows], self._train_sqnorm[cand])
            else:
                cand = np.broadcast_to(np.arange(n_t), (n_b, n_t))
                sq, R_c = aligned_sq_distances(Pc, self._train_centred_t,
                                                     self._train_sqnorm)
            best = np.argpartition(sq, k - 1, axis=1)[:, :k] if k < n_c else \
                np.broadcast_to(np.arange(n_c), (n_b, n_c))
            R_all = np.take_along_axis(R_c, best[..., None, None], axis=1)
            cand = np.take_along_axis(cand, best, axis=1)
        else:
            Pf = P.reshape(n_b, -1)
            Tf = self.training_vertices_.reshape(n_t, -1)
            sq = (Tf ** 2).sum(axis=1)[None] + (Pf ** 2).sum(axis=1)[:, None] - 2 * Pf @ Tf.T
            cand = np.argpartition(sq, k - 1, axis=1)[:, :k] if k < n_t else \
                np.broadcast_to(np.arange(n_t), (n_b, n_t))
        # exact distances of the candidates (the formula above cancels near zero)
        cn = self._train_centroids[cand]  # (b, k, 3)
        if self.align:
            Rk = R_all
            tk = cp[:, None] - np.einsum("bkij,bkj->bki", Rk, cn)
            moved = (self.training_vertices_[cand] - cn[:, :, None]) @ np.swapaxes(Rk, -1, -2)
            resid = moved - Pc[:, None]
        else:
            Rk = np.broadcast_to(np.eye(3), (n_b, k, 3, 3))
            tk = np.zeros((n_b, k, 3))
            resid = self.training_vertices_[cand] - P[:, None]
        d = np.sqrt(np.einsum("bkvi,bkvi->bk", resid, resid) / n_v)
        order = np.argsort(d, axis=1, kind="stable")
        take = np.take_along_axis
        return (take(d, order, 1), take(cand, order, 1),
                take(Rk, order[..., None, None], 1), take(tk, order[..., None], 1))

    # ------------------------------------------------------------------------------------
    def correct(self, X, return_n_degenerate: bool = False, warn: bool | None = None):
        """Correct predicted part meshes.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_vertices, 3) or (n_frames, 3 * n_vertices)
            Predicted meshes of this part (a single ``(n_vertices, 3)`` mesh is one
            frame), in part coordinates.
        return_n_degenerate : bool, default=False
            Also return the number of (frame, triangle) pairs that were regularised.
        warn : bool or None, default=None
            Whether to warn about regularised triangles in this call; None follows
            ``warn_degenerate``. A caller correcting one motion in several calls passes
            False and warns once with the summed count
            (:meth:`warn_degenerate_triangles`).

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
        if n_bad and (self.warn_degenerate if warn is None else warn):
            self.warn_degenerate_triangles(n_bad, len(P))
        return (out, n_bad) if return_n_degenerate else out

    def warn_degenerate_triangles(self, n_bad: int, n_frames: int):
        """Issue the :class:`DegenerateTriangleWarning` of ``n_bad`` regularised
        (frame, triangle) pairs over ``n_frames`` frames of this part (naming the
        caller's line outside sklmotion)."""
        warnings.warn(degenerate_triangles_message({self._label: (n_bad, len(self.faces_))},
                                                   n_frames),
                      DegenerateTriangleWarning, stacklevel=user_stacklevel())

    def _correct_batch(self, P: np.ndarray) -> tuple[np.ndarray, int]:
        n_b = len(P)
        d, idx, R_rigid, _ = self._kneighbors(P)
        w = neighbor_weights(d, self.weighting, eps=1e-12 * self._scale)  # (b, k)
        # structure of arrays: (..., 3, n_faces), each coordinate contiguous
        pe1, pe2 = edges_soa(np.ascontiguousarray(P.transpose(0, 2, 1)), self.faces_)
        lp = local_frames(pe1, pe2, with_frame=True)
        ne1, ne2 = edges_soa(self._neighbours_soa(idx), self.faces_)  # (b, k, 3, f)
        ln = local_frames(ne1, ne2)
        cos, sin = in_plane_rotation(lp, ln)  # (b, k, f)

        tol = self.degenerate_tol * self._ref_double_area
        # a predicted triangle folded where a neighbour's is not (a crease that the
        # training meshes share, e.g. where skinned thighs touch, keeps its rotation)
        folded_p = self._folded(lp["cross"]) & ~self._folded_at_rest  # (b, f)
        folded_n = self._folded_train[idx]  # (b, k, f)
        flipped = folded_p[:, None] & ~folded_n
        bad_p = ~(lp["double_area"] > tol) | (folded_p & ~folded_n.any(axis=1))
        bad = bad_p[:, None] | flipped | ~(ln["double_area"] > tol)
        beta = float(self.prediction_weight)
        keep = np.where(bad_p, 0.0, beta) if beta else None  # (b, f) prediction's share
        w_f = w[:, :, None] if keep is None else w[:, :, None] * (1.0 - keep[:, None])
        wk = np.where(bad, 0.0, w_f)
        # the neighbour's edges turned by R, in the prediction's local frame (t1, t2):
        # R e1 = l1 (cos, sin);  R e2 = (a2 cos - b2 sin, a2 sin + b2 cos)
        l1, a2, b2 = ln["l1"], ln["a2"], ln["b2"]
        wc, ws = wk * cos, wk * sin
        u1x, u1y = (wc * l1).sum(1), (ws * l1).sum(1)
        u2x, u2y = (wc * a2 - ws * b2).sum(1), (ws * a2 + wc * b2).sum(1)
        t1, t2 = lp["t1"], lp["t2"]  # (b, 3, f)
        target = np.empty((self.faces_.shape[0], 2, n_b, 3))  # the solver's rhs layout
        target[:, 0] = (u1x[:, None] * t1 + u1y[:, None] * t2).transpose(2, 0, 1)
        target[:, 1] = (u2x[:, None] * t1 + u2y[:, None] * t2).transpose(2, 0, 1)
        if keep is not None:  # the prediction's own edges, with their share
            target[:, 0] += (keep[:, None] * pe1).transpose(2, 0, 1)
            target[:, 1] += (keep[:, None] * pe2).transpose(2, 0, 1)
        if bad.any():
            # regularised triangles: the neighbour's edges turned by its rigid rotation
            b_i, k_i, f_i = np.nonzero(bad)
            w_bad = w[b_i, k_i] if keep is None else w[b_i, k_i] * (1.0 - keep[b_i, f_i])
            wr = w_bad[:, None, None] * R_rigid[b_i, k_i]
            target[f_i, 0, b_i] += np.einsum("nij,nj->ni", wr, ne1[b_i, k_i, :, f_i])
            target[f_i, 1, b_i] += np.einsum("nij,nj->ni", wr, ne2[b_i, k_i, :, f_i])
        rhs = self.solver_.edge_divergence @ target.reshape(-1, 3 * n_b)
        if len(self.fixed_):
            return (self.solver_.solve_batch_rhs(rhs, P[:, self.fixed_]),
                    int(bad.any(axis=1).sum()))
        X = self.solver_.solve_batch_rhs(rhs, centroid=P.mean(axis=1))
        if self.placement == "rigid":
            R, t = rigid_align(X, P)
            X = apply_rigid(X, R, t)
        return X, int(bad.any(axis=1).sum())

    def _neighbours_soa(self, idx: np.ndarray) -> np.ndarray:
        """Training meshes ``idx`` (b, k) as (b, k, 3, n_vertices), coordinates contiguous."""
        return np.ascontiguousarray(self.training_vertices_[idx].transpose(0, 1, 3, 2),
                                    dtype=np.float64)

    def _folded(self, cross: np.ndarray) -> np.ndarray:
        """Triangles whose normal opposes the area-weighted normals of their neighbours.

        ``cross``: (..., 3, f) un-normalised normals. Returns (..., f) booleans.
        """
        n_f = cross.shape[-1]
        around = (cross.reshape(-1, n_f) @ self._face_adjacency).reshape(cross.shape)
        return np.einsum("...cf,...cf->...f", cross, around) <= 0

    def triangle_rotations(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Per-triangle rotations from each nearest neighbour to each predicted mesh.

        The rotation factor of the polar decomposition of the deformation gradient
        (:func:`~sklmotion.reconstruct.poisson.deformation_gradients`, from the neighbour
        to the prediction), computed in closed form (see :func:`in_plane_rotation`);
        :meth:`correct` uses it without forming the 3 x 3 matrices.

        Returns
        -------
        rotations : ndarray of shape (n_frames, n_neighbors, n_faces, 3, 3)
        indices : ndarray of shape (n_frames, n_neighbors)
        """
        check_is_fitted(self, "solver_")
        P = _as_frames(X, self.n_vertices_, f"predicted meshes of {self._label}")
        _, idx, _, _ = self._kneighbors(P)
        lp = local_frames(*edges_soa(np.ascontiguousarray(P.transpose(0, 2, 1)),
                                       self.faces_), with_frame=True)
        ln = local_frames(*edges_soa(self._neighbours_soa(idx), self.faces_), with_frame=True)
        cos, sin = in_plane_rotation(lp, ln)
        zero, one = np.zeros_like(cos), np.ones_like(cos)
        rot2 = np.stack([np.stack([cos, -sin, zero], -1), np.stack([sin, cos, zero], -1),
                         np.stack([zero, zero, one], -1)], -2)  # (b, k, f, 3, 3)
        Qp = np.stack([lp["t1"], lp["t2"], lp["normal"]], axis=-1)  # (b, 3, f, 3)
        Qp = Qp.transpose(0, 2, 1, 3)[:, None]
        Qn = np.stack([ln["t1"], ln["t2"], ln["normal"]], axis=-1).transpose(0, 1, 3, 2, 4)
        return Qp @ rot2 @ np.swapaxes(Qn, -1, -2), idx
