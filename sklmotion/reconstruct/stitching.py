"""Seamless stitching of predicted body parts into one mesh (paper sec. 6.2).

Every part is predicted on its own, so a child part and its parent disagree on the band
they share. Stitching, per frame:

1. **Placement of the children** (optional, ``align_children=True``): each child instance
   is rigidly aligned to its (already placed) parent on their shared band (Procrustes on
   the band vertices, :func:`sklmotion.procrustes.rigid_align`). Off when the part model
   already returns the children placed relative to the root (``BodyPartPCA(child_placement=
   True)``).
2. **Seam curve**: in each band, the closed vertex loop around the cylinder along which the
   parent's and the child's instances differ least. Vertex cost = distance between the two
   instances + ``epsilon`` (times the band's mean edge length, so that among equally good
   loops the shortest wins). How the closed loop is found (:func:`cut_open_band`,
   :func:`cheapest_closed_curve`): at ``fit`` the band is cut open along a fixed path
   between its two boundary loops (the template-shortest one) and every vertex on that
   path is duplicated, one copy per side of the cut (the band becomes a disk). A path in
   the cut-open band from one copy of a cut vertex to its other copy is a closed loop in
   the band that goes once around it. Per frame, Dijkstra (``scipy.sparse.csgraph``, node
   costs turned into edge weights ``(c_a + c_b) / 2`` so that a loop costs the sum of its
   vertex costs) runs from every cut vertex strictly inside the band to its copy, and the
   cheapest of these loops is the seam. All cut vertices are tried (a band is a few
   rings wide, so this is a handful of Dijkstra runs on a few hundred nodes). The
   boundary loops themselves are excluded from the search graph, so the seam lies
   strictly inside the band and separates its two boundaries (where the band is only
   one triangle strip wide somewhere no such loop exists; the loop vertices are then
   allowed too, with a warning at ``fit``). With positive costs the
   minimum over all cut vertices is a simple loop (a loop through a vertex twice would
   contain a cheaper loop through one of its cut vertices).
3. **Poisson merge**: one least-squares gradient solve over the whole template. Each
   triangle takes its target gradient from the part that owns it this frame: core
   triangles from their part, band triangles from the parent on the parent's side of the
   seam and from the child on the child's side. The seam vertices are Dirichlet
   conditions, set to the average of the two instances there. All children are merged in
   the same solve, so the result has the template's faces and no seam anywhere.

Cost design (keeping factorisation out of the per-frame path). The normal equations are
``L x = b`` with ``L`` the cotangent Laplacian of the template (fixed) and
``b = sum_t K_t x^owner(t)_t`` (``K_t`` the triangle's 3x3 cotangent stiffness; this
equals ``G^T A g`` for the owners' per-triangle gradients ``g``), so only ``b`` depends
on the frame. The Dirichlet set (the seams) changes every frame, which would change the
matrix. Instead, ``fit`` factorises once ``K0 = L`` without one anchor vertex ``a`` of
the root's core (SPD) and precomputes ``Z = K0^{-1} E_Q^T``, the columns of the inverse
for the set ``Q`` of all band-interior vertices (every possible seam vertex). A frame
with seam set ``C`` (subset of ``Q``, values ``c``) is then solved exactly by the KKT
system in Schur form: ``y = K0^{-1} b`` (one back substitution, 3 right-hand sides),
then the small dense symmetric system ``[[Z_CC, -1], [-1^T, 0]] [lam; t] = [y_C - c; 0]``
(``t`` is the free translation, the anchor's value, because ``L`` annihilates constants),
then ``x = y + t - Z_{:,C} lam``. Per frame this is one back substitution, a dense solve
of size ``|C| + 1`` and one product with ``Z``; no factorisation. ``fit`` costs one sparse
LU plus ``|Q|`` back substitutions and keeps ``Z`` (``n_vertices x |Q|`` floats); both are
dropped on pickling and rebuilt lazily.
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass

import igl
import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.sparse.linalg import splu

from sklmotion._mesh import corner_edge_keys, edge_keys, mesh_edges
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.segmentation import Segmentation

__all__ = [
    "PartStitcher",
    "BandGraph",
    "check_cylinder_band",
    "cut_open_band",
    "cheapest_closed_curve",
    "cheapest_closed_curves",
    "band_sides",
    "band_sides_batch",
    "align_children",
    "raw_merge",
    "triangle_stiffness",
    "tube_mesh",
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


# --------------------------------------------------------------------------- part placement
def _positions_in(part_vertices: np.ndarray, global_ids: np.ndarray) -> np.ndarray:
    """Indices into a part's (sorted) vertex list of the given global vertex ids."""
    return np.searchsorted(part_vertices, global_ids)


