"""The Poisson merge system of the stitching, factorised once per template.

Private module of :mod:`sklmotion.reconstruct.stitching` (step 3; it re-exports
:func:`triangle_stiffness`): the per-triangle cotangent stiffness, the operator that sums
the triangles' stiffness times their corners, the factorised anchored Laplacian with its
precomputed inverse columns (:class:`MergeSolver`), and the blocked back substitution.
"""

from __future__ import annotations

import igl
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

__all__ = ["triangle_stiffness", "corner_operator", "MergeSolver", "solve_in_blocks"]


# --------------------------------------------------------------------------- Poisson operators
def triangle_stiffness(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Per-triangle 3x3 cotangent stiffness ``K_t`` (``sum_t K_t`` = minus igl.cotmatrix).

    Non-finite or huge cotangents (degenerate template triangles) are clipped; the number
    clipped is returned so the caller can warn.
    """
    C = igl.cotmatrix_entries(np.ascontiguousarray(vertices, float),
                              np.ascontiguousarray(faces, np.int64))  # edges [1,2],[2,0],[0,1]
    bad = ~np.isfinite(C) | (np.abs(C) > 1e4)
    C = np.clip(np.nan_to_num(C, nan=0.0), -1e4, 1e4)
    K = np.zeros((len(faces), 3, 3))
    for e, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        K[:, i, j] = K[:, j, i] = -C[:, e]
    K[:, [0, 1, 2], [0, 1, 2]] = -K.sum(axis=2)
    return K, int(bad.any(axis=1).sum())


def corner_operator(K: np.ndarray, faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sparse ``M`` (n_vertices x 3 n_faces) with ``M @ corners = sum_t scatter(K_t x_t)``."""
    f = len(faces)
    rows = np.repeat(faces, 3, axis=1).ravel()           # (f, i, j) -> vertex F[f, i]
    cols = (3 * np.arange(f)[:, None, None] + np.arange(3)[None, None, :]).repeat(3, 1)
    return sp.csr_matrix((K.ravel(), (rows, cols.ravel())), shape=(n_vertices, 3 * f))


class MergeSolver:
    """Factorisation of the anchored Laplacian and the precomputed inverse columns."""

    def __init__(self, L: sp.csr_matrix, anchor: int, candidates: np.ndarray):
        n = L.shape[0]
        keep = np.delete(np.arange(n), anchor)
        K0 = L[keep][:, keep].tocsc()
        self.lu = splu(K0, permc_spec="MMD_AT_PLUS_A",
                       options={"SymmetricMode": True})
        self.to_reduced = np.full(n, -1)
        self.to_reduced[keep] = np.arange(n - 1)
        self.candidates = self.to_reduced[candidates]
        if len(candidates):
            E = np.zeros((n - 1, len(candidates)))
            E[self.candidates, np.arange(len(candidates))] = 1.0
            self.Z = self.lu.solve(E)
            self.Zq = np.ascontiguousarray(self.Z[self.candidates])
        else:
            self.Z = np.zeros((n - 1, 0))
            self.Zq = np.zeros((0, 0))


def solve_in_blocks(lu, rhs: np.ndarray, block: int = 12) -> np.ndarray:
    """SuperLU back substitution a few columns at a time.

    Measured on the 5000-vertex body: 4 frames (12 columns) per call is about twice as
    fast per frame as 32 frames per call (the wide right-hand side falls out of cache).
    """
    out = np.empty_like(rhs)
    for start in range(0, rhs.shape[1], block):
        out[:, start:start + block] = lu.solve(np.ascontiguousarray(rhs[:, start:start + block]))
    return out
