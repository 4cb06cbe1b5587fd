"""Left-right mirrored motions: twice the training poses from the same captures.

A person's body is nearly symmetric about its sagittal plane, so every captured motion
has a mirror image the person could have performed: a lunge on the other leg, a wave of
the other arm, a turn the other way. :class:`~sklmotion.MotionTransfer` (``mirror``)
adds the mirror image of every training pair, both subjects mirrored, to what its
encoders and regressor learn, so that an unseen motion that does with the left arm what
a training motion did with the right one is not far from the training poses.

Mirroring a motion needs, per vertex, the point of the surface where its mirror image
lies (:func:`mirror_map`), found once on a pose of the subject that is itself symmetric
(a rest pose: standing, arms in a T or an A); in any other pose the two sides are not
where each other's mirror image is. Without a rest pose, :func:`symmetric_frame`
finds the captured frame nearest its mirror image (a calibration T-pose at the start of
a take, or a moment of standing still). :func:`symmetry_plane` finds the plane,
:func:`mirror_frames` and :func:`mirror_sequence` mirror frames.

Examples
--------
>>> import numpy as np
>>> from sklmotion.mirror import mirror_frames, mirror_map
>>> # a box from x = -1 to 1: its own mirror image about the plane x = 0
>>> V = np.array([[x, y, z] for x in (-1, 1) for y in (0, 1) for z in (0, 1)], float)
>>> F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
...               [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
>>> m = mirror_map(V, F)
>>> np.round(np.abs(m.normal), 6).tolist(), round(m.residual, 6)
([1.0, 0.0, 0.0], 0.0)
>>> bool(np.allclose(mirror_frames(V[None], m)[0], V))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from sklmotion.segmentation import Segmentation
from sklmotion.sequence import MeshSequence

__all__ = ["MirrorMap", "SYMMETRY_TOLERANCE", "symmetry_plane", "mirror_map", "symmetric_frame",
           "mirror_frames", "mirror_sequence"]

#: A pose whose mirror image is further than this from it (RMS distance over its size,
#: ``MirrorMap.residual`` over its largest extent) is not symmetric enough to mirror
#: motions with (:class:`~sklmotion.MotionTransfer`'s ``mirror``). Rest poses are
#: 0.02-0.06% off, calibration T-poses 0.3-0.4%, the most symmetric moments of walks
#: and jumps 0.7-1.1%.
SYMMETRY_TOLERANCE = 0.01

# vertices the plane search reads (closest points of the reflected ones on the mesh)
_PLANE_SAMPLES = 1500
# and those of the quicker search that ranks the frames of a capture (symmetric_frame)
_SCREEN_SAMPLES = 200
_SCREEN_ITERATIONS = 40


@dataclass(frozen=True)
class MirrorMap:
    """Where each vertex's mirror image lies on a subject's surface.

    Attributes
    ----------
    triangles : ndarray of int of shape (n_vertices, 3)
        The triangle holding each vertex's mirror image.
    weights : ndarray of shape (n_vertices, 3)
        Its barycentric coordinates in that triangle.
    normal : ndarray of shape (3,)
        Unit normal of the symmetry plane.
    offset : float
        The plane is ``x @ normal == offset``.
    residual : float
        RMS distance of the reflected vertices from the points they were mapped to: how
        far the pose the map was found on is from symmetric (mesh units).
    partners : dict
        Part name -> the part its mirror image lies on (``left_arm`` -> ``right_arm``).
    """

    triangles: np.ndarray
    weights: np.ndarray
    normal: np.ndarray
    offset: float
    residual: float
    partners: dict


def _reflect(points: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    return points - 2.0 * (points @ normal - offset)[..., None] * normal


def symmetry_plane(vertices, faces, random_state=0) -> tuple[np.ndarray, float, float]:
    """The plane a mesh is most nearly symmetric about.

    Starting from each of the three principal axes of the vertices as the normal, the
    plane is moved (two tilts and a shift, Nelder-Mead) to bring the reflected vertices
    (a random subset of at most 1500) closest to the surface (sampled at its vertices
    and triangle centroids); the best of the three wins.

    Parameters
    ----------
    vertices : array-like of shape (n_vertices, 3)
        A symmetric pose of the body (a rest pose).
    faces : array-like of int of shape (n_faces, 3)
    random_state : int, default=0
        Picks the subset of vertices.

    Returns
    -------
    normal : ndarray of shape (3,)
    offset : float
        The plane is ``x @ normal == offset``.
    residual : float
        RMS distance of the reflected subset from those surface samples.
    """
    return _candidate_planes(vertices, faces, random_state)[0]


def _candidate_planes(vertices, faces, random_state, n_samples: int = _PLANE_SAMPLES,
                      max_iter: int = 400, accept=None, n_starts: int = 3) -> list:
    """Each principal axis of the vertices as the start of a plane search, the planes
    found ``(normal, offset, residual)``, best first (see :func:`symmetry_plane`).
    With ``accept(normal, offset)``, only starting planes it accepts are searched from;
    of those, the ``n_starts`` that fit best at the start."""
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(random_state)
    sample = V[rng.choice(len(V), min(len(V), n_samples), replace=False)]
    centre = V.mean(axis=0)
    size = float(np.ptp(V, axis=0).max())
    # the surface sampled at its vertices and triangle centroids (a tree built once; the
    # exact closest points of the map come after)
    surface = cKDTree(np.vstack([V, V[F].mean(axis=1)]))

    def searched_from(axis):
        helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
        b1 = np.cross(axis, helper)
        b1 /= np.linalg.norm(b1)
        b2 = np.cross(axis, b1)

        def plane(p):
            n = axis + p[0] * b1 + p[1] * b2
            n /= np.linalg.norm(n)
            return n, float(n @ centre + p[2] * size)

        def cost(p):
            distance = surface.query(_reflect(sample, *plane(p)))[0]
            return float(np.sqrt(np.mean(distance ** 2)))

        return plane, cost

    starts = []
    for axis in np.linalg.svd(V - centre, full_matrices=False)[2]:
        plane, cost = searched_from(axis)
        if accept is None or accept(*plane(np.zeros(3))):
            starts.append((cost(np.zeros(3)), plane, cost))
    found_planes = []
    for _, plane, cost in sorted(starts, key=lambda s: s[0])[:n_starts]:
        start = np.zeros(3)
        simplex = np.array([start, [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.02]])
        found = minimize(cost, start, method="Nelder-Mead",
                         options={"initial_simplex": simplex, "xatol": 1e-6, "fatol": 1e-9,
                                  "maxiter": max_iter})
        found_planes.append((*plane(found.x), float(found.fun)))
    return sorted(found_planes, key=lambda p: p[2])


def _partners(V: np.ndarray, segmentation: Segmentation, normal, offset) -> dict | None:
    """Part name -> the part whose centroid is nearest its reflected centroid, if that
    pairs the parts off as a body's two sides do: the root part with itself, and, with
    limbs, some part with another (left with right; a plane through the front and the
    back keeps every part on its side); else None."""
    names = segmentation.names
    centres = np.array([V[np.asarray(segmentation.parts[p])].mean(axis=0) for p in names])
    mirrored = _reflect(centres, normal, offset)
    nearest = np.argmin(((mirrored[:, None] - centres[None]) ** 2).sum(axis=2), axis=1)
    partners = {p: names[k] for p, k in zip(names, nearest, strict=True)}
    paired = all(partners[partners[p]] == p for p in names) and \
        partners[segmentation.root] == segmentation.root
    swapped = len(names) == 1 or any(partners[p] != p for p in names)
    return partners if paired and swapped else None


def mirror_map(vertices, faces, segmentation: Segmentation | None = None,
               random_state=0) -> MirrorMap:
    """Per vertex, the point of the surface where its mirror image lies.

    Parameters
    ----------
    vertices : array-like of shape (n_vertices, 3)
        A symmetric pose of the subject (a rest pose).
    faces : array-like of int of shape (n_faces, 3)
    segmentation : Segmentation, optional
        With it, each part's vertices are mapped onto the part they mirror to (paired by
        their centroids: a hand held near a thigh maps onto the other hand, not onto the
        thigh), and the plane must swap the body's sides: of the planes
        :func:`symmetry_plane` tries, the best one that pairs some part with another
        (a slim body can be nearly as symmetric front to back).
    random_state : int, default=0
        See :func:`symmetry_plane`.

    Returns
    -------
    MirrorMap

    Raises
    ------
    ValueError
        When no plane pairs the parts off so.
    """
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n_vertices, 3); got {V.shape}")
    if segmentation is None:
        segmentation = Segmentation.whole_body(len(V))
    planes = _candidate_planes(V, F, random_state)
    for normal, offset, _ in planes:  # the best plane that swaps the body's sides
        partners = _partners(V, segmentation, normal, offset)
        if partners is not None:
            break
    else:
        raise ValueError(
            "no plane the body is nearly symmetric about pairs its parts off as a body's "
            "sides (left with right, the root part with itself); the pose the map is "
            "found on must be a symmetric one, such as a rest pose")
    owner = np.empty(len(V), dtype=object)  # a band vertex goes with the child part
    for part in segmentation.names:
        owner[np.asarray(segmentation.parts[part])] = part
    surfaces = {}
    for part in set(owner):
        inside = np.zeros(len(V), dtype=bool)
        inside[np.asarray(segmentation.parts[partners[part]])] = True
        surfaces[part] = F[inside[F].all(axis=1)]
    triangles = np.zeros((len(V), 3), dtype=np.int64)
    points = np.zeros((len(V), 3))

    def project(idx, wanted):  # onto the surface of each vertex's partner part
        for part in set(owner[idx]):
            sub = owner[idx] == part
            _, nearest, on = igl.point_mesh_squared_distance(wanted[sub], V, surfaces[part])
            triangles[idx[sub]] = surfaces[part][nearest]
            points[idx[sub]] = on

    reflected = _reflect(V, normal, offset)
    project(np.arange(len(V)), reflected)
    _relax_collapsed(V, F, points, project)
    weights = igl.barycentric_coordinates(points, *(V[triangles[:, j]] for j in range(3)))
    squared = np.sum((points - reflected) ** 2, axis=1)
    return MirrorMap(triangles, weights, normal, float(offset),
                     float(np.sqrt(squared.mean())), partners)


def _relax_collapsed(V, F, points, project, min_ratio: float = 0.25, n_iter: int = 10):
    """Move the mirror images of the corners of triangles that shrink to less than
    ``min_ratio`` of their area (two sides triangulated differently: corners snapped
    onto one edge or vertex of the other side) towards their neighbours' images,
    projected back onto the surface, for up to ``n_iter`` rounds."""
    adjacency = igl.adjacency_matrix(F).tocsr()
    degree = np.maximum(np.asarray(adjacency.sum(axis=1)).ravel(), 1)
    rest = np.maximum(igl.doublearea(V, F), 1e-300)
    for _ in range(n_iter):
        collapsed = igl.doublearea(points, F) < min_ratio * rest
        if not collapsed.any():
            return
        corners = np.unique(F[collapsed])
        project(corners, (adjacency @ points)[corners] / degree[corners, None])


def symmetric_frame(sequences, segmentation: Segmentation | None = None,
                    max_candidates: int = 40, random_state=0) -> tuple[int, int, float]:
    """The captured frame whose pose is nearest its own mirror image.

    A rest pose is what :func:`mirror_map` is best found on; captures often hold a
    pose nearly as good (a calibration T-pose at the start of a take, a moment of
    standing still). Up to ``max_candidates`` frames spread over the motions (the first
    and last of each among them) are ranked by a quick plane search (a few hundred
    reflected vertices, :func:`symmetry_plane`'s measure), and the frames between
    the three best and their neighbours are searched by halving the step. So a
    symmetric pose is found at the start or end of a motion, or held for longer than
    the ranked frames' spacing (the motions' frames over ``max_candidates``); one
    passing frame between two posed ones may be missed.

    Parameters
    ----------
    sequences : list of MeshSequence
        One subject's motions (one mesh).
    segmentation : Segmentation, optional
        With it, only planes that swap the body's sides count (as in
        :func:`mirror_map`).
    max_candidates : int, default=40
        Frames ranked before the search around the best ones.
    random_state : int, default=0
        Picks the reflected vertices.

    Returns
    -------
    sequence : int
        Index of the motion in ``sequences``.
    frame : int
        Index of the frame in it.
    asymmetry : float
        RMS distance of its reflected vertices from its surface, over its size (its
        largest extent): about ``mirror_map(...).residual / size`` of that frame
        (infinite when no plane swaps its sides).

    Examples
    --------
    >>> from sklmotion.datasets import make_subject
    >>> from sklmotion.sequence import MeshSequence
    >>> body = make_subject(random_state=0)
    >>> lean = body.vertices + [0.0, 0.0, 0.2] * body.vertices[:, [1]]  # a leaning pose
    >>> seq = MeshSequence(np.stack([lean, body.vertices, lean]), body.faces, fps=25)
    >>> sequence, frame, asymmetry = symmetric_frame([seq], body.segmentation)
    >>> sequence, frame, bool(asymmetry < 0.005)
    (0, 1, True)
    """
    if not sequences:
        raise ValueError("symmetric_frame needs at least one sequence")
    faces = np.asarray(sequences[0].faces, dtype=np.int64)
    lengths = [q.n_frames for q in sequences]
    stride = max(1, int(np.ceil(sum(lengths) / max(int(max_candidates), 1))))
    scores: dict = {}

    def score(k: int, f: int) -> float:
        if (k, f) not in scores:
            scores[(k, f)] = _asymmetry(sequences[k].vertices[f], faces, segmentation,
                                        random_state)
        return scores[(k, f)]

    for k, n in enumerate(lengths):
        for f in sorted({*range(0, n, stride), n - 1}):
            score(k, f)
    best = sorted(scores, key=scores.get)[:3]
    for k, f in best:  # the frames between a good candidate and its neighbours
        step = stride // 2
        while step >= 1:
            f = min((g for g in (f - step, f, f + step) if 0 <= g < lengths[k]),
                    key=lambda g, k=k: score(k, g))
            step //= 2
    k, f = min(scores, key=scores.get)
    return k, f, scores[(k, f)]


def _asymmetry(vertices, faces, segmentation, random_state) -> float:
    """The quick plane search's residual over the body's size, searched from the
    principal axis whose plane fits best of those that swap the body's sides (any,
    without a segmentation); inf when none does."""
    V = np.asarray(vertices, dtype=float)
    size = max(float(np.ptp(V, axis=0).max()), 1e-300)

    def swaps_sides(normal, offset):
        return segmentation is None or _partners(V, segmentation, normal, offset) is not None

    planes = _candidate_planes(V, faces, random_state, _SCREEN_SAMPLES, _SCREEN_ITERATIONS,
                               accept=swaps_sides, n_starts=1)
    return planes[0][2] / size if planes else float("inf")


def mirror_frames(frames, mirror: MirrorMap) -> np.ndarray:
    """Frames ``(n_frames, n_vertices, 3)`` mirrored: each vertex moved to the reflection
    of where its mirror image lies in the frame (about the map's plane)."""
    X = np.asarray(frames, dtype=float)
    inside = np.einsum("fvjc,vj->fvc", X[:, mirror.triangles], mirror.weights)
    return _reflect(inside, mirror.normal, mirror.offset)


def mirror_sequence(sequence: MeshSequence, mirror: MirrorMap) -> MeshSequence:
    """:func:`mirror_frames` of a sequence, on the same mesh and at its frame rate (its
    name marked ``"(mirrored)"``; no metadata: what it holds may name a side)."""
    name = f"{sequence.name} (mirrored)" if sequence.name else "mirrored"
    return MeshSequence(mirror_frames(sequence.vertices, mirror), sequence.faces,
                        fps=sequence.fps, name=name)
