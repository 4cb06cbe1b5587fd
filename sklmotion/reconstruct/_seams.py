"""Seam curves in the overlap bands: band checks, the cut-open band, the cheapest loop.

Private module of the stitching (steps 2 and 3 of :mod:`sklmotion.reconstruct.stitching`,
which re-exports its public names): :func:`check_cylinder_band`, :func:`cut_open_band`
and its :class:`BandGraph`, :func:`cheapest_closed_curves` (one Dijkstra call for a batch
of frames), :func:`cheapest_closed_curve` and the band's two sides of a loop
(:func:`band_sides_batch`, :func:`band_sides`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from sklmotion._mesh import corner_edge_keys, edge_keys, mesh_edges
from sklmotion.segmentation import Segmentation

__all__ = [
    "BandGraph",
    "check_cylinder_band",
    "cut_open_band",
    "cheapest_closed_curve",
    "cheapest_closed_curves",
    "band_sides",
    "band_sides_batch",
]


# --------------------------------------------------------------------------- template checks
def _band_local_faces(seg: Segmentation, child: str) -> tuple[np.ndarray, np.ndarray]:
    """Band vertex ids (global, sorted) and the band faces in band-local indices."""
    bf = seg.faces[seg.band_faces[child]]
    verts = np.unique(bf)
    return verts, np.searchsorted(verts, bf)


def check_cylinder_band(seg: Segmentation, child: str) -> None:
    """Raise ``ValueError`` unless the band of ``child`` is a cylinder bounded by its loops.

    Checked: the band has triangles, is connected and manifold, has Euler characteristic
    0, and its boundary is exactly the two loops.
    """
    if child not in seg.band_faces or len(seg.band_faces[child]) == 0:
        raise ValueError(f"segmentation: part {child!r} has no overlap band with its parent")
    verts, lf = _band_local_faces(seg, child)
    edges, face_edge = mesh_edges(lf)
    counts = np.bincount(face_edge.ravel(), minlength=len(edges))
    if np.any(counts > 2):
        raise ValueError(f"the band of part {child!r} is not a cylinder: non-manifold edges")
    adj = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                        shape=(len(verts),) * 2)
    n_comp, _ = connected_components(adj, directed=False)
    euler = len(verts) - len(edges) + len(lf)
    if n_comp != 1 or euler != 0:
        raise ValueError(
            f"the band of part {child!r} is not a cylinder ({n_comp} connected pieces, "
            f"Euler characteristic {euler}; expected 1 piece and 0)"
        )
    loops = [np.asarray(lp, np.int64) for lp in seg.loops[child]]
    boundary = verts[np.unique(edges[counts == 1])]
    loop_set = np.union1d(loops[0], loops[1])
    if not np.array_equal(np.sort(boundary), loop_set) or (counts == 1).sum() != (
        len(loops[0]) + len(loops[1])
    ):
        raise ValueError(
            f"the band of part {child!r} is not a cylinder between its two loops: its "
            "boundary is not exactly the parent-side and child-side loops"
        )


# --------------------------------------------------------------------------- cut-open band
@dataclass
class BandGraph:
    """Template-only search structures of one band (built by :func:`cut_open_band`).

    Attributes
    ----------
    child, parent : str
    vertices : ndarray (n_band,)
        Global vertex ids of the band, sorted.
    local_faces : ndarray (n_band_faces, 3)
        Band faces in band-local vertex indices (same order as ``seg.band_faces[child]``).
    wedge_vertex : ndarray (n_wedges,)
        Band-local vertex of each node of the cut-open interior graph.
    indptr, indices, entry_a, entry_b : ndarray
        CSR structure of the cut-open interior graph (symmetric) and, per stored entry,
        its two end nodes (so per-frame weights are ``(c[a] + c[b]) / 2``).
    sources, targets : ndarray
        The two copies of every cut vertex strictly inside the band.
    cut_path : ndarray
        Band-local vertices of the cut, from the parent-side to the child-side loop.
    face_pairs, face_pair_edge : ndarray
        Pairs of band faces sharing an edge, and that edge as ``min * n_band + max``.
    parent_faces, parent_edges, child_faces, child_edges : ndarray
        Band faces along the parent-side (child-side) loop and the keys of their loop
        edges: a face whose loop edge is not on the seam lies on that loop's side.
    """

    child: str
    parent: str
    vertices: np.ndarray
    local_faces: np.ndarray
    wedge_vertex: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    entry_a: np.ndarray
    entry_b: np.ndarray
    sources: np.ndarray
    targets: np.ndarray
    cut_path: np.ndarray
    face_pairs: np.ndarray
    face_pair_edge: np.ndarray
    parent_faces: np.ndarray
    parent_edges: np.ndarray
    child_faces: np.ndarray
    child_edges: np.ndarray


def _shortest_cut(adj: sp.csr_matrix, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Shortest vertex path (edge-length weights) from any of ``start`` to any of ``end``."""
    dist, pred, _ = dijkstra(adj, directed=False, indices=start, min_only=True,
                             return_predecessors=True)
    v = int(end[np.argmin(dist[end])])
    path = [v]
    while pred[v] >= 0:
        v = int(pred[v])
        path.append(v)
    return np.array(path[::-1], dtype=np.int64)


