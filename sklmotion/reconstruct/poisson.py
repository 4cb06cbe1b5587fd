"""Per-triangle deformation gradients and a factorise-once Poisson solver.

Two pieces of the shape reconstruction (paper sec. 6) rebuild vertex positions from
per-triangle linear maps: the part correction (rotations applied to a neighbour's
triangles) and the stitching merge (gradients from two parts, a Dirichlet curve between
them). Both reduce to

.. math::

    \\min_X \\sum_f a_f \\, \\| \\nabla_f X - J_f \\|_F^2

over the vertex positions ``X`` of one fixed connectivity, where ``\\nabla_f`` is the
(constant) gradient of the piecewise-linear coordinate functions on triangle ``f`` of a
*reference* geometry, ``a_f`` its area and ``J_f`` the wanted 3 x 3 map of that triangle.
The normal equations are the cotangent Laplacian system ``G^T A G X = G^T A J``
(``G^T A G = -L`` with ``L = igl.cotmatrix``): the matrix depends only on the reference
geometry and the fixed vertices, so :class:`PoissonSolver` factorises it once and each
call only forms right-hand sides and back-substitutes.

Conventions
-----------
A deformation gradient ``J_f`` maps the reference triangle's edge vectors to the
deformed ones: ``d_1 - d_0 = J_f (r_1 - r_0)`` and ``d_2 - d_0 = J_f (r_2 - r_0)``.
:func:`deformation_gradients` completes each triangle with a fourth direction along its
normal (Sumner & Popovic 2004, "Deformation transfer for triangle meshes"): the normal
``n = e_1 x e_2`` divided by ``sqrt(|e_1 x e_2|)``, so that the result is full rank and a
similarity (rotation times uniform scale) is recovered exactly, not only its in-plane
part. Only the in-plane part of ``J_f`` enters the Poisson solve (the gradients of a
reference triangle lie in its plane), so the normal convention does not change solutions.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = [
    "triangle_edges",
    "triangle_frames",
    "deformation_gradients",
    "PoissonSolver",
]


def _min_quad_solve(data, B: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``igl.min_quad_with_fixed_solve`` without equality constraints (C-ordered inputs)."""
    import igl

    return igl.min_quad_with_fixed_solve(data, np.ascontiguousarray(B, dtype=float),
                                         np.ascontiguousarray(known, dtype=float),
                                         np.zeros((0, B.shape[1])))


def _as_faces(faces: np.ndarray) -> np.ndarray:
    F = np.asarray(faces)
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer):
        raise ValueError(f"faces must be an integer array of shape (n_faces, 3); got {F.shape}")
    return F.astype(np.int64, copy=False)