def band_alignments(parts: dict, seg: Segmentation) -> dict:
    """Rigid maps that put every child on its parent by Procrustes on their shared band.

    Parents are placed before their children (the root stays where it is), so a chain
    of parts is placed along the tree: each child's band is aligned onto its parent's
    band as that parent is placed.

    Parameters
    ----------
    parts : dict
        Part name -> ndarray ``(n_frames, n_part_vertices, 3)`` in ``seg.parts`` order.
    seg : Segmentation

    Returns
    -------
    dict
        Child name -> ``(R, t, residual)``: the map ``x -> R x + t`` from the child's
        coordinates to the root's, ``(n_frames, 3, 3)`` and ``(n_frames, 3)``, and the
        RMS distance left between the aligned bands per frame ``(n_frames,)``.
    """
    n = next(iter(parts.values())).shape[0]
    placed = {seg.root: (np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)))}
    out = {}
    for child in seg.names:
        par = seg.parents[child]
        if par is None:
            continue
        band = seg.bands[child]
        src = parts[child][:, _positions_in(seg.parts[child], band)]
        dst = apply_rigid(parts[par][:, _positions_in(seg.parts[par], band)], *placed[par])
        R, t = rigid_align(src, dst)
        placed[child] = (R, t)
        residual = np.sqrt(np.mean(np.sum((apply_rigid(src, R, t) - dst) ** 2, axis=-1),
                                   axis=1))
        out[child] = (R, t, residual)
    return out


def align_children(parts: dict, seg: Segmentation) -> dict:
    """Place every child on its parent by rigid Procrustes on their shared band
    (:func:`band_alignments`).

    Returns
    -------
    dict
        The same parts, children moved.
    """
    placed = dict(parts)
    for child, (R, t, _) in band_alignments(parts, seg).items():
        placed[child] = apply_rigid(parts[child], R, t)
    return placed


def raw_merge(parts: dict, seg: Segmentation) -> np.ndarray:
    """One mesh from the parts, overlap vertices averaged (the paper's raw output).

    Returns
    -------
    ndarray of shape (n_frames, n_vertices, 3)
    """
    n_frames = next(iter(parts.values())).shape[0]
    out = np.zeros((n_frames, seg.n_vertices, 3))
    count = np.zeros(seg.n_vertices)
    for name in seg.names:
        out[:, seg.parts[name]] += parts[name]
        count[seg.parts[name]] += 1.0
    return out / np.maximum(count, 1.0)[:, None]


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