def _corner_wedges(local_faces: np.ndarray, n_verts: int, cut_keys: np.ndarray) -> np.ndarray:
    """Wedge label of every face corner once the band is cut open along ``cut_keys`` edges.

    Corners of a vertex are joined across the edges they share, except cut edges; each
    cut vertex thus splits into two wedges (one per side of the cut), others stay one.
    """
    m = len(local_faces)
    start = local_faces.ravel()                       # corner 3f+k is vertex F[f, k]
    key = corner_edge_keys(local_faces, n_verts)      # of half-edge (F[f,k], F[f,k+1])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    h1, h2 = order[same], order[same + 1]
    keep = ~np.isin(ks[same], cut_keys)
    h1, h2 = h1[keep], h2[keep]
    end1 = 3 * (h1 // 3) + (h1 % 3 + 1) % 3
    end2 = 3 * (h2 // 3) + (h2 % 3 + 1) % 3
    flipped = start[h1] != start[h2]
    a = np.concatenate([h1, end1])
    b = np.concatenate([np.where(flipped, end2, h2), np.where(flipped, h2, end2)])
    link = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(3 * m, 3 * m))
    _, label = connected_components(link, directed=False)
    return label


def _search_graph(lf: np.ndarray, label: np.ndarray, wedge_vertex: np.ndarray,
                  allowed: np.ndarray, path: np.ndarray) -> dict:
    """Cut-open graph restricted to wedges of ``allowed`` vertices, and its sources."""
    corner = label.reshape(-1, 3)
    we, _ = mesh_edges(corner)
    inside = allowed[wedge_vertex]
    we = we[inside[we[:, 0]] & inside[we[:, 1]]]
    keep_w = np.flatnonzero(inside)
    remap = np.full(len(wedge_vertex), -1)
    remap[keep_w] = np.arange(len(keep_w))
    we = remap[we]
    k = len(keep_w)
    both = np.concatenate([we, we[:, ::-1]])
    g = sp.csr_matrix((np.arange(1, len(both) + 1, dtype=float), (both[:, 0], both[:, 1])),
                      shape=(k, k))
    entry = g.data.astype(np.int64) - 1
    wv = wedge_vertex[keep_w]
    sources, targets = [], []
    for v in path[allowed[path]]:
        pair = np.flatnonzero(wv == v)
        if len(pair) == 2:
            sources.append(pair[0])
            targets.append(pair[1])
    return dict(wedge_vertex=wv, indptr=g.indptr.astype(np.int64),
                indices=g.indices.astype(np.int64), entry_a=both[entry, 0],
                entry_b=both[entry, 1], sources=np.array(sources, np.int64),
                targets=np.array(targets, np.int64))


def _loop_witnesses(lf: np.ndarray, n: int, loop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Band faces along a boundary loop, with the key of their loop edge."""
    key = corner_edge_keys(lf, n)
    loop_keys = edge_keys(loop, np.roll(loop, -1), n)
    hit = np.flatnonzero(np.isin(key, loop_keys))
    return hit // 3, key[hit]


def cut_open_band(seg: Segmentation, child: str, reference_vertices: np.ndarray,
                  strictly_inside: bool | None = None) -> BandGraph:
    """Build the cut-open graph of a band, where seam curves are searched.

    Parameters
    ----------
    seg : Segmentation
    child : str
        The child part whose band (shared with its parent) is cut.
    reference_vertices : ndarray of shape (n_vertices, 3)
        Template geometry; its edge lengths choose the cut (the shortest path between
        the two loops).
    strictly_inside : bool or None, default=None
        Keep seams off the band's two boundary loops. ``None``: do so when a closed
        curve fits strictly inside the band, otherwise (a band one triangle strip wide
        somewhere) let seams use the loop vertices too, with a warning.

    Returns
    -------
    BandGraph

    Raises
    ------
    ValueError
        If the band is not a cylinder (:func:`check_cylinder_band`), or
        ``strictly_inside=True`` and no closed curve fits strictly inside it.
    """
    check_cylinder_band(seg, child)
    verts, lf = _band_local_faces(seg, child)
    n = len(verts)
    edges, _ = mesh_edges(lf)
    ref = np.asarray(reference_vertices, float)[verts]
    lengths = np.linalg.norm(ref[edges[:, 0]] - ref[edges[:, 1]], axis=1)
    lengths = np.maximum(lengths, 1e-12 * max(lengths.max(), 1.0))
    adj = sp.coo_matrix((lengths, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    loop_p = np.searchsorted(verts, seg.loops[child][0])
    loop_c = np.searchsorted(verts, seg.loops[child][1])
    interior = np.ones(n, bool)
    interior[loop_p] = False
    interior[loop_c] = False
    path = _shortest_cut(adj, loop_p, loop_c)
    cut_keys = edge_keys(path[:-1], path[1:], n)
    label = _corner_wedges(lf, n, cut_keys)
    wedge_vertex = np.empty(label.max() + 1, np.int64)
    wedge_vertex[label] = lf.ravel()
    # Face adjacency inside the band, for splitting it along a seam.
    key = corner_edge_keys(lf, n)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    pf, pk = _loop_witnesses(lf, n, loop_p)
    cf, ck = _loop_witnesses(lf, n, loop_c)
    common = dict(child=child, parent=seg.parents[child], vertices=verts, local_faces=lf,
                  cut_path=path, face_pairs=np.stack([order[same] // 3, order[same + 1] // 3], 1),
                  face_pair_edge=ks[same], parent_faces=pf, parent_edges=pk, child_faces=cf,
                  child_edges=ck)
    if strictly_inside is not False:
        bg = BandGraph(**common, **_search_graph(lf, label, wedge_vertex, interior, path))
        if len(bg.sources) and np.isfinite(cheapest_closed_curve(bg, np.ones(n))[1]):
            return bg
        if strictly_inside:
            raise ValueError(
                f"no closed curve around the band of part {child!r} fits strictly inside "
                "it (the band is one triangle strip wide somewhere)"
            )
        warnings.warn(
            f"the band of part {child!r} is one triangle strip wide somewhere: its seams "
            "may run along the band's boundary loops", RuntimeWarning, stacklevel=2)
    return BandGraph(**common, **_search_graph(lf, label, wedge_vertex, np.ones(n, bool), path))


def _block_diagonal(indptr: np.ndarray, indices: np.ndarray, n_nodes: int, n_blocks: int):
    """CSR structure of ``n_blocks`` disjoint copies of one graph."""
    nnz = len(indices)
    ind = (indices[None] + n_nodes * np.arange(n_blocks)[:, None]).ravel()
    ptr = np.concatenate([(indptr[:-1][None] + nnz * np.arange(n_blocks)[:, None]).ravel(),
                          [nnz * n_blocks]])
    return ptr, ind


def cheapest_closed_curves(band: BandGraph, vertex_costs: np.ndarray
                           ) -> tuple[list[np.ndarray], np.ndarray]:
    """The least-cost closed loop around the band, for a batch of frames.

    One Dijkstra call covers every frame: the frames' cut-open graphs are disjoint
    blocks of one graph, each cut vertex of each frame a source.

    Parameters
    ----------
    band : BandGraph
    vertex_costs : ndarray of shape (n_frames, n_band)
        Positive cost per band vertex (band-local order), per frame.

    Returns
    -------
    loops : list of ndarray
        Per frame, band-local vertex indices of the loop in order (first not repeated);
        empty if no loop exists.
    costs : ndarray of shape (n_frames,)
        Sum of each loop's vertex costs (``inf`` if none).
    """
    c = np.atleast_2d(np.asarray(vertex_costs, float))
    n_f = len(c)
    k = len(band.wedge_vertex)
    cw = c[:, band.wedge_vertex]                                   # (n_f, k)
    data = 0.5 * (cw[:, band.entry_a] + cw[:, band.entry_b])
    ptr, ind = _block_diagonal(band.indptr, band.indices, k, n_f)
    g = sp.csr_matrix((data.ravel(), ind, ptr), shape=(n_f * k, n_f * k))
    offs = k * np.arange(n_f)[:, None]
    src = (band.sources[None] + offs).ravel()
    dist, pred = dijkstra(g, directed=True, indices=src, return_predecessors=True)
    n_s = len(band.sources)
    rows = np.arange(n_f * n_s)
    closing = dist[rows, (band.targets[None] + offs).ravel()].reshape(n_f, n_s)
    best = np.argmin(closing, axis=1)
    loops = []
    for f in range(n_f):
        i = f * n_s + best[f]
        if not np.isfinite(closing[f, best[f]]):
            loops.append(np.zeros(0, np.int64))
            continue
        node, start, path = int(band.targets[best[f]] + k * f), int(src[i]), []
        while node != start:
            node = int(pred[i, node])
            path.append(node - k * f)
        loops.append(band.wedge_vertex[np.array(path[::-1])])
    return loops, closing[np.arange(n_f), best]


def cheapest_closed_curve(band: BandGraph, vertex_costs: np.ndarray) -> tuple[np.ndarray, float]:
    """The closed loop around the band with the least total vertex cost (one frame).

    Parameters
    ----------
    band : BandGraph
    vertex_costs : ndarray of shape (n_band,)
        Positive cost per band vertex (band-local order).

    Returns
    -------
    loop : ndarray
        Band-local vertex indices of the loop, in order (first vertex not repeated).
    cost : float
        Sum of the loop's vertex costs (``inf`` if no loop exists).
    """
    loops, costs = cheapest_closed_curves(band, np.asarray(vertex_costs, float)[None])
    return loops[0], float(costs[0])


def band_sides_batch(band: BandGraph, loops: list) -> np.ndarray:
    """Which band faces lie on the child's side of each frame's loop.

    The band's faces are split along the loop's edges (all frames in one
    ``connected_components`` call). A piece holding a face along the child-side loop
    (by an edge not on the seam) is the child's side; a piece holding such a face of
    the parent-side loop is the parent's; other pieces (only possible when a seam runs
    along a boundary loop) go to the parent. A piece touching both loops means the loop
    does not separate them (``RuntimeError``, which would be a bug).

    Returns
    -------
    ndarray of bool, shape (n_frames, n_band_faces)
    """
    n, m, n_f = len(band.vertices), len(band.local_faces), len(loops)
    # Seam edges of every frame marked in one (frame, edge key) table.
    frame = np.repeat(np.arange(n_f), [len(lp) for lp in loops])
    cur = np.concatenate(loops)
    nxt = np.concatenate([np.roll(lp, -1) for lp in loops])
    on_seam = np.zeros((n_f, n * n), bool)
    on_seam[frame, edge_keys(cur, nxt, n)] = True
    keep = ~on_seam[:, band.face_pair_edge]
    free_p = ~on_seam[:, band.parent_edges]
    free_c = ~on_seam[:, band.child_edges]
    fi, pi = np.nonzero(keep)
    a = band.face_pairs[pi, 0] + m * fi
    b = band.face_pairs[pi, 1] + m * fi
    link = sp.csr_matrix((np.ones(len(a)), (a, b)), shape=(n_f * m, n_f * m))
    n_comp, label = connected_components(link, directed=False)
    fp, pp = np.nonzero(free_p)
    fc, pc = np.nonzero(free_c)
    parent_side = np.zeros(n_comp, bool)
    child_side = np.zeros(n_comp, bool)
    parent_side[label[band.parent_faces[pp] + m * fp]] = True
    child_side[label[band.child_faces[pc] + m * fc]] = True
    if np.any(parent_side & child_side):
        raise RuntimeError(f"a seam of part {band.child!r} does not separate its band's loops")
    return child_side[label].reshape(n_f, m)


def band_sides(band: BandGraph, loop: np.ndarray) -> np.ndarray:
    """Which band faces lie on the child's side of a closed loop (boolean per band face)."""
    return band_sides_batch(band, [loop])[0]
