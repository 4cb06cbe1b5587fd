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

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from sklmotion._mesh import mesh_edges
from sklmotion.reconstruct._band_alignment import align_children
from sklmotion.reconstruct._band_alignment import band_alignments as band_alignments
from sklmotion.reconstruct._merge_system import (
    MergeSolver,
    corner_operator,
    solve_in_blocks,
    triangle_stiffness,
)
from sklmotion.reconstruct._seams import (
    BandGraph,
    band_sides,
    band_sides_batch,
    cheapest_closed_curve,
    cheapest_closed_curves,
    check_cylinder_band,
    cut_open_band,
)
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


# The seam search (_seams: band checks, the cut-open band, the cheapest closed loop, the
# band's sides), the placement of the children on their bands (_band_alignment) and the
# factorised merge system (_merge_system) live in private modules; this module holds the
# stitcher that runs them per frame. BandGraph is named from here, where it was defined
# before: fitted stitchers hold BandGraphs, and model files (skops, joblib) record a class
# by its module, so files saved earlier load and new ones keep the name.
BandGraph.__module__ = __name__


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
        corner_op = corner_operator(K, faces, seg.n_vertices)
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

    def _get_solver(self) -> MergeSolver:
        if getattr(self, "_solver", None) is None:
            self._solver = MergeSolver(self.laplacian_, self.anchor_, self.candidates_)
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
        y = solve_in_blocks(solver.lu, rhs).reshape(-1, n_frames, 3)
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
