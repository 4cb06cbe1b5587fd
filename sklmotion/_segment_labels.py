"""From painted part labels to the two loops bounding each joint's overlap band.

:func:`label_curves` does the work of :func:`sklmotion.segmentation.segment_from_labels`
(which documents it): it checks the painted regions, grows each joint's band from the
label boundary on both sides, narrowed where two joints' boundaries come close, and
returns the loops that :func:`sklmotion.segmentation.segment_from_curves` then cuts the
mesh along. Private module, used by :mod:`sklmotion.segmentation`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from sklmotion._mesh import edge_face_pairs, mesh_edges, order_loop

__all__ = ["label_curves", "face_components"]


def label_curves(n_vertices: int, faces: np.ndarray, labels, parents: dict, children: list,
                 band_width: float, vertices: np.ndarray | None, labels_on: str) -> dict:
    """Child part name -> ``(parent_side_loop, child_side_loop)`` grown from ``labels``.

    The parameters, the band growth and the errors are those of
    :func:`sklmotion.segmentation.segment_from_labels`; ``faces`` and the part tree
    ``parents`` are already checked, ``children`` are its non-root parts.
    """

    if not (isinstance(band_width, (int, float, np.integer, np.floating))
            and np.isfinite(band_width) and band_width > 0):
        raise ValueError(f"band_width must be a positive number; got {band_width!r}")
    names = list(parents)
    face_label = _face_labels(labels, names, faces, n_vertices, labels_on)
    edges, face_edge = mesh_edges(faces)
    edge_faces = edge_face_pairs(face_edge, len(edges))
    for k, name in enumerate(names):
        _check_region_connected(face_label == k, name, face_edge, len(edges))
    _check_adjacency(face_label, edge_faces, edges, names, parents)
    lengths = _edge_lengths(edges, vertices, n_vertices)
    graph = sp.coo_matrix((lengths, (edges[:, 0], edges[:, 1])),
                          shape=(n_vertices, n_vertices)).tocsr()
    vertex_faces = sp.csr_matrix(
        (np.ones(faces.size), (faces.ravel(), np.repeat(np.arange(len(faces)), 3))),
        shape=(n_vertices, len(faces)))
    # Every joint's label boundary first: each band stops where another joint's boundary
    # is nearer, so the bands of two joints that come close (the two hips at the crotch)
    # are narrowed there instead of overlapping.
    fl = face_label[edge_faces]
    boundaries, dist = {}, {}
    for c in children:
        p = parents[c]
        ci, pi = names.index(c), names.index(p)
        on_boundary = ((fl[:, 0] == ci) & (fl[:, 1] == pi)) | (
            (fl[:, 0] == pi) & (fl[:, 1] == ci))
        if not on_boundary.any():
            raise ValueError(f"part {c!r} does not touch its parent {p!r} in the labels")
        for o, seen in boundaries.items():
            shared = np.intersect1d(edges[seen], edges[on_boundary])
            if len(shared):
                raise ValueError(
                    f"the label boundaries of parts {o!r} and {c!r} meet at vertex "
                    f"{int(shared[0])}: paint at least one ring of faces between them"
                )
        boundaries[c] = on_boundary
        dist[c] = dijkstra(graph, directed=False, min_only=True, indices=order_loop(
            edges[on_boundary], f"the label boundary between {p!r} and {c!r}"))
    _check_room(face_label, faces, names, parents, dist, band_width)
    curves = {}
    band_owner = np.full(n_vertices, -1)
    for c in children:
        p = parents[c]
        ci, pi = names.index(c), names.index(p)
        others = [dist[o] for o in children if o != c]
        nearest_other = np.min(others, axis=0) if others else np.full(n_vertices, np.inf)
        # A vertex may join the band only if this joint's boundary is strictly the
        # nearest; vertices as near to two boundaries stay in neither band.
        own = dist[c] < nearest_other
        near = (dist[c][faces].min(axis=1) < band_width) & own[faces].all(axis=1)
        side = _sides_of_cut(boundaries[c], face_edge, len(edges), len(faces))
        child_side = side == side[np.flatnonzero(face_label == ci)[0]]
        loops = []
        for label_idx, side_faces, who in ((pi, ~child_side, p), (ci, child_side, c)):
            band = side_faces & near
            loop, band = _band_outer_loop(band, side_faces, face_edge, len(edges),
                                          edges, vertex_faces, c, who)
            stray = np.unique(face_label[band & (face_label != label_idx)])
            if len(stray):
                raise ValueError(
                    f"the band of part {c!r} on the {who!r} side reaches part "
                    f"{names[int(stray[0])]!r}: lower band_width ({band_width})"
                )
            loops.append(loop)
            band_vertices = np.unique(faces[band])
            other = band_owner[band_vertices]
            other = other[(other >= 0) & (other != ci)]
            if len(other):
                raise ValueError(
                    f"the bands of parts {names[int(other[0])]!r} and {c!r} "
                    f"overlap or touch: lower band_width ({band_width})"
                )
            band_owner[band_vertices] = ci
        curves[c] = tuple(loops)
    return curves


def _check_room(face_label, faces, names, parents, dist, band_width) -> None:
    """Raise if the bands would swallow a part: all its vertices near one of its joints."""
    for k, name in enumerate(names):
        joints = [c for c in dist if c == name or parents[c] == name]
        if not joints:
            continue
        verts = np.unique(faces[face_label == k])
        reach = np.min([dist[j][verts] for j in joints], axis=0)
        if reach.max() < band_width:
            across = [parents[j] if j == name else j for j in joints]
            raise ValueError(
                f"bands of width {band_width} swallow part {name!r}: every vertex of it "
                f"is closer than that to its joint(s) with {', '.join(map(repr, across))}; "
                "lower band_width"
            )


def _face_labels(labels, names, faces, n_vertices, labels_on) -> np.ndarray:
    """Labels as integer part indices per face."""
    lab = np.asarray(labels)
    if lab.ndim != 1:
        raise ValueError(f"labels must be 1-D (one per vertex or per face); got {lab.shape}")
    if labels_on == "auto":
        if len(lab) == n_vertices == len(faces):
            raise ValueError(
                "labels has as many entries as vertices and faces; pass labels_on="
                "'vertices' or 'faces'"
            )
        labels_on = ("vertices" if len(lab) == n_vertices
                     else "faces" if len(lab) == len(faces) else None)
    expected = {"vertices": n_vertices, "faces": len(faces)}
    if labels_on not in expected:
        raise ValueError(
            f"labels has {len(lab)} entries: expected one per vertex ({n_vertices}) or per "
            f"face ({len(faces)})" if labels_on is None else
            f"labels_on must be 'auto', 'vertices' or 'faces'; got {labels_on!r}"
        )
    if len(lab) != expected[labels_on]:
        raise ValueError(f"labels has {len(lab)} entries; expected {expected[labels_on]} "
                         f"(one per {labels_on[:-1]})")
    if np.issubdtype(lab.dtype, np.integer):
        bad = (lab < 0) | (lab >= len(names))
        if bad.any():
            raise ValueError(
                f"label {int(lab[bad][0])} is not a part index in [0, {len(names) - 1}] "
                f"(parts: {names})"
            )
        idx = lab.astype(np.int64)
    else:
        lookup = {n: k for k, n in enumerate(names)}
        unknown = sorted({str(v) for v in lab.tolist() if v not in lookup})
        if unknown:
            raise ValueError(f"labels name unknown parts {unknown[:5]} (parts: {names})")
        idx = np.array([lookup[v] for v in lab.tolist()], dtype=np.int64)
    if labels_on == "faces":
        return idx
    corner = np.sort(idx[faces], axis=1)
    # The middle of three sorted labels is the majority when one exists; otherwise the
    # smallest index (the part first in ``parents``) wins.
    return np.where((corner[:, 0] == corner[:, 1]) | (corner[:, 1] == corner[:, 2]),
                    corner[:, 1], corner[:, 0])


def face_components(mask: np.ndarray, face_edge: np.ndarray, n_edges: int,
                     blocked_edges: np.ndarray | None = None) -> np.ndarray:
    """Connected components of the faces in ``mask`` (across unblocked edges); -1 outside."""
    f_idx = np.repeat(np.arange(len(face_edge)), 3)
    e_idx = face_edge.ravel()
    keep = mask[f_idx]
    if blocked_edges is not None:
        keep &= ~blocked_edges[e_idx]
    inc = sp.csr_matrix((np.ones(keep.sum()), (f_idx[keep], e_idx[keep])),
                        shape=(len(face_edge), n_edges))
    _, comp = connected_components(inc @ inc.T, directed=False)
    comp = comp.astype(np.int64)
    comp[~mask] = -1
    return comp


def _check_region_connected(mask, name, face_edge, n_edges) -> None:
    if not mask.any():
        raise ValueError(f"part {name!r} has no faces in the labels")
    comp = face_components(mask, face_edge, n_edges)
    n = len(np.unique(comp[mask]))
    if n != 1:
        raise ValueError(f"part {name!r} is painted in {n} disconnected pieces; paint it "
                         "as one connected region")


def _check_adjacency(face_label, edge_faces, edges, names, parents) -> None:
    a, b = face_label[edge_faces[:, 0]], face_label[edge_faces[:, 1]]
    for e in np.flatnonzero(a != b):
        na, nb = names[min(a[e], b[e])], names[max(a[e], b[e])]
        if parents[na] != nb and parents[nb] != na:
            raise ValueError(
                f"parts {na!r} and {nb!r} touch (along edge {tuple(edges[e].tolist())}) but "
                "neither is the other's parent: each part may only touch its parent and "
                "its children"
            )


def _edge_lengths(edges, vertices, n_vertices) -> np.ndarray:
    if vertices is None:
        return np.ones(len(edges))
    v = np.asarray(vertices, dtype=float)
    if v.shape != (n_vertices, 3) or not np.isfinite(v).all():
        raise ValueError(f"vertices must be finite with shape ({n_vertices}, 3); got {v.shape}")
    length = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    # Dijkstra on a sparse graph drops explicit zeros; keep coincident vertices connected.
    return np.maximum(length, np.finfo(float).tiny)


def _sides_of_cut(cut_edges, face_edge, n_edges, n_faces) -> np.ndarray:
    comp = face_components(np.ones(n_faces, dtype=bool), face_edge, n_edges, cut_edges)
    if len(np.unique(comp)) != 2:
        raise ValueError("a label boundary does not split the mesh in two (is the mesh "
                         "genus 0?)")
    return comp


def _band_outer_loop(band, side_faces, face_edge, n_edges, edges, vertex_faces,
                     child, who):
    """The loop between a grown band and the rest of its side, made simple.

    The rest of the side is its largest connected piece outside the band (smaller pieces,
    holes in the band, join the band). Where that piece touches itself at a vertex
    (a pinch), its faces around the vertex join the band, until the loop is simple.
    """
    while True:
        rest = side_faces & ~band
        if not rest.any():
            raise ValueError(
                f"the band of part {child!r} covers the whole {who!r} side of the joint: "
                "lower band_width"
            )
        comp = face_components(rest, face_edge, n_edges)
        far_id = np.bincount(comp[rest]).argmax()
        far = comp == far_id
        band = side_faces & ~far
        # Edges with exactly one of their two faces in ``far`` bound it.
        boundary = np.bincount(face_edge.ravel(), weights=far.repeat(3),
                               minlength=n_edges) == 1
        verts, deg = np.unique(edges[boundary], return_counts=True)
        pinched = verts[deg > 2]
        if len(pinched) == 0:
            return order_loop(edges[boundary], f"the {who!r} side loop of part "
                                f"{child!r}"), band
        touching = np.zeros(len(band), dtype=bool)
        touching[vertex_faces[pinched].indices] = True
        band = band | (touching & far)
