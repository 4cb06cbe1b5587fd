"""Gravity, floor and feet of captured bodies: the ground-contact helpers of the placement.

Private module: the public names are re-exported by :mod:`sklmotion.placement`
(:func:`check_up_axis`, :func:`up_axis_and_floor`, :func:`find_feet`,
:func:`ground_contacts`, :func:`support_height`, :func:`swing_twist`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial.transform import Rotation

__all__ = [
    "check_up_axis",
    "up_axis_and_floor",
    "find_feet",
    "ground_contacts",
    "support_height",
    "through_floor",
    "swing_twist",
    "horizontal_basis",
    "sole_steps",
    "heading_rotation",
    "leg_weights",
    "holding_limb",
    "lock_feet",
]

_AXES = {"x": 0, "y": 1, "z": 2}


def check_up_axis(up_axis) -> np.ndarray | None:
    """The unit up vector of ``up_axis``: ``None`` (automatic), ``"x"``, ``"-y"``, ``"+z"``...,
    an axis index 0-2, or a 3-vector.

    Examples
    --------
    >>> check_up_axis("-y")
    array([-0., -1., -0.])
    >>> check_up_axis(None) is None
    True
    """
    if up_axis is None:
        return None
    if isinstance(up_axis, str):
        name = up_axis.strip().lower()
        sign = -1.0 if name.startswith("-") else 1.0
        name = name.lstrip("+-")
        if name not in _AXES:
            raise ValueError(f"up_axis must be None, 'x', 'y', 'z' (optionally signed, e.g. "
                             f"'-y'), an axis index or a 3-vector; got {up_axis!r}")
        return sign * np.eye(3)[_AXES[name]]
    if isinstance(up_axis, int | np.integer) and not isinstance(up_axis, bool):
        if up_axis not in (0, 1, 2):
            raise ValueError(f"up_axis index must be 0, 1 or 2; got {up_axis}")
        return np.eye(3)[int(up_axis)]
    v = np.asarray(up_axis, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) == 0:
        raise ValueError(f"up_axis as a vector must be 3 finite numbers, not all zero; got "
                         f"{up_axis!r}")
    return v / np.linalg.norm(v)


def up_axis_and_floor(frames, up_axis=None, floor=None) -> tuple[np.ndarray, float]:
    """Up direction and floor height of a subject, from its training frames.

    Automatic up axis: the coordinate axis along which the body is tallest (median over
    frames of each frame's extent); its sign points away from the *flat* end: the end
    whose vertices within 2% of the height of the extreme spread widest across the axis
    (median over frames). Standing on the floor, those are the two soles; at the top they
    are the crown of the head. (How much each extreme moves from frame to frame is no
    guide: on captured walks the lowest vertex, passing from heel to toe and from foot to
    foot, moves more per frame than the top of the head; 6 of 8 captured bodies' walks
    were turned upside down by it.)
    Automatic floor: the median over frames of each frame's lowest vertex height (most
    frames of a capture have a foot on the floor; a single sunken or noisy frame does
    not move the median).

    Parameters
    ----------
    frames : array-like of shape (n_frames, n_vertices, 3)
    up_axis : see :func:`check_up_axis`; given, it is used as is.
    floor : float, optional
        Given, it is used as is.

    Returns
    -------
    up : ndarray of shape (3,)
    floor : float

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> feet = rng.uniform([-.2, -.12, 0], [.2, .12, .01], (2, 40, 3))  # two soles' worth
    >>> head = rng.uniform([-.05, -.05, 1.6], [.05, .05, 1.7], (2, 40, 3))
    >>> body = rng.uniform([-.2, -.1, 0], [.2, .1, 1.7], (2, 200, 3))
    >>> up, floor = up_axis_and_floor(np.concatenate([feet, body, head], axis=1))
    >>> up.tolist(), round(floor, 3)
    ([0.0, 0.0, 1.0], 0.0)
    >>> up_axis_and_floor(-np.concatenate([feet, body, head], axis=1))[0].tolist()
    [-0.0, -0.0, -1.0]
    """
    F = np.asarray(frames, dtype=float)
    if F.ndim != 3 or F.shape[2] != 3 or F.shape[0] < 1:
        raise ValueError(f"frames must have shape (n_frames, n_vertices, 3); got {F.shape}")
    up = check_up_axis(up_axis)
    if up is None:
        lo, hi = F.min(axis=1), F.max(axis=1)  # (n_frames, 3)
        axis = int(np.argmax(np.median(hi - lo, axis=0)))
        h = F[..., axis]
        tol = 0.02 * float(np.median(hi[:, axis] - lo[:, axis]))
        across = np.delete(F, axis, axis=2)  # (n_frames, n_vertices, 2)
        low = _end_spread(across, h <= lo[:, axis, None] + tol)
        high = _end_spread(across, h >= hi[:, axis, None] - tol)
        up = (1.0 if low >= high else -1.0) * np.eye(3)[axis]
    if floor is None:
        floor = float(np.median((F @ up).min(axis=1)))
    elif not np.isfinite(floor):
        raise ValueError(f"floor must be a finite number; got {floor!r}")
    return up, float(floor)


def _end_spread(across: np.ndarray, near: np.ndarray) -> float:
    """Median over frames of the RMS spread, across the up axis, of the ``near`` vertices."""
    w = near.astype(float)
    count = np.maximum(w.sum(axis=1), 1.0)
    mean = np.einsum("fv,fva->fa", w, across) / count[:, None]
    var = np.einsum("fv,fv->f", w, np.sum((across - mean[:, None]) ** 2, axis=2)) / count
    return float(np.median(np.sqrt(var)))


def horizontal_basis(up: np.ndarray) -> np.ndarray:
    """Two orthonormal horizontal axes ``(2, 3)`` completing ``up``."""
    helper = np.eye(3)[int(np.argmin(np.abs(up)))]
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1)])


def find_feet(frames, faces, up, contact_fraction: float = 0.01, min_share: float = 0.05,
              rings: int = 3) -> list[np.ndarray]:
    """Vertex indices of each foot: the mesh regions a subject stands on.

    A vertex is a *sole* vertex when it is within ``contact_fraction`` body heights of
    its frame's lowest vertex in at least ``min_share`` of the frames. The sole set,
    grown by ``rings`` rings of mesh neighbours (joining heel and toes across the arch),
    splits into connected components: one per foot. Each foot is returned as its grown
    sole region, most often touching first; regions touching in under a quarter as many
    frames as the first (a hand or the seat in a crouch) are dropped.

    Parameters
    ----------
    frames : array-like of shape (n_frames, n_vertices, 3) or (n_vertices, 3)
        Frames of the subject (training motions: the feet are what touches the floor
        most often).
    faces : array-like of shape (n_faces, 3)
    up : array-like of shape (3,)
    contact_fraction, min_share : float
    rings : int

    Returns
    -------
    list of ndarray of int
    """
    V = np.asarray(frames, dtype=float)
    if V.ndim == 2:
        V = V[None]
    F = np.asarray(faces, dtype=np.int64)
    h = V @ np.asarray(up, dtype=float)
    height = float(np.median(h.max(axis=1) - h.min(axis=1)))
    touching = h <= h.min(axis=1, keepdims=True) + contact_fraction * height
    sole = touching.mean(axis=0) >= min(min_share, touching.mean(axis=0).max())
    n = V.shape[1]
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    adjacency = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                              shape=(n, n)).tocsr()
    adjacency = adjacency + adjacency.T
    region = sole.copy()
    for _ in range(rings):
        region |= (adjacency @ region.astype(float)) > 0
    inside = adjacency[region][:, region]
    _, label = connected_components(inside, directed=False)
    idx = np.flatnonzero(region)
    comps = [idx[label == c] for c in np.unique(label)]
    share = np.array([touching[:, c].any(axis=1).mean() for c in comps])
    order = np.argsort(-share, kind="stable")
    return [comps[i] for i in order if share[i] >= share.max() / 4]


def ground_contacts(frames, feet, up, floor, fps, speed_tol: float = 0.05,
                    height_tol: float = 0.02, body_height: float | None = None,
                    window: float = 0.0) -> np.ndarray:
    """Which feet touch the ground in which frames.

    A foot is in contact when its touching vertices (within ``height_tol`` of its lowest
    one) move slowly, under ``speed_tol`` body heights per second, and its lowest vertex is within
    ``height_tol`` body heights of the lowest vertex of the whole body (it carries the
    body: on a flat floor, on a stair or on a raised box alike).

    "Slowly" holds from one frame to the next or, with ``window`` > 0, on average over a
    stretch of up to ``window`` seconds that holds the frame: a capture whose every frame
    is shifted a little (registration jitter) makes a standing foot look fast from frame
    to frame (2 mm at 25 fps is 0.1 m/s), while over a stretch its steps cancel.

    Parameters
    ----------
    frames : array-like of shape (n_frames, n_vertices, 3)
    feet : list of ndarray of int
    up : array-like of shape (3,)
    floor : float
        Unused by the test itself (the body's lowest point is the reference); kept for
        the signature's symmetry with the metrics.
    fps : float
    speed_tol, height_tol : float
        In body heights (per second for the speed).
    body_height : float, optional
        Default: the median extent of the frames along ``up``.
    window : float, default=0.0
        Longest stretch, in seconds (0: from frame to frame only).

    Returns
    -------
    ndarray of bool of shape (n_frames, n_feet)
    """
    V = np.asarray(frames, dtype=float)
    up = np.asarray(up, dtype=float)
    h = V @ up
    if body_height is None:
        body_height = float(np.median(h.max(axis=1) - h.min(axis=1)))
    lowest = h.min(axis=1)
    span = int(round(window * fps))  # steps per stretch
    out = np.zeros((len(V), len(feet)), dtype=bool)
    for k, idx in enumerate(feet):
        # steps of the touching vertices (the same ones in both frames): a rolling foot,
        # heel off and toes down, is still planted
        cur, prev = sole_steps(V[:, idx], up, height_tol * body_height)
        step = cur - prev  # the first one is zero
        speed = np.linalg.norm(step, axis=1) * fps
        if len(V) > 1:
            speed[0] = speed[1]
        slow = speed < speed_tol * body_height
        path = np.cumsum(step, axis=0)  # the sole's slip, its rolling left out
        for length in range(2, min(span, len(V) - 1) + 1):
            slow |= _still_stretches(path, length, speed_tol * body_height * length / fps)
        out[:, k] = slow & (h[:, idx].min(axis=1) - lowest < height_tol * body_height)
    return out


def _still_stretches(path, span: int, reach: float) -> np.ndarray:
    """Frames within a stretch of ``span`` steps over which ``path`` (one point per
    frame) stays in a box of diagonal ``reach`` (per frame ``(n,)`` bool)."""
    boxes = np.lib.stride_tricks.sliding_window_view(path, span + 1, axis=0)
    still = np.linalg.norm(np.ptp(boxes, axis=-1), axis=-1) < reach
    return np.convolve(still.astype(float), np.ones(span + 1))[:len(path)] > 0


def through_floor(lift, foot_lift, tol: float) -> np.ndarray:
    """How surely a body's lowest point went *through* the floor, per frame, in [0, 1].

    A floor bears what stands on it: a point of the body below it while the feet stand on
    or above it (a hand, an elbow) is an artefact of the capture or of its retargeting,
    not something to copy. 0 while the lowest point is within ``tol`` of the feet (or of
    the floor, for feet above it), rising to 1 at ``2 * tol`` below.

    Parameters
    ----------
    lift : array-like of shape (n_frames,)
        Height of the body's lowest point above the floor.
    foot_lift : array-like of shape (n_frames,)
        Height of the lowest point of its feet above the floor.
    tol : float

    Returns
    -------
    ndarray of shape (n_frames,)

    Examples
    --------
    >>> through_floor([0.0, -0.1, -0.03, 0.2], [0.0, 0.0, 0.0, 0.3], tol=0.02).tolist()
    [0.0, 1.0, 0.5, 0.0]
    """
    lift = np.asarray(lift, dtype=float)
    stand = np.minimum(np.asarray(foot_lift, dtype=float), 0.0)
    return np.clip((stand - lift) / tol - 1.0, 0.0, 1.0)


def support_height(lowest, standing) -> np.ndarray:
    """Height of the ground a body stands on in every frame, from its lowest point.

    In a frame where the body stands (``standing``: a foot in contact, see
    :func:`ground_contacts`) the ground is as high as the body's lowest point; between
    two such frames it is the lower of the two grounds around (a body in the air, or
    stepping up, is above the lower one), before the first and after the last the
    nearest one; without any standing frame it is 0 (the floor).

    Parameters
    ----------
    lowest : array-like of shape (n_frames,)
        Height of the body's lowest point above the floor.
    standing : array-like of bool of shape (n_frames,)

    Returns
    -------
    ndarray of shape (n_frames,)

    Examples
    --------
    >>> support_height([0.0, 0.1, 0.17, 0.25, 0.17], [True, False, True, False, True])
    array([0.  , 0.  , 0.17, 0.17, 0.17])
    """
    lowest = np.asarray(lowest, dtype=float)
    standing = np.asarray(standing, dtype=bool)
    if lowest.shape != standing.shape or lowest.ndim != 1:
        raise ValueError(f"lowest {lowest.shape} and standing {standing.shape} must be "
                         "1-D arrays of the same length")
    on = np.flatnonzero(standing)
    if len(on) == 0:
        return np.zeros(len(lowest))
    frames = np.arange(len(lowest))
    before = on[np.clip(np.searchsorted(on, frames, side="right") - 1, 0, len(on) - 1)]
    after = on[np.clip(np.searchsorted(on, frames, side="left"), 0, len(on) - 1)]
    return np.minimum(lowest[before], lowest[after])


def swing_twist(R, up) -> tuple[np.ndarray, np.ndarray]:
    """Split rotations into a heading about ``up`` and a tilt: ``R = Twist(angle) @ Swing``.

    Returns
    -------
    angle : ndarray of shape (n,)
        Heading angle about ``up`` (radians, in (-pi, pi]).
    swing : ndarray of shape (n, 3, 3)
        The remaining rotation, about horizontal axes only (pitch and roll).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> R = (Rotation.from_rotvec([0, 0, 0.7]) * Rotation.from_rotvec([0.2, 0, 0])).as_matrix()
    >>> angle, swing = swing_twist(R[None], [0, 0, 1])
    >>> round(float(angle[0]), 6), np.round(Rotation.from_matrix(swing).as_rotvec(), 6) + 0
    (0.7, array([[0.2, 0. , 0. ]]))
    """
    up = np.asarray(up, dtype=float)
    q = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()  # x, y, z, w
    angle = 2.0 * np.arctan2(q[:, :3] @ up, q[:, 3])
    angle = (angle + np.pi) % (2 * np.pi) - np.pi
    twist = Rotation.from_rotvec(angle[:, None] * up)
    swing = (twist.inv() * Rotation.from_quat(q)).as_matrix()
    return angle, swing


def sole_steps(foot, up, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame ``i``, the mean of a foot's vertices within ``tol`` of its lowest one,
    at frame ``i`` and (the same vertices) at frame ``i - 1``."""
    h = foot @ up
    near = (h <= h.min(axis=1, keepdims=True) + tol).astype(float)
    count = near.sum(axis=1)[:, None]
    cur = np.einsum("fv,fva->fa", near, foot) / count
    prev = cur.copy()
    prev[1:] = np.einsum("fv,fva->fa", near[1:], foot[:-1]) / count[1:]
    return cur, prev


def heading_rotation(angle, up) -> np.ndarray:
    return Rotation.from_rotvec(np.asarray(angle)[:, None] * up).as_matrix()


def holding_limb(foot, limbs) -> int | None:
    """Index of the limb in ``limbs`` (lists of vertex indices) that holds ``foot`` (its
    vertices): the one with most of them, if it has more than half; else None (a foot
    split between parts, or on none of them).

    Examples
    --------
    >>> holding_limb([1, 2, 3, 4], [[0, 1], [2, 3, 4, 5]])
    1
    >>> holding_limb([1, 2, 3, 4], [[0, 1, 2], [3, 4, 5]]) is None  # half each
    True
    """
    foot = np.asarray(foot, dtype=np.int64)
    counts = [int(np.isin(foot, np.asarray(limb, dtype=np.int64)).sum()) for limb in limbs]
    if not counts:
        return None
    best = int(np.argmax(counts))
    return best if 2 * counts[best] > len(foot) else None


def leg_weights(reference, leg, foot, hip) -> np.ndarray:
    """How much each vertex of a leg follows its foot: 0 at the hip, 1 at the foot.

    The position of each of ``leg``'s vertices along the line from ``hip`` to the foot's
    centroid on ``reference`` (clipped to [0, 1]), eased by a smoothstep.

    Parameters
    ----------
    reference : array-like of shape (n_vertices, 3)
    leg, foot : array-like of int
        Vertices of the leg part and of its foot.
    hip : array-like of shape (3,)
        Where the leg joins the body (e.g. its overlap band's centroid).

    Returns
    -------
    ndarray of shape (len(leg),)
    """
    ref = np.asarray(reference, dtype=float)
    a = np.asarray(hip, dtype=float)
    axis = ref[np.asarray(foot)].mean(axis=0) - a
    t = np.clip((ref[np.asarray(leg)] - a) @ axis / max(float(axis @ axis), 1e-12), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def lock_feet(frames, feet, legs, contacts, up, tol: float, ease: int = 3) -> np.ndarray:
    """Hold every contact foot where it stands by bending its leg a little.

    Over each run of consecutive contact frames of a foot, every horizontal step of its
    touching vertices (within ``tol`` of the foot's lowest, the same vertices in both
    frames, :func:`sole_steps`: a rolling foot is not sliding) is undone by moving the
    leg, weighted by ``legs`` (:func:`leg_weights`: the foot all the way, the hip not at
    all); the offsets are centred over the run (the least that holds the foot) and
    fade out over ``ease`` frames before and after it. Two feet on
    the ground whose predicted legs spread apart or close up from frame to frame cannot
    both stay put by moving the body: this bends the legs instead.

    Parameters
    ----------
    frames : array-like of shape (n_frames, n_vertices, 3)
        Placed frames.
    feet : list of array-like of int
    legs : list of (array-like of int, ndarray)
        Per foot, its leg's vertices and their weights.
    contacts : array-like of bool of shape (n_frames, n_feet)
    up : array-like of shape (3,)
    tol : float
    ease : int, default=3

    Returns
    -------
    ndarray of shape (n_frames, n_vertices, 3)
    """
    V = np.array(frames, dtype=float, copy=True)
    up = np.asarray(up, dtype=float)
    contacts = np.asarray(contacts, dtype=bool)
    n = len(V)
    for k, (foot, (leg, w)) in enumerate(zip(feet, legs, strict=True)):
        cur, prev = sole_steps(V[:, np.asarray(foot)], up, tol)
        slide = cur - prev  # how the touching vertices moved since the frame before
        slide -= np.outer(slide @ up, up)
        delta = np.zeros((n, 3))
        c = np.concatenate([[False], contacts[:, k], [False]])
        starts = np.flatnonzero(c[1:] & ~c[:-1])
        stops = np.flatnonzero(~c[1:] & c[:-1])
        for a, b in zip(starts, stops, strict=True):
            # undo every step's slide, then centre: the least offset that holds them
            d = -np.cumsum(np.concatenate([np.zeros((1, 3)), slide[a + 1:b]]), axis=0)
            d -= d.mean(axis=0)
            delta[a:b] = d
            for j in range(1, ease + 1):
                fade = 1.0 - j / (ease + 1)
                if a - j >= 0 and not contacts[a - j, k]:
                    delta[a - j] = d[0] * fade
                if b - 1 + j < n and not contacts[b - 1 + j, k]:
                    delta[b - 1 + j] = d[-1] * fade
        V[:, np.asarray(leg)] += np.asarray(w)[None, :, None] * delta[:, None, :]
    return V
