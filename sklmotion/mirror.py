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
where each other's mirror image is. :func:`symmetry_plane` finds the plane,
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

__all__ = ["MirrorMap", "symmetry_plane", "mirror_map", "mirror_frames", "mirror_sequence"]

# vertices the plane search reads (closest points of the reflected ones on the mesh)
_PLANE_SAMPLES = 1500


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


def _candidate_planes(vertices, faces, random_state) -> list:
    """Each principal axis of the vertices as the start of a plane search, the planes
    found ``(normal, offset, residual)``, best first (see :func:`symmetry_plane`)."""
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(random_state)
    sample = V[rng.choice(len(V), min(len(V), _PLANE_SAMPLES), replace=False)]
    centre = V.mean(axis=0)
    size = float(np.ptp(V, axis=0).max())
    # the surface sampled at its vertices and triangle centroids (a tree built once; the
    # exact closest points of the map come after)
    surface = cKDTree(np.vstack([V, V[F].mean(axis=1)]))
    found_planes = []
    for axis in np.linalg.svd(V - centre, full_matrices=False)[2]:
        helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
        b1 = np.cross(axis, helper)
        b1 /= np.linalg.norm(b1)
        b2 = np.cross(axis, b1)

        def plane(p, axis=axis, b1=b1, b2=b2):
            n = axis + p[0] * b1 + p[1] * b2
            n /= np.linalg.norm(n)
            return n, float(n @ centre + p[2] * size)

        def cost(p, plane=plane):
            n, d = plane(p)
            distance = surface.query(_reflect(sample, n, d))[0]
            return float(np.sqrt(np.mean(distance ** 2)))

        start = np.zeros(3)
        simplex = np.array([start, [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.02]])
        found = minimize(cost, start, method="Nelder-Mead",
                         options={"initial_simplex": simplex, "xatol": 1e-6, "fatol": 1e-9,
                                  "maxiter": 400})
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

    everything = np.arange(len(V))
    project(everything, _reflect(V, normal, offset))
    _relax_collapsed(V, F, points, project)
    weights = igl.barycentric_coordinates(points, *(V[triangles[:, j]] for j in range(3)))
    squared = np.sum((points - _reflect(V, normal, offset)) ** 2, axis=1)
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