def triangle_edges(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Edge vectors ``(v_1 - v_0, v_2 - v_0)`` of every triangle, as rows.

    Parameters
    ----------
    vertices : ndarray of shape (..., n_vertices, 3)
    faces : ndarray of shape (n_faces, 3)

    Returns
    -------
    ndarray of shape (..., n_faces, 2, 3)
        The target format of :meth:`PoissonSolver.solve_edges`.
    """
    V = np.asarray(vertices, dtype=float)
    F = _as_faces(faces)
    v0 = V[..., F[:, 0], :]
    return np.stack([V[..., F[:, 1], :] - v0, V[..., F[:, 2], :] - v0], axis=-2)


def triangle_frames(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-triangle frame ``[e_1, e_2, n]`` as columns (Sumner's fourth-vertex trick).

    Parameters
    ----------
    vertices : ndarray of shape (..., n_vertices, 3)
        One mesh or a batch of meshes with the same faces.
    faces : ndarray of shape (n_faces, 3)

    Returns
    -------
    ndarray of shape (..., n_faces, 3, 3)
        Columns ``e_1 = v_1 - v_0``, ``e_2 = v_2 - v_0`` and
        ``n = (e_1 x e_2) / sqrt(|e_1 x e_2|)`` (zero for a zero-area triangle).
    """
    V = np.asarray(vertices, dtype=float)
    F = _as_faces(faces)
    v0 = V[..., F[:, 0], :]
    e1 = V[..., F[:, 1], :] - v0
    e2 = V[..., F[:, 2], :] - v0
    c = np.cross(e1, e2)
    norm = np.sqrt(np.einsum("...i,...i->...", c, c))
    scale = np.sqrt(norm)
    n = np.divide(c, scale[..., None], out=np.zeros_like(c), where=scale[..., None] > 0)
    return np.stack([e1, e2, n], axis=-1)


def _inverse_3x3(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched inverse by cofactors, and the determinants (inverse is 0 where det = 0)."""
    a, b, c = M[..., :, 0], M[..., :, 1], M[..., :, 2]
    bc, ca, ab = np.cross(b, c), np.cross(c, a), np.cross(a, b)
    det = np.einsum("...i,...i->...", a, bc)
    inv = np.stack([bc, ca, ab], axis=-2)  # rows of adj(M)
    safe = np.where(det != 0, det, 1.0)
    inv = inv / safe[..., None, None]
    inv[det == 0] = 0.0
    return inv, det


def deformation_gradients(
    reference_vertices: np.ndarray, deformed_vertices: np.ndarray, faces: np.ndarray
) -> np.ndarray:
    """Per-triangle deformation gradients from a reference mesh to deformed meshes.

    Parameters
    ----------
    reference_vertices : ndarray of shape (n_vertices, 3) or (..., n_vertices, 3)
    deformed_vertices : ndarray of shape (..., n_vertices, 3)
        Broadcast against ``reference_vertices`` over the leading axes.
    faces : ndarray of shape (n_faces, 3)
        Shared connectivity.

    Returns
    -------
    ndarray of shape (..., n_faces, 3, 3)
        ``J`` with ``J @ [e_1, e_2, n]_ref = [e_1, e_2, n]_def`` per triangle (see
        :func:`triangle_frames`). A zero-area reference triangle raises ``ValueError``.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    >>> A = 2.0 * np.eye(3)
    >>> J = deformation_gradients(V, V @ A.T + 1.0, F)
    >>> bool(np.allclose(J, A))
    True
    """
    F = _as_faces(faces)
    ref = triangle_frames(reference_vertices, F)
    inv, det = _inverse_3x3(ref)
    if np.any(det == 0):
        bad = np.flatnonzero((det == 0).reshape(-1, len(F)).any(axis=0))
        raise ValueError(
            f"reference mesh has {bad.size} zero-area triangle(s) (first: face {bad[0]}); "
            "deformation gradients are undefined there"
        )
    return triangle_frames(deformed_vertices, F) @ inv


class PoissonSolver:
    """Rebuild vertex positions from per-triangle target gradients; factorised once.

    Solves ``min_X sum_f a_f |grad_f X - J_f|^2`` (see module docstring) on the
    connectivity ``faces``, with gradients, areas and cotangent weights taken from
    ``vertices`` (the reference geometry), and optional Dirichlet vertices whose
    positions are given per solve.

    Translation: with ``fixed`` vertices the solution is determined by them. Without,
    the Laplacian's null space (translations) is removed by pinning the first vertex,
    and the result is then translated so that its vertex centroid equals ``centroid``
    (default: the reference geometry's centroid).

    The sparse Cholesky factor (libigl's ``min_quad_with_fixed_precompute``; faster to
    build and to back-substitute than ``scipy.sparse.linalg.splu`` on these systems, see
    ``asv_bench/benchmarks/bench_poisson.py``) is built lazily on first use and dropped
    when pickling.

    Parameters
    ----------
    vertices : ndarray of shape (n_vertices, 3)
        Reference geometry; its triangles must have positive area.
    faces : ndarray of shape (n_faces, 3)
    fixed : array-like of int, optional
        Dirichlet vertex indices. Every connected component must contain one, or, with
        no fixed vertices, the mesh must be connected.

    Attributes
    ----------
    n_vertices, n_faces : int
    fixed : ndarray of int
        The Dirichlet vertices (empty when none).
    free : ndarray of int
        The other vertices.
    laplacian : scipy.sparse.csr_matrix of shape (n_vertices, n_vertices)
        ``G^T A G`` (the negated cotangent Laplacian), symmetric positive semidefinite.
    divergence : scipy.sparse.csr_matrix of shape (n_vertices, 3 * n_faces)
        ``G^T A``: maps stacked per-face gradient rows (column ``3 f + d`` holds the
        derivative along axis ``d`` on face ``f``) to the right-hand side.
    edge_divergence : scipy.sparse.csr_matrix of shape (n_vertices, 2 * n_faces)
        Maps stacked target edge vectors (row ``2 f + e`` is edge ``e`` of face ``f``)
        to the same right-hand side (:meth:`edge_rhs`).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> m = trimesh.creation.icosphere(1)
    >>> V, F = np.asarray(m.vertices), np.asarray(m.faces)
    >>> W = V * [1.0, 2.0, 0.5] + 3.0
    >>> solver = PoissonSolver(V, F, fixed=[0])
    >>> X = solver.solve(deformation_gradients(V, W, F), W[[0]])
    >>> bool(np.allclose(X, W))
    True
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, fixed=None):
        import igl

        V = np.ascontiguousarray(vertices, dtype=float)
        F = np.ascontiguousarray(_as_faces(faces))
        if V.ndim != 2 or V.shape[1] != 3:
            raise ValueError(f"vertices must have shape (n_vertices, 3); got {V.shape}")
        if not np.all(np.isfinite(V)):
            raise ValueError("vertices contain NaN or infinite values")
        if F.size and (F.min() < 0 or F.max() >= len(V)):
            raise ValueError(f"faces index vertices outside [0, {len(V)})")
        n_v, n_f = len(V), len(F)
        area = igl.doublearea(V, F) / 2.0
        typical = np.median(area) if n_f else 0.0
        degenerate = np.flatnonzero(~(area > 1e-12 * typical))
        if n_f == 0 or degenerate.size:
            raise ValueError(
                f"reference geometry has {degenerate.size if n_f else 0} zero-area "
                f"triangle(s) of {n_f}; a Poisson system needs a non-degenerate reference"
            )
        fixed_idx = self._check_fixed(fixed, F, n_v)

        G = igl.grad(V, F).tocsr()  # rows: d * n_f + f
        order = (np.arange(3)[None, :] * n_f + np.arange(n_f)[:, None]).ravel()
        G = G[order]  # rows: 3 f + d
        weighted_t = (G.T @ sp.diags(np.repeat(area, 3))).tocsr()
        M = (weighted_t @ G).tocsr()
        M = ((M + M.T) * 0.5).tocsr()

        self.n_vertices = n_v
        self.n_faces = n_f
        self.faces = F
        self.reference_centroid = V.mean(axis=0)
        self._translation_free = fixed_idx.size == 0
        self.fixed = fixed_idx
        # without Dirichlet vertices, vertex 0 is pinned to remove the translation
        self._pin = np.array([0], dtype=np.int64) if self._translation_free else fixed_idx
        free_mask = np.ones(n_v, dtype=bool)
        free_mask[self._pin] = False
        self.free = np.flatnonzero(free_mask)
        self.laplacian = M
        self.divergence = weighted_t
        self.edge_divergence = self._edge_operator(V, F, weighted_t)
        self._factorisation = None

    @staticmethod
    def _edge_operator(V: np.ndarray, F: np.ndarray, divergence: sp.csr_matrix) -> sp.csr_matrix:
        """``G^T A`` composed with "edge images -> gradient": (n_vertices, 2 * n_faces).

        A map ``J`` of reference triangle ``f`` is determined in-plane by the images
        ``E_f = (J e_1, J e_2)`` of its two edges: ``J g = E_f^T (a, b)`` for an in-plane
        ``g = a e_1 + b e_2``, and ``(a, b)`` are the first two rows of the inverse frame.
        """
        n_f = len(F)
        inv, _ = _inverse_3x3(triangle_frames(V, F))
        rows = (3 * np.arange(n_f)[:, None, None] + np.arange(3)[None, None, :])  # 3f + d
        cols = (2 * np.arange(n_f)[:, None, None] + np.arange(2)[None, :, None])  # 2f + e
        rows, cols = np.broadcast_arrays(rows, cols)
        K = sp.csr_matrix((inv[:, :2, :].ravel(), (rows.ravel(), cols.ravel())),
                          shape=(3 * n_f, 2 * n_f))
        return (divergence @ K).tocsr()

    @staticmethod
    def _check_fixed(fixed, F: np.ndarray, n_v: int) -> np.ndarray:
        adj = sp.coo_matrix(
            (np.ones(3 * len(F)), (F.ravel(), np.roll(F, 1, axis=1).ravel())), shape=(n_v, n_v)
        )
        n_comp, labels = connected_components(adj, directed=False)
        if fixed is None or len(fixed) == 0:
            if n_comp > 1:
                raise ValueError(
                    f"mesh has {n_comp} connected components (unreferenced vertices count "
                    "as components); give fixed vertices in each"
                )
            return np.empty(0, dtype=np.int64)
        idx = np.asarray(fixed)
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
            raise ValueError("fixed must be a 1-D array of vertex indices")
        if idx.min() < 0 or idx.max() >= n_v:
            raise ValueError(f"fixed vertex indices must lie in [0, {n_v})")
        if len(np.unique(idx)) != len(idx):
            raise ValueError("fixed vertex indices must be unique")
        missing = np.setdiff1d(np.arange(n_comp), labels[idx])
        if missing.size:
            raise ValueError(
                f"{missing.size} connected component(s) contain no fixed vertex; "
                "their translation would be undetermined"
            )
        return idx.astype(np.int64)

    # -- pickling: the factor is a C++ object, rebuilt lazily -----------------------------
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_factorisation"] = None
        return state

    def _factor(self):
        if self._factorisation is None:
            import igl

            data = igl.min_quad_with_fixed_data()
            no_constraints = sp.csc_matrix((0, self.n_vertices))
            igl.min_quad_with_fixed_precompute(self.laplacian.tocsc(), self._pin,
                                               no_constraints, True, data)
            self._factorisation = data
        return self._factorisation

    def factorize(self) -> PoissonSolver:
        """Build the factor now (otherwise done on the first solve)."""
        self._factor()
        return self

    # -- right-hand sides -----------------------------------------------------------------
    def _per_face_batch(self, values, rows: int, name: str) -> np.ndarray:
        """Validated ``(n_batch, n_faces, rows, 3)`` view of one mesh's or a batch's values."""
        A = np.asarray(values, dtype=float)
        A4 = A[None] if A.ndim == 3 else A
        if A4.ndim != 4 or A4.shape[1:] != (self.n_faces, rows, 3):
            raise ValueError(
                f"{name} must have shape ({self.n_faces}, {rows}, 3) or "
                f"(n_batch, {self.n_faces}, {rows}, 3); got {A.shape}"
            )
        if not np.all(np.isfinite(A4)):
            raise ValueError(f"{name} contain NaN or infinite values")
        return A4

    def rhs(self, gradients: np.ndarray) -> np.ndarray:
        """Right-hand sides ``G^T A J`` for target gradients.

        Parameters
        ----------
        gradients : ndarray of shape (n_faces, 3, 3) or (n_batch, n_faces, 3, 3)

        Returns
        -------
        ndarray of shape (n_vertices, 3) or (n_vertices, 3 * n_batch)
            Column ``3 b + c`` is coordinate ``c`` of batch item ``b``.
        """
        J4 = self._per_face_batch(gradients, 3, "gradients")
        # row 3 f + d, column 3 b + c  <-  J[b, f, c, d]
        T = J4.transpose(1, 3, 0, 2).reshape(3 * self.n_faces, 3 * len(J4))
        return self.divergence @ T

    def edge_rhs(self, edges: np.ndarray) -> np.ndarray:
        """Right-hand sides for target *edge vectors* instead of gradients.

        Parameters
        ----------
        edges : ndarray of shape (n_faces, 2, 3) or (n_batch, n_faces, 2, 3)
            Wanted ``(v_1 - v_0, v_2 - v_0)`` of every triangle (rows). Equivalent to the
            gradients ``J`` mapping the reference edges onto them (:meth:`rhs`), without
            forming ``J``.

        Returns
        -------
        ndarray of shape (n_vertices, 3) or (n_vertices, 3 * n_batch)
        """
        E4 = self._per_face_batch(edges, 2, "edges")
        # row 2 f + e, column 3 b + c  <-  E[b, f, e, c]
        T = E4.transpose(1, 2, 0, 3).reshape(2 * self.n_faces, 3 * len(E4))
        return self.edge_divergence @ T

    def solve_edges(
        self,
        edges: np.ndarray,
        fixed_positions: np.ndarray | None = None,
        centroid: np.ndarray | None = None,
    ) -> np.ndarray:
        """Vertex positions whose triangle edges best match target edge vectors.

        Same as :meth:`solve` with the targets given as per-triangle edge vectors
        ``(v_1 - v_0, v_2 - v_0)`` of shape ``(n_faces, 2, 3)`` or
        ``(n_batch, n_faces, 2, 3)`` (see :meth:`edge_rhs`); e.g. a part mesh's own
        edges, or rotated copies of them.
        """
        E = np.asarray(edges, dtype=float)
        X = self.solve_batch_rhs(self.edge_rhs(E), fixed_positions, centroid)
        return X[0] if E.ndim == 3 else X

    def solve_rhs(self, rhs: np.ndarray, fixed_positions: np.ndarray | None = None) -> np.ndarray:
        """Back-substitute right-hand sides from :meth:`rhs` (any number of columns).

        Parameters
        ----------
        rhs : ndarray of shape (n_vertices, n_columns)
        fixed_positions : ndarray of shape (n_fixed, n_columns), optional
            Values of the Dirichlet vertices, one column per right-hand side column.
            Required when the solver has fixed vertices. Without fixed vertices the first
            vertex is pinned at 0 (no centroid shift at this level).

        Returns
        -------
        ndarray of shape (n_vertices, n_columns)
        """
        b = np.asarray(rhs, dtype=float)
        if b.ndim != 2 or b.shape[0] != self.n_vertices:
            raise ValueError(f"rhs must have shape ({self.n_vertices}, n_columns); got {b.shape}")
        if self._translation_free:
            known = np.zeros((1, b.shape[1]))
        else:
            if fixed_positions is None:
                raise ValueError("this solver has fixed vertices: give fixed_positions")
            known = np.asarray(fixed_positions, dtype=float)
            if known.shape != (len(self.fixed), b.shape[1]):
                raise ValueError(
                    f"fixed_positions must have shape ({len(self.fixed)}, {b.shape[1]}); "
                    f"got {known.shape}"
                )
            if not np.all(np.isfinite(known)):
                raise ValueError("fixed_positions contain NaN or infinite values")
        # min_quad_with_fixed minimises tr(X^T M X / 2 + X^T B): B = -rhs
        return _min_quad_solve(self._factor(), -b, known)

    def solve(
        self,
        gradients: np.ndarray,
        fixed_positions: np.ndarray | None = None,
        centroid: np.ndarray | None = None,
    ) -> np.ndarray:
        """Vertex positions whose per-triangle gradients best match ``gradients``.

        Parameters
        ----------
        gradients : ndarray of shape (n_faces, 3, 3) or (n_batch, n_faces, 3, 3)
            Target deformation gradients relative to the reference geometry (the
            convention of :func:`deformation_gradients`).
        fixed_positions : ndarray of shape (n_fixed, 3) or (n_batch, n_fixed, 3)
            Positions of the Dirichlet vertices (required iff the solver has some).
        centroid : ndarray of shape (3,) or (n_batch, 3), optional
            Without fixed vertices: wanted vertex centroid of the result (default the
            reference centroid). Ignored (must be None) with fixed vertices.

        Returns
        -------
        ndarray of shape (n_vertices, 3) or (n_batch, n_vertices, 3)
        """
        J = np.asarray(gradients, dtype=float)
        X = self.solve_batch_rhs(self.rhs(J), fixed_positions, centroid)
        return X[0] if J.ndim == 3 else X

    def solve_batch_rhs(
        self,
        rhs: np.ndarray,
        fixed_positions: np.ndarray | None = None,
        centroid: np.ndarray | None = None,
    ) -> np.ndarray:
        """Vertex positions of a batch of meshes from right-hand sides.

        The step after :meth:`rhs` / :meth:`edge_rhs` in :meth:`solve` /
        :meth:`solve_edges`, for callers that assemble the right-hand sides themselves
        (e.g. ``edge_divergence @ targets``): unlike :meth:`solve_rhs` it reads the
        columns as batch items and applies the fixed positions and the centroid shift.

        Parameters
        ----------
        rhs : ndarray of shape (n_vertices, 3 * n_batch)
            Column ``3 b + c`` is coordinate ``c`` of batch item ``b``.
        fixed_positions : ndarray of shape (n_fixed, 3) or (n_batch, n_fixed, 3)
            Positions of the Dirichlet vertices (required iff the solver has some).
        centroid : ndarray of shape (3,) or (n_batch, 3), optional
            Without fixed vertices: wanted vertex centroid of each result (default the
            reference centroid). Must be None with fixed vertices.

        Returns
        -------
        ndarray of shape (n_batch, n_vertices, 3)
        """
        B = np.asarray(rhs, dtype=float)
        if B.ndim != 2 or B.shape[0] != self.n_vertices or B.shape[1] % 3:
            raise ValueError(f"rhs must have shape ({self.n_vertices}, 3 * n_batch); got "
                             f"{B.shape}")
        n_b = B.shape[1] // 3
        known = None
        if not self._translation_free:
            if fixed_positions is None:
                raise ValueError("this solver has fixed vertices: give fixed_positions")
            P = np.asarray(fixed_positions, dtype=float)
            P3 = P[None] if P.ndim == 2 else P
            if P3.shape != (n_b, len(self.fixed), 3):
                raise ValueError(
                    f"fixed_positions must have shape ({len(self.fixed)}, 3) or "
                    f"({n_b}, {len(self.fixed)}, 3); got {P.shape}"
                )
            known = P3.transpose(1, 0, 2).reshape(len(self.fixed), 3 * n_b)
            if centroid is not None:
                raise ValueError("centroid applies only to a solver without fixed vertices")
        elif fixed_positions is not None:
            raise ValueError("this solver has no fixed vertices; fixed_positions must be None")
        X = self.solve_rhs(B, known)
        X = X.reshape(self.n_vertices, n_b, 3).transpose(1, 0, 2)
        if self._translation_free:
            c = self.reference_centroid if centroid is None else np.asarray(centroid, float)
            c = np.broadcast_to(c, (n_b, 3))
            X = X - X.mean(axis=1, keepdims=True) + c[:, None, :]
        return np.ascontiguousarray(X)
