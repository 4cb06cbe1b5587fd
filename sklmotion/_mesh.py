"""Triangle-mesh edge topology shared by the segmentation, stitching and datasets modules.

Small functions, arrays in and out: unique undirected edges, integer edge keys, edge and
face adjacency, boundary edges and ordered loops. Private module; :func:`mesh_edges` is
public as :func:`sklmotion.segmentation.mesh_edges`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = [
    "mesh_edges",
    "edge_keys",
    "corner_edge_keys",
    "edge_ids",
    "edge_face_pairs",
    "face_adjacency",
    "boundary_half_edges",
    "order_loop",
]


def mesh_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges and, per face corner edge, its edge id.

    Parameters
    ----------
    faces : array-like of shape (n_faces, 3)
        Vertex indices of each triangle.

    Returns
    -------
    edges : ndarray of shape (n_edges, 2)
        Sorted vertex pairs ``(a, b)`` with ``a < b``, in lexicographic order.
    face_edge : ndarray of shape (n_faces, 3)
        Edge id of ``(v0, v1)``, ``(v1, v2)``, ``(v2, v0)`` of each face;
        ``np.bincount(face_edge.ravel())`` counts the faces of each edge.

    Examples
    --------
    >>> edges, face_edge = mesh_edges([[0, 1, 2], [0, 2, 3]])
    >>> edges.tolist(), face_edge.tolist()
    ([[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]], [[0, 3, 1], [1, 4, 2]])
    """
    f = np.asarray(faces, dtype=np.int64)
    half = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
    half = np.sort(half, axis=1)
    edges, inverse = np.unique(half, axis=0, return_inverse=True)
    return edges, inverse.reshape(-1, 3)


def edge_keys(a: np.ndarray, b: np.ndarray, n_vertices: int) -> np.ndarray:
    """One integer per undirected edge ``{a, b}``: ``min(a, b) * n_vertices + max(a, b)``."""
    return np.minimum(a, b) * n_vertices + np.maximum(a, b)


def corner_edge_keys(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Edge key (:func:`edge_keys`) of half-edge ``(F[f, k], F[f, k + 1])``, at ``3 f + k``."""
    return edge_keys(faces.ravel(), np.roll(faces, -1, axis=1).ravel(), n_vertices)


def edge_ids(edges: np.ndarray, n_vertices: int, pairs: np.ndarray) -> np.ndarray:
    """Ids in ``edges`` (as returned by :func:`mesh_edges`) of vertex pairs; -1 for non-edges."""
    key = edges[:, 0] * n_vertices + edges[:, 1]
    q = edge_keys(pairs[:, 0], pairs[:, 1], n_vertices)
    pos = np.clip(np.searchsorted(key, q), 0, len(key) - 1)
    return np.where(key[pos] == q, pos, -1)


def edge_face_pairs(face_edge: np.ndarray, n_edges: int) -> np.ndarray:
    """The two faces of each edge, ``(n_edges, 2)``; raises unless the mesh is closed manifold."""
    counts = np.bincount(face_edge.ravel(), minlength=n_edges)
    if np.any(counts != 2):
        bad = int(np.flatnonzero(counts != 2)[0])
        raise ValueError(
            f"the mesh must be closed and manifold: edge {bad} has {counts[bad]} faces"
        )
    order = np.argsort(face_edge.ravel(), kind="stable")
    return (order // 3).reshape(n_edges, 2)


def face_adjacency(faces: np.ndarray, shared: str = "edge",
                   n_vertices: int | None = None) -> sp.csr_matrix:
    """Sparse face-face adjacency, the diagonal removed.

    Parameters
    ----------
    faces : ndarray of shape (n_faces, 3)
    shared : {"edge", "vertex"}, default="edge"
        ``"edge"``: faces sharing an edge (entries 1). ``"vertex"``: faces sharing at least
        one vertex, the entry counting the shared vertices.
    n_vertices : int, optional
        Number of vertices (``"vertex"`` only; default ``faces.max() + 1``).

    Returns
    -------
    scipy.sparse.csr_matrix of shape (n_faces, n_faces)
    """
    n_f = len(faces)
    rows = np.repeat(np.arange(n_f), 3)
    if shared == "edge":
        _, face_edge = mesh_edges(faces)
        inc = sp.csr_matrix((np.ones(3 * n_f), (rows, face_edge.ravel())))
    elif shared == "vertex":
        n_v = int(faces.max()) + 1 if n_vertices is None else n_vertices
        inc = sp.csr_matrix((np.ones(faces.size), (rows, np.ravel(faces))), shape=(n_f, n_v))
    else:
        raise ValueError(f"shared must be 'edge' or 'vertex'; got {shared!r}")
    adj = (inc @ inc.T).tocsr()
    adj.setdiag(0)
    adj.eliminate_zeros()
    return adj


def boundary_half_edges(faces: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Directed edges ``(a, b)`` of the ``inside`` faces whose opposite face is not inside."""
    f = faces[inside]
    half = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = faces.max() + 1
    key = half[:, 0] * n + half[:, 1]
    rev = half[:, 1] * n + half[:, 0]
    return half[~np.isin(rev, key)]


def order_loop(loop_edges: np.ndarray, what: str = "the loop", directed: bool = False
               ) -> np.ndarray:
    """Vertices, in order, of one simple closed loop given by its edges in any order.

    Parameters
    ----------
    loop_edges : ndarray of shape (n_edges, 2)
    what : str
        Names the loop in error messages.
    directed : bool, default=False
        ``True``: follow each edge from ``a`` to ``b`` (keeps a boundary's orientation);
        ``False``: the loop starts along the first edge.

    Returns
    -------
    ndarray of shape (n_edges,)

    Raises
    ------
    ValueError
        If the edges do not form exactly one simple closed loop (the message names the
        first vertex of wrong degree, or how many pieces there are).

    Examples
    --------
    >>> order_loop(np.array([[2, 0], [0, 1], [1, 2]])).tolist()
    [2, 0, 1]
    """
    loop_edges = np.asarray(loop_edges, dtype=np.int64)
    verts, deg = np.unique(loop_edges, return_counts=True)
    if np.any(deg != 2):
        v = int(verts[np.flatnonzero(deg != 2)[0]])
        raise ValueError(f"{what} is not a simple closed loop: vertex {v} has "
                         f"{int(deg[verts == v][0])} boundary edges (expected 2)")
    if directed:
        nxt = dict(zip(loop_edges[:, 0].tolist(), loop_edges[:, 1].tolist(), strict=True))
        if len(nxt) != len(loop_edges):
            raise ValueError(f"{what} is not a simple closed loop: a vertex starts two edges")
        loop = [int(loop_edges[0, 0])]
        while (v := nxt[loop[-1]]) != loop[0] and len(loop) <= len(verts):
            loop.append(v)
    else:
        nbrs: dict[int, list[int]] = {}
        for a, b in loop_edges.tolist():
            nbrs.setdefault(a, []).append(b)
            nbrs.setdefault(b, []).append(a)
        loop = [int(loop_edges[0, 0])]
        prev = None
        while True:
            cur = loop[-1]
            nxt_v = nbrs[cur][0] if nbrs[cur][0] != prev else nbrs[cur][1]
            if nxt_v == loop[0]:
                break
            prev = cur
            loop.append(nxt_v)
    if len(loop) != len(verts):
        raise ValueError(f"{what} is not a single closed loop: it has several pieces "
                         f"({len(loop)} of its {len(verts)} vertices form one loop)")
    return np.asarray(loop, dtype=np.int64)