def _corner_operator(K: np.ndarray, faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sparse ``M`` (n_vertices x 3 n_faces) with ``M @ corners = sum_t scatter(K_t x_t)``."""
    f = len(faces)
    rows = np.repeat(faces, 3, axis=1).ravel()           # (f, i, j) -> vertex F[f, i]
    cols = (3 * np.arange(f)[:, None, None] + np.arange(3)[None, None, :]).repeat(3, 1)
    return sp.csr_matrix((K.ravel(), (rows, cols.ravel())), shape=(n_vertices, 3 * f))


class _MergeSolver:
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


# --------------------------------------------------------------------------- the stitcher
class PartStitcher:
    """Merge per-part meshes into one seamless mesh of the template topology.

    Parameters
    ----------
    align_children : bool, default=True
        Rigidly align each child to its parent on their band first (the paper). Set to
        False when the children already come placed relative to the root.
    epsilon : float, default=1e-3
        Added to every vertex cost of the seam search, in units of the band's mean
        template edge length (breaks ties toward short loops; keeps costs positive).

    Attributes
    ----------
    segmentation_ : Segmentation
    bands_ : dict
        Child name -> :class:`BandGraph`.
    anchor_ : int
        Root-core vertex whose value is eliminated from the factorised system.

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.segmentation import segment_from_curves
    >>> V, F, rings = tube_mesh()          # a capsule: 15 rings of 12 vertices
    >>> seg = segment_from_curves(len(V), F, {"torso": None, "low": "torso", "high": "torso"},
    ...                           {"low": (rings[5], rings[2]), "high": (rings[9], rings[12])})
    >>> st = PartStitcher().fit(V, seg)
    >>> parts = {n: V[seg.parts[n]][None] for n in seg.names}
    >>> out = st.stitch(parts)
    >>> bool(np.allclose(out[0], V))
    True
    """

    def __init__(self, align_children: bool = True, epsilon: float = 1e-3):
        self.align_children = align_children
        self.epsilon = epsilon

    # ---------------------------------------------------------------- fit
    def fit(self, reference_vertices: np.ndarray, segmentation: Segmentation) -> PartStitcher:
        """Build every template-only structure and factorise the merge system once.

        Parameters
        ----------
        reference_vertices : ndarray of shape (n_vertices, 3)
            Template geometry for the cotangent weights (e.g. the mean training frame).
        segmentation : Segmentation
            Its bands must be cylinders (``ValueError`` naming the part otherwise).
        """
        seg = segmentation
        if not isinstance(seg, Segmentation):
            raise TypeError(f"segmentation must be a Segmentation; got {type(seg).__name__}")
        V = np.asarray(reference_vertices, float)
        if V.shape != (seg.n_vertices, 3) or not np.all(np.isfinite(V)):
            raise ValueError(
                f"reference_vertices must be finite with shape ({seg.n_vertices}, 3); got "
                f"{V.shape}"
            )
        if not self.epsilon > 0:
            raise ValueError(f"epsilon must be > 0; got {self.epsilon!r}")
        faces = np.asarray(seg.faces, np.int64)
        n_pieces = connected_components(sp.coo_matrix(
            (np.ones(2 * len(faces)), (faces[:, [0, 1]].ravel(), faces[:, [1, 2]].ravel())),
            shape=(seg.n_vertices,) * 2), directed=False)[0]
        if n_pieces != 1:
            raise ValueError(f"the mesh must be connected to be stitched; it has {n_pieces} "
                             "pieces (or unused vertices)")
        self.segmentation_ = seg
        self.bands_ = {c: cut_open_band(seg, c, V) for c in seg.names if seg.parents[c]}
        self._build_slots(seg, faces)
        K, n_bad = triangle_stiffness(V, faces)
        if n_bad:
            warnings.warn(f"PartStitcher: {n_bad} degenerate template triangles; their "
                          "cotangent weights were clipped", RuntimeWarning, stacklevel=2)
        corner_op = _corner_operator(K, faces, seg.n_vertices)
        select = sp.csr_matrix((np.ones(len(self.base_slots_)),
                                (np.arange(len(self.base_slots_)), self.base_slots_)),
                               shape=(len(self.base_slots_), self.n_slots_))
        self.base_operator_ = (corner_op @ select).tocsr()
        self.band_operators_ = {c: corner_op[:, idx].tocsr()
                                for c, idx in self.band_corner_index_.items()}
        self.band_parent_slots_ = {c: self.base_slots_[idx]
                                   for c, idx in self.band_corner_index_.items()}
        rows = np.repeat(faces, 3, axis=1).ravel()
        cols = np.tile(faces, (1, 3)).ravel()
        self.laplacian_ = sp.csr_matrix((K.ravel(), (rows, cols)),
                                        shape=(seg.n_vertices,) * 2)
        in_band = np.zeros(seg.n_vertices, bool)
        for c in self.bands_:
            in_band[seg.bands[c]] = True
        core = np.setdiff1d(seg.parts[seg.root], np.flatnonzero(in_band))
        self.anchor_ = int(core[0]) if len(core) else int(np.flatnonzero(~in_band)[0])
        self.candidates_ = np.concatenate(
            [bg.vertices[np.unique(bg.wedge_vertex)] for bg in self.bands_.values()]
        ).astype(np.int64) if self.bands_ else np.zeros(0, np.int64)
        self.candidate_pos_ = np.full(seg.n_vertices, -1)
        self.candidate_pos_[self.candidates_] = np.arange(len(self.candidates_))
        self.cost_scale_ = {c: self.epsilon * _mean_edge(V, bg) for c, bg in self.bands_.items()}
        self._solver = None
        self._get_solver()
        return self

    def _build_slots(self, seg: Segmentation, faces: np.ndarray) -> None:
        """Where each face corner reads its position in the stacked part instances."""
        offsets, start = {}, 0
        for name in seg.names:
            offsets[name] = start
            start += len(seg.parts[name])
        self.part_offsets_ = offsets
        self.n_slots_ = start
        owner = np.full(len(faces), -1)
        names = seg.names
        for i, name in enumerate(names):
            owner[seg.part_faces[name]] = np.where(owner[seg.part_faces[name]] < 0, i,
                                                   owner[seg.part_faces[name]])
        band_of_face = {}
        for c in self.bands_:
            band_of_face[c] = seg.band_faces[c]
            owner[seg.band_faces[c]] = names.index(seg.parents[c])
        slots = np.empty(faces.shape, np.int64)
        for i, name in enumerate(names):
            fi = np.flatnonzero(owner == i)
            slots[fi] = offsets[name] + np.searchsorted(seg.parts[name], faces[fi])
        self.base_slots_ = slots.ravel()
        self.band_corner_index_ = {}
        self.band_child_slots_ = {}
        for c, fi in band_of_face.items():
            self.band_corner_index_[c] = (3 * fi[:, None] + np.arange(3)).ravel()
            self.band_child_slots_[c] = (offsets[c] + np.searchsorted(seg.parts[c],
                                                                      faces[fi])).ravel()
        self.band_slots_ = {
            c: (offsets[seg.parents[c]] + np.searchsorted(seg.parts[seg.parents[c]], bg.vertices),
                offsets[c] + np.searchsorted(seg.parts[c], bg.vertices))
            for c, bg in self.bands_.items()
        }

    def _get_solver(self) -> _MergeSolver:
        if getattr(self, "_solver", None) is None:
            self._solver = _MergeSolver(self.laplacian_, self.anchor_, self.candidates_)
        return self._solver

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_solver"] = None  # SuperLU handle and the dense inverse columns: rebuilt lazily
        return state

    def factorize(self) -> PartStitcher:
        """Build the factorised merge system now (otherwise on the first :meth:`stitch`).

        Worth calling once before stitching from several threads, which would otherwise
        each build it. Pickling drops the factorisation; it is rebuilt on use.
        """
        if not hasattr(self, "segmentation_"):
            raise RuntimeError("PartStitcher is not fitted; call fit first")
        self._get_solver()
        return self

    def without_alignment(self) -> PartStitcher:
        """This fitted stitcher with ``align_children=False``, sharing its factorisation.

        For parts whose children are already placed (e.g. corrected after placement).
        ``copy.copy`` or ``clone`` would go through pickling or refitting and drop or
        rebuild the factorised merge system; this copy shares it.
        """
        self.factorize()
        stitcher = copy.copy(self)
        stitcher.__dict__["_solver"] = self._solver
        stitcher.align_children = False
        return stitcher

    # ---------------------------------------------------------------- per frame
    def check_parts(self, parts: dict) -> dict:
        """Validate predicted parts: every part, the same frame count, finite coordinates.

        Parameters
        ----------
        parts : dict
            Part name -> ``(n_frames, n_part_vertices, 3)`` (or one frame, 2-D) in
            ``segmentation_.parts[name]`` order.

        Returns
        -------
        dict
            Part name -> float array of shape ``(n_frames, n_part_vertices, 3)``.

        Raises
        ------
        ValueError
            Naming the missing part, the wrong shape or the non-finite part.
        """
        if not hasattr(self, "segmentation_"):
            raise RuntimeError("PartStitcher is not fitted; call fit first")
        seg = self.segmentation_
        missing = [n for n in seg.names if n not in parts]
        if missing:
            raise ValueError(f"parts: missing part(s) {missing}; expected {seg.names}")
        out, n_frames = {}, None
        for name in seg.names:
            p = np.asarray(parts[name], float)
            if p.ndim == 2:
                p = p[None]
            if p.ndim != 3 or p.shape[1:] != (len(seg.parts[name]), 3):
                raise ValueError(
                    f"parts[{name!r}] must have shape (n_frames, {len(seg.parts[name])}, 3); "
                    f"got {np.shape(parts[name])}"
                )
            if n_frames is None:
                n_frames = p.shape[0]
            elif p.shape[0] != n_frames:
                raise ValueError(f"parts[{name!r}] has {p.shape[0]} frames, others {n_frames}")
            if not np.all(np.isfinite(p)):
                raise ValueError(f"parts[{name!r}] contains NaN or infinite coordinates")
            out[name] = p
        return out

    def place(self, parts: dict) -> dict:
        """The parts with the children aligned to their parents (if ``align_children``)."""
        parts = self.check_parts(parts)
        return align_children(parts, self.segmentation_) if self.align_children else parts

    def raw_merge(self, parts: dict) -> np.ndarray:
        """Placed parts merged by averaging overlap vertices: ``(n_frames, n_vertices, 3)``."""
        return raw_merge(self.place(parts), self.segmentation_)

    def stitch(self, parts: dict, return_curves: bool = False):
        """Seamless merge of the parts, frame by frame.

        Parameters
        ----------
        parts : dict
            Part name -> ``(n_frames, n_part_vertices, 3)`` (or one frame, 2-D).
        return_curves : bool, default=False
            Also return, per frame, child name -> seam loop (global vertex ids, ordered).

        Returns
        -------
        vertices : ndarray of shape (n_frames, n_vertices, 3)
        curves : list of dict, only if ``return_curves``
        """
        placed = self.place(parts)
        seg = self.segmentation_
        stacked = np.concatenate([placed[n] for n in seg.names], axis=1)
        n_frames = stacked.shape[0]
        solver = self._get_solver()
        slots_t = np.ascontiguousarray(stacked.transpose(1, 0, 2))   # (n_slots, n, 3)
        # Right-hand side with every band triangle owned by the parent, then the change
        # of owner on each band's child side.
        rhs = self.base_operator_ @ slots_t.reshape(len(slots_t), -1)
        seams = [[] for _ in range(n_frames)]   # per frame: (global ids, values)
        curves = [{} for _ in range(n_frames)]
        for c, bg in self.bands_.items():
            p_slot, c_slot = self.band_slots_[c]
            pp, cc = stacked[:, p_slot], stacked[:, c_slot]
            costs = np.linalg.norm(pp - cc, axis=2) + self.cost_scale_[c]
            loops, _ = cheapest_closed_curves(bg, costs)
            child_corner = np.repeat(band_sides_batch(bg, loops), 3, axis=1).T  # (corners, n)
            delta = slots_t[self.band_child_slots_[c]] - slots_t[self.band_parent_slots_[c]]
            delta *= child_corner[:, :, None]
            rhs += self.band_operators_[c] @ delta.reshape(len(delta), -1)
            for f, loop in enumerate(loops):
                seams[f].append((bg.vertices[loop], 0.5 * (pp[f, loop] + cc[f, loop])))
                curves[f][c] = bg.vertices[loop]
        rhs = np.delete(rhs, self.anchor_, axis=0)
        y = _solve_in_blocks(solver.lu, rhs).reshape(-1, n_frames, 3)
        out = self._apply_seams(y, seams, solver, placed)
        return (out, curves) if return_curves else out

    def _apply_seams(self, y, seams, solver, placed) -> np.ndarray:
        seg = self.segmentation_
        n_frames = y.shape[1]
        out = np.empty((n_frames, seg.n_vertices, 3))
        if not self.bands_:
            # No seam: only the translation is free; match the root's centroid.
            x = np.insert(y, self.anchor_, 0.0, axis=0).transpose(1, 0, 2)
            root = placed[seg.root]
            shift = root.mean(axis=1) - x[:, seg.parts[seg.root]].mean(axis=1)
            return x + shift[:, None]
        lam = np.zeros((len(self.candidates_), n_frames, 3))
        trans = np.zeros((n_frames, 3))
        for f in range(n_frames):
            ids = np.concatenate([s[0] for s in seams[f]])
            vals = np.concatenate([s[1] for s in seams[f]])
            q = self.candidate_pos_[ids]
            k = len(q)
            A = np.zeros((k + 1, k + 1))
            A[:k, :k] = solver.Zq[np.ix_(q, q)]
            A[:k, k] = A[k, :k] = -1.0
            b = np.zeros((k + 1, 3))
            b[:k] = y[solver.candidates[q], f] - vals
            sol = scipy.linalg.solve(A, b, assume_a="sym", check_finite=False)
            lam[q, f] = sol[:k]
            trans[f] = sol[k]
        x = y + trans[None] - (solver.Z @ lam.reshape(len(lam), -1)).reshape(y.shape)
        out[:] = np.insert(x, self.anchor_, trans, axis=0).transpose(1, 0, 2)
        return out


def _solve_in_blocks(lu, rhs: np.ndarray, block: int = 12) -> np.ndarray:
    """SuperLU back substitution a few columns at a time.

    Measured on the 5000-vertex body: 4 frames (12 columns) per call is about twice as
    fast per frame as 32 frames per call (the wide right-hand side falls out of cache).
    """
    out = np.empty_like(rhs)
    for start in range(0, rhs.shape[1], block):
        out[:, start:start + block] = lu.solve(np.ascontiguousarray(rhs[:, start:start + block]))
    return out


def _mean_edge(V: np.ndarray, bg: BandGraph) -> float:
    edges, _ = mesh_edges(bg.local_faces)
    p = V[bg.vertices]
    return float(np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1).mean())


# --------------------------------------------------------------------------- example mesh
def tube_mesh(n_around: int = 12, heights=None, radius: float = 0.3):
    """A closed capsule-like tube along z: rings of ``n_around`` vertices plus two poles.

    Returns ``(vertices, faces, rings)`` with ``rings[i]`` the ordered vertex loop of
    ring ``i`` (bottom to top). Used by the examples and tests.
    """
    h = np.linspace(-1.0, 1.0, 15) if heights is None else np.asarray(heights, float)
    n_r = len(h)
    ang = 2 * np.pi * np.arange(n_around) / n_around
    ring_v = np.stack([np.repeat(radius * np.ones(n_r), n_around) * np.tile(np.cos(ang), n_r),
                       np.repeat(radius * np.ones(n_r), n_around) * np.tile(np.sin(ang), n_r),
                       np.repeat(h, n_around)], axis=1)
    bottom, top = n_r * n_around, n_r * n_around + 1
    V = np.vstack([ring_v, [[0, 0, h[0] - radius]], [[0, 0, h[-1] + radius]]])
    rings = [np.arange(i * n_around, (i + 1) * n_around) for i in range(n_r)]
    F = []
    for i in range(n_r - 1):
        a, b = rings[i], rings[i + 1]
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        F.append(np.stack([a, a1, b1], 1))
        F.append(np.stack([a, b1, b], 1))
    F.append(np.stack([np.full(n_around, bottom), np.roll(rings[0], -1), rings[0]], 1))
    F.append(np.stack([np.full(n_around, top), rings[-1], np.roll(rings[-1], -1)], 1))
    return V, np.vstack(F).astype(np.int64), rings
