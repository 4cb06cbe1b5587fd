"""Body-part segmentation with overlap bands.

A segmentation splits one subject's mesh into parts arranged in a tree (the torso is the
root; arms and legs are its children). Each joint between a parent part and a child part
is given by two closed, disjoint vertex loops on the mesh, the *parent-side* loop and the
*child-side* loop. Cutting the mesh along all loops leaves one region per part ("core")
and one region per joint ("band"); the band, a cylinder between its two loops, belongs to
both parts. This is the input format the paper's users give (its Figure 2).

:func:`segment_from_curves` cuts the mesh along such loops; :func:`segment_from_labels`
finds the loops from painted part labels first (the band growth is in the private
``_segment_labels`` module) and then cuts the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from sklmotion._io_segmentation import parents_from_labels
from sklmotion._mesh import edge_ids, mesh_edges
from sklmotion._segment_labels import face_components, label_curves

__all__ = ["Segmentation", "segment_from_curves", "segment_from_labels", "mesh_edges",
           "parents_from_labels"]


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Parts of one mesh topology, with their overlap bands and delimiting loops.

    Attributes
    ----------
    n_vertices : int
    faces : ndarray of shape (n_faces, 3)
    parents : dict
        Part name -> parent part name (``None`` for the root); the root comes first and
        parents precede their children.
    parts : dict
        Part name -> sorted vertex indices, overlap bands included.
    part_faces : dict
        Part name -> indices into ``faces`` of the part's triangles.
    bands : dict
        Child part name -> sorted vertex indices of the band it shares with its parent.
    band_faces : dict
        Child part name -> indices into ``faces`` of the band's triangles.
    loops : dict
        Child part name -> ``(parent_side_loop, child_side_loop)``, ordered closed vertex
        loops bounding the band.
    """

    n_vertices: int
    faces: np.ndarray
    parents: dict
    parts: dict
    part_faces: dict
    bands: dict
    band_faces: dict
    loops: dict

    @property
    def names(self) -> list[str]:
        """Part names, root first, parents before children."""
        return list(self.parents)

    @property
    def root(self) -> str:
        return next(n for n, p in self.parents.items() if p is None)

    def children(self, name: str) -> list[str]:
        return [n for n, p in self.parents.items() if p == name]

    def submesh(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The part as its own mesh: ``(vertex_indices, local_faces)``.

        ``local_faces`` index into ``vertex_indices``.
        """
        idx = self.parts[name]
        remap = np.full(self.n_vertices, -1, dtype=np.int64)
        remap[idx] = np.arange(len(idx))
        return idx, remap[self.faces[self.part_faces[name]]]

    @classmethod
    def whole_body(cls, n_vertices: int, faces: np.ndarray | None = None,
                   name: str = "body") -> Segmentation:
        """A one-part segmentation covering the whole mesh (no bands)."""
        f = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces, np.int64)
        return cls(int(n_vertices), f, {name: None},
                   {name: np.arange(int(n_vertices))}, {name: np.arange(len(f))}, {}, {}, {})

    def __repr__(self) -> str:
        sizes = ", ".join(f"{n}={len(v)}" for n, v in self.parts.items())
        return f"Segmentation(n_vertices={self.n_vertices}, parts: {sizes})"


def _check_loop(loop, label: str, edges: np.ndarray, n_vertices: int) -> np.ndarray:
    loop = np.asarray(loop)
    if loop.ndim != 1 or len(loop) < 3:
        raise ValueError(f"loop {label}: needs at least 3 vertices as a 1-D index array")
    if not np.issubdtype(loop.dtype, np.integer):
        raise ValueError(f"loop {label}: vertex indices must be integers")
    loop = loop.astype(np.int64)
    if loop.min() < 0 or loop.max() >= n_vertices:
        raise ValueError(f"loop {label}: vertex index out of range [0, {n_vertices - 1}]")
    if len(np.unique(loop)) != len(loop):
        raise ValueError(f"loop {label}: not simple, it visits a vertex twice")
    if loop[0] == loop[-1]:
        raise ValueError(f"loop {label}: do not repeat the first vertex at the end")
    pairs = np.stack([loop, np.roll(loop, -1)], axis=1)
    ids = edge_ids(edges, n_vertices, pairs)
    if np.any(ids < 0):
        k = int(np.flatnonzero(ids < 0)[0])
        raise ValueError(
            f"loop {label}: not closed along mesh edges, vertices {pairs[k, 0]} and "
            f"{pairs[k, 1]} (positions {k} and {(k + 1) % len(loop)}) are not adjacent"
        )
    return ids


def segment_from_curves(
    n_vertices: int,
    faces: np.ndarray,
    parents: dict,
    curves: dict,
) -> Segmentation:
    """Segment a mesh into overlapping parts from two closed curves per joint.

    Parameters
    ----------
    n_vertices : int
    faces : array-like of shape (n_faces, 3)
        A closed 2-manifold triangle mesh (genus 0 for the usual body tree).
    parents : dict
        Part name -> parent name, ``None`` for the single root.
    curves : dict
        Child part name -> ``(parent_side_loop, child_side_loop)``: two ordered closed
        vertex loops (consecutive vertices, and last and first, joined by mesh edges; the
        first vertex not repeated) that bound the band shared by the child and its parent.

    Returns
    -------
    Segmentation

    Raises
    ------
    ValueError
        Naming the loop: not closed along edges, not simple, shared with another loop,
        not separating the mesh, swapped sides, or a band that is not a cylinder.
    """
    n_vertices = int(n_vertices)
    faces = _check_faces(faces, n_vertices)
    children = _check_tree(parents)
    if set(curves) != set(children):
        raise ValueError(
            f"curves must be given for exactly the child parts {sorted(children)}; "
            f"got {sorted(curves)}"
        )
    order = _topological(parents)
    edges, face_edge = mesh_edges(faces)
    edge_faces = np.bincount(face_edge.ravel(), minlength=len(edges))
    loop_ids: dict[tuple[str, int], np.ndarray] = {}
    owner = np.full(n_vertices, -1)
    labels = [(c, s) for c in children for s in (0, 1)]
    for c in children:
        try:
            _, _ = curves[c]
        except (TypeError, ValueError):
            raise ValueError(
                f"curves[{c!r}] must be a pair (parent_side_loop, child_side_loop)"
            ) from None
    for li, (c, s) in enumerate(labels):
        label = _loop_label(c, s)
        ids = _check_loop(curves[c][s], label, edges, n_vertices)
        if np.any(edge_faces[ids] != 2):
            raise ValueError(f"loop {label}: runs along a boundary or non-manifold edge")
        loop = np.asarray(curves[c][s], dtype=np.int64)
        clash = owner[loop]
        if np.any(clash >= 0):
            oc, os_ = labels[int(clash[clash >= 0][0])]
            raise ValueError(
                f"loop {label} intersects loop {os_} of part {oc!r}: they share a vertex"
            )
        owner[loop] = li
        loop_ids[(c, s)] = ids

    all_faces = np.ones(len(faces), dtype=bool)
    for (c, s), ids in loop_ids.items():
        alone = np.zeros(len(edges), dtype=bool)
        alone[ids] = True
        if len(np.unique(face_components(all_faces, face_edge, len(edges), alone))) < 2:
            raise ValueError(
                f"loop {_loop_label(c, s)} does not separate the mesh into two sides "
                "(on a mesh of genus > 0 a loop around a handle does not)"
            )

    # Face regions: faces joined across every edge that lies on no loop.
    cut = np.zeros(len(edges), dtype=bool)
    for ids in loop_ids.values():
        cut[ids] = True
    f_idx = np.repeat(np.arange(len(faces)), 3)
    e_idx = face_edge.ravel()
    keep = ~cut[e_idx]
    inc = sp.csr_matrix((np.ones(keep.sum()), (f_idx[keep], e_idx[keep])),
                        shape=(len(faces), len(edges)))
    adj = inc @ inc.T
    n_reg, region = connected_components(adj, directed=False)
    expected = 2 * len(children) + 1
    # Regions on each side of each loop.
    edge_to_faces = sp.csr_matrix((np.ones(len(f_idx)), (e_idx, f_idx)),
                                  shape=(len(edges), len(faces)))
    sides = {}
    for (c, s), ids in loop_ids.items():
        regs = np.unique(region[edge_to_faces[ids].indices])
        label = _loop_label(c, s)
        if len(regs) != 2:
            raise ValueError(f"loop {label} does not separate the mesh into two sides")
        sides[(c, s)] = set(regs.tolist())
    if n_reg != expected:
        raise ValueError(
            f"cutting along the {len(labels)} loops gives {n_reg} regions, expected "
            f"{expected}: a loop does not separate the mesh or two loops cross"
        )
    band_region = {}
    for c in children:
        common = sides[(c, 0)] & sides[(c, 1)]
        if len(common) != 1:
            raise ValueError(
                f"the two loops of part {c!r} do not bound one band between them"
            )
        band_region[c] = common.pop()
    core = _assign_cores(parents, children, sides, band_region, n_reg)
    faces_of = {r: np.flatnonzero(region == r) for r in range(n_reg)}
    part_faces, parts, bands, band_faces = {}, {}, {}, {}
    for name in order:
        regs = [core[name]]
        if parents[name] is not None:
            regs.append(band_region[name])
        regs += [band_region[c] for c in children if parents[c] == name]
        fi = np.sort(np.concatenate([faces_of[r] for r in regs]))
        part_faces[name] = fi
        parts[name] = np.unique(faces[fi])
    for c in children:
        fi = faces_of[band_region[c]]
        bf = faces[fi]
        n_v = len(np.unique(bf))
        n_e = len(mesh_edges(bf)[0])
        if n_v - n_e + len(bf) != 0:
            raise ValueError(
                f"the band of part {c!r} between its two loops is not a cylinder "
                f"(Euler characteristic {n_v - n_e + len(bf)}, expected 0)"
            )
        band_faces[c] = np.sort(fi)
        bands[c] = np.unique(bf)
    loops = {c: (np.asarray(curves[c][0], np.int64), np.asarray(curves[c][1], np.int64))
             for c in children}
    ordered_parents = {n: parents[n] for n in order}
    return Segmentation(n_vertices, faces, ordered_parents, parts, part_faces, bands,
                        band_faces, {c: loops[c] for c in order if c in loops})


def segment_from_labels(
    n_vertices: int,
    faces: np.ndarray,
    labels,
    parents: dict,
    band_width: float = 3,
    *,
    vertices: np.ndarray | None = None,
    labels_on: str = "auto",
) -> Segmentation:
    """Segment a mesh into overlapping parts from painted part labels.

    For users who painted the parts in a 3D tool: each label region is one part, each
    boundary between a child's region and its parent's region is one joint. The overlap
    band is grown from that boundary by ``band_width`` on *both* sides; the two loops
    bounding the band then go through :func:`segment_from_curves`, exactly like curves
    given by hand.

    Parameters
    ----------
    n_vertices : int
    faces : array-like of shape (n_faces, 3)
        A closed genus-0 triangle mesh.
    labels : array-like of shape (n_vertices,) or (n_faces,)
        Part per vertex or per face: part names (the keys of ``parents``) or integer
        indices into ``list(parents)``. Per-vertex labels become per-face labels by
        majority over the face's three corners; a face whose three corners all differ
        takes the label of its corner that comes first in ``list(parents)``.
    parents : dict
        Part name -> parent name, ``None`` for the single root.
    band_width : float, default=3
        How far the band reaches into each of the two parts, measured from the label
        boundary along mesh edges. Without ``vertices`` it counts edge rings: every
        triangle with a corner fewer than ``band_width`` edges away from the boundary
        joins the band, so ``band_width=1`` adds one ring of triangles on each side.
        With ``vertices`` it is a distance in mesh units along edges (Dijkstra); the
        triangles touching the boundary always join, so each side has at least one ring.
        Where the boundaries of two joints come closer than twice ``band_width`` (the
        two hips at the crotch of a body whose thighs nearly touch) each band is
        narrowed locally: a vertex joins only the band of the joint whose boundary is
        strictly nearest, so the two bands stop short of each other there and keep
        their full width elsewhere. Every band stays a cylinder between its two loops.
        The default of 3 rings comes from transfers between realistic bodies (4000 to
        9000 vertices, painted labels, 20 motion/direction cases): against one ring the
        shape error fell by 26 % on average (geometric mean) and on every case; 2 rings
        gave -13 %, 4 rings -30 % but up to 5 % worse on one case. Wider bands re-attach
        the limbs more steadily.
    vertices : array-like of shape (n_vertices, 3), optional
        Vertex positions; switches ``band_width`` to mesh units.
    labels_on : {"auto", "vertices", "faces"}, default="auto"
        Whether ``labels`` are per vertex or per face; "auto" decides by length.

    Returns
    -------
    Segmentation

    Raises
    ------
    ValueError
        Naming the part: a label region painted in several pieces, two touching
        regions that are not parent and child, a boundary with its parent that is
        missing or not a single closed loop, bands that swallow a part (every vertex of
        the part is closer than ``band_width`` to one of its joints), or a band that
        still reaches another part or overlaps another band.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> mesh = trimesh.creation.uv_sphere(radius=1.0, count=[16, 16])
    >>> labels = np.where(mesh.vertices[:, 2] > 0.3, "cap", "body")
    >>> seg = segment_from_labels(len(mesh.vertices), mesh.faces, labels,
    ...                           {"body": None, "cap": "body"}, band_width=1)
    >>> seg.names, len(seg.loops["cap"])
    (['body', 'cap'], 2)
    """
    n_vertices = int(n_vertices)
    faces = _check_faces(faces, n_vertices)
    children = _check_tree(parents)
    curves = label_curves(n_vertices, faces, labels, parents, children, band_width,
                          vertices, labels_on)
    return segment_from_curves(n_vertices, faces, parents, curves)



def _loop_label(child: str, side: int) -> str:
    return f"{side} ({'parent' if side == 0 else 'child'} side) of part {child!r}"


def _check_faces(faces, n_vertices: int) -> np.ndarray:
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"faces must have shape (n_faces, 3); got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError("faces must hold integer vertex indices")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= n_vertices:
        raise ValueError(
            f"faces index vertex {int(f.max()) if f.max() >= n_vertices else int(f.min())}, "
            f"out of range for n_vertices={n_vertices}"
        )
    return f


def _check_tree(parents: dict) -> list[str]:
    """Validate the part tree; return the child (non-root) part names."""
    if not isinstance(parents, dict) or not parents:
        raise ValueError("parents must be a non-empty dict part name -> parent name or None")
    roots = [n for n, p in parents.items() if p is None]
    if len(roots) != 1:
        raise ValueError(f"the part tree needs exactly one root (parent None); got {roots}")
    for child, par in parents.items():
        if par is not None and par not in parents:
            raise ValueError(f"part {child!r} has unknown parent {par!r}")
    _topological(parents)
    return [n for n, p in parents.items() if p is not None]


def _subtree_sizes(parents: dict) -> dict:
    sizes = dict.fromkeys(parents, 1)
    for name in reversed(_topological(parents)):
        if parents[name] is not None:
            sizes[parents[name]] += sizes[name]
    return sizes


def _region_component_size(start: int, blocked: int, adjacency: dict) -> int:
    """Number of regions reachable from ``start`` without entering ``blocked``."""
    seen, stack = {start}, [start]
    while stack:
        for nxt in adjacency[stack.pop()]:
            if nxt != blocked and nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return len(seen)


def _assign_cores(parents, children, sides, band_region, n_regions) -> dict:
    """Map each part to its core region, checking each joint's loop order.

    Cutting along all loops gives a tree of regions (cores and bands) with the same
    shape as the part tree. Removing a child's band splits it in two; the side holding
    the child's subtree has ``2 * subtree_size - 1`` regions. When the two sides differ
    in size that tells which loop is on the child side, so a swapped pair is reported on
    the joint it belongs to (not on a later joint that merely disagrees with it).
    """
    adjacency: dict[int, set] = {r: set() for r in range(n_regions)}
    for a, b in (tuple(v) for v in sides.values()):
        adjacency[a].add(b)
        adjacency[b].add(a)
    subtree = _subtree_sizes(parents)
    n_parts = len(parents)
    outer = {}
    for c in children:
        b = band_region[c]
        (out0,) = sides[(c, 0)] - {b}
        (out1,) = sides[(c, 1)] - {b}
        for s, other in ((0, out0), (1, out1)):
            if other in band_region.values():
                raise ValueError(
                    f"loop {_loop_label(c, s)} touches another band directly: give each "
                    "joint's loops around its own part boundary"
                )
        want_child = 2 * subtree[c] - 1
        want_parent = 2 * (n_parts - subtree[c]) - 1
        got0 = _region_component_size(out0, b, adjacency)
        got1 = _region_component_size(out1, b, adjacency)
        if (got0, got1) != (want_parent, want_child):
            if (got0, got1) == (want_child, want_parent):
                raise ValueError(
                    f"the loops of part {c!r} are swapped: loop 0 must be on the side of "
                    f"the parent {parents[c]!r} and loop 1 on the side of {c!r}; give "
                    "curves as (parent_side_loop, child_side_loop)"
                )
            raise ValueError(
                f"the loops of part {c!r} do not match the part tree: beyond its band the "
                f"parent side holds {got0} regions and the child side {got1}, expected "
                f"{want_parent} and {want_child}"
            )
        outer[c] = (out0, out1)
    core: dict[str, int] = {}
    for c in children:
        for name, region in ((parents[c], outer[c][0]), (c, outer[c][1])):
            if core.setdefault(name, region) != region:
                raise ValueError(
                    f"the loops of part {c!r} are inconsistent with the part tree: part "
                    f"{name!r} would have two separate core regions (check that each pair "
                    "is (parent-side loop, child-side loop) and that the tree is right)"
                )
    owners: dict[int, str] = {}
    for name, region in core.items():
        if owners.setdefault(region, name) != name:
            raise ValueError(
                f"parts {owners[region]!r} and {name!r} get the same core region: the "
                "loops do not match the part tree"
            )
    return core


def _topological(parents: dict) -> list[str]:
    order, seen = [], set()

    def visit(n, stack=()):
        if n in seen:
            return
        if n in stack:
            raise ValueError(f"the part tree has a cycle through {n!r}")
        p = parents[n]
        if p is not None:
            visit(p, stack + (n,))
        seen.add(n)
        order.append(n)

    for n in parents:
        visit(n)
    return order
