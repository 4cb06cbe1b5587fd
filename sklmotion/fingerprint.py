"""A fingerprint of a mesh's topology, to tell whether a sequence is on a model's mesh.

A model trained on one subject's mesh gives garbage on another mesh, and also on the
same mesh with its vertices in another order, which has the right vertex count.
:func:`mesh_fingerprint` summarises the connectivity by a hash of the canonicalised
faces and a few invariants; :meth:`MeshFingerprint.differences` says what differs.

The hash does not depend on the order of the faces nor on the order of the vertices
within a face (cyclic rotation, or the reversed orientation: the same triangles flipped
are the same topology); it does depend on the vertex numbering, which is what the
model's arrays are indexed by.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from sklmotion._mesh import corner_edge_keys

__all__ = ["MeshFingerprint", "mesh_fingerprint"]

_INVARIANTS = (
    ("n_vertices", "vertex count"),
    ("n_faces", "face count"),
    ("n_edges", "edge count"),
    ("euler_characteristic", "Euler characteristic"),
    ("n_boundary_loops", "boundary loops"),
    ("n_components", "connected components"),
)


@dataclass(frozen=True)
class MeshFingerprint:
    """Topology summary of a triangle mesh (see :func:`mesh_fingerprint`).

    Attributes
    ----------
    digest : str
        SHA-256 of the canonicalised faces (each face's indices sorted, faces sorted)
        and the vertex count.
    n_vertices, n_faces, n_edges : int
    euler_characteristic : int
        ``n_vertices - n_edges + n_faces``.
    n_boundary_loops : int
        Connected chains of edges used by one face only (holes; 0 for a closed mesh).
    n_components : int
        Connected pieces (an unreferenced vertex counts as a piece).
    """

    digest: str
    n_vertices: int
    n_faces: int
    n_edges: int
    euler_characteristic: int
    n_boundary_loops: int
    n_components: int

    def differences(self, other: MeshFingerprint, this: str = "the model's mesh",
                    that: str = "this mesh") -> list[str]:
        """What differs from ``other``, one phrase per item; empty when the same topology.

        Examples
        --------
        >>> import numpy as np
        >>> faces = np.array([[0, 1, 2], [0, 2, 3]])
        >>> a = mesh_fingerprint(faces, 4)
        >>> a.differences(mesh_fingerprint(faces[::-1, ::-1], 4))  # reordered, flipped
        []
        >>> a.differences(mesh_fingerprint(faces, 5))[0]  # and what follows from it
        "vertex count 4 in the model's mesh, 5 in this mesh"
        >>> print(*a.differences(mesh_fingerprint(np.array([[0, 1, 3], [1, 2, 3]]), 4)))
        same counts (4 vertices, 2 faces, 5 edges, Euler characteristic 1, 1 boundary loops,
        1 connected components) but different connectivity, e.g. re-indexed vertices
        """
        diffs = [f"{label} {getattr(self, key)} in {this}, {getattr(other, key)} in {that}"
                 for key, label in _INVARIANTS if getattr(self, key) != getattr(other, key)]
        if not diffs and self.digest != other.digest:
            diffs.append(
                f"same counts ({self.n_vertices} vertices, {self.n_faces} faces, "
                f"{self.n_edges} edges, Euler characteristic {self.euler_characteristic}, "
                f"{self.n_boundary_loops} boundary loops, {self.n_components} connected "
                "components) but different connectivity, e.g. re-indexed vertices")
        return diffs


def mesh_fingerprint(faces, n_vertices: int | None = None) -> MeshFingerprint:
    """Fingerprint of the triangle mesh ``faces`` on ``n_vertices`` vertices.

    Parameters
    ----------
    faces : array-like of shape (n_faces, 3)
        Vertex indices per triangle.
    n_vertices : int, optional
        Vertex count; default one more than the largest index.

    Returns
    -------
    MeshFingerprint

    Examples
    --------
    >>> import numpy as np
    >>> tetra = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    >>> fp = mesh_fingerprint(tetra)
    >>> fp.n_edges, fp.euler_characteristic, fp.n_boundary_loops, fp.n_components
    (6, 2, 0, 1)
    >>> mesh_fingerprint(np.roll(tetra, 1, axis=1)[::-1]).digest == fp.digest
    True
    """
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n = int(F.max()) + 1 if n_vertices is None and F.size else int(n_vertices or 0)
    canon = np.sort(F, axis=1)
    canon = canon[np.lexsort(canon.T[::-1])]
    digest = hashlib.sha256(np.int64(n).tobytes() + canon.astype("<i8").tobytes()).hexdigest()
    keys, uses = np.unique(corner_edge_keys(F, max(n, 1)), return_counts=True)
    unique = np.stack(np.divmod(keys, max(n, 1)), axis=1)  # sorted (a, b), a < b
    boundary = unique[uses == 1]
    n_loops = 0
    if len(boundary):
        on_boundary, local = np.unique(boundary, return_inverse=True)
        local = local.reshape(-1, 2)
        graph = sp.coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])),
                              shape=(len(on_boundary),) * 2)
        n_loops = connected_components(graph, directed=False)[0]
    graph = sp.coo_matrix((np.ones(len(unique)), (unique[:, 0], unique[:, 1])), shape=(n, n))
    n_components = connected_components(graph, directed=False)[0] if n else 0
    return MeshFingerprint(
        digest=digest, n_vertices=n, n_faces=len(F), n_edges=len(unique),
        euler_characteristic=n - len(unique) + len(F), n_boundary_loops=int(n_loops),
        n_components=int(n_components))
