"""Where a body is: the candidate root points whose paths the world placement follows.

:func:`root_points` names the candidates on a subject's reference (the root part's
centroid, the pelvis between the limbs attached low on it, the hip joints the legs turn
about, :func:`hip_joints`); :func:`root_path` and :func:`hips_path` give each frame's
root rotation and where a point goes, carried by the vertices near it
(:func:`carried_point`); :func:`path_mismatch` compares two subjects' paths. Private
module, used by :mod:`sklmotion.placement` (which re-exports :func:`hip_joints`).
"""

from __future__ import annotations

import numpy as np

from sklmotion._ground import holding_limb
from sklmotion.procrustes import rigid_align

__all__ = ["root_points", "hip_joints", "root_path", "carried_point", "hips_path",
           "path_mismatch"]


def root_points(reference, root, attachments, up, joints=()) -> dict:
    """Candidate root points on ``reference``: ``"torso"``, the root part's centroid;
    ``"pelvis"``, the mean of the attachment centres below it (when there are any); and
    ``"hips"``, the mean of the ``joints`` (:func:`hip_joints`) when there are any."""
    centre = reference[root].mean(axis=0)
    low = [reference[np.asarray(a)].mean(axis=0) for a in attachments or ()
           if len(a) and (reference[np.asarray(a)].mean(axis=0) - centre) @ up < 0]
    hips = [np.asarray(joint, dtype=float) for _, joint in joints or ()]
    return {"torso": centre, **({"pelvis": np.mean(low, axis=0)} if low else {}),
            **({"hips": np.mean(hips, axis=0)} if hips else {})}


def hip_joints(joints, feet) -> list:
    """The joints of ``joints`` whose limbs hold the ``feet`` (a person's hips: the legs'
    joints with the pelvis, not the shoulders).

    Parameters
    ----------
    joints : list of (array-like of int, array-like of shape (3,))
        Per limb attached to the root part: its vertices and its joint centre (the pivot
        it turns about relative to the root part), in reference coordinates.
    feet : list of array-like of int
        Each foot's vertices (:func:`find_feet`); a limb holds a foot when it has more
        than half of its vertices (:func:`holding_limb`).

    Returns
    -------
    list of (ndarray of int, ndarray of shape (3,))
    """
    out = []
    for limb, centre in joints or ():
        centre = np.asarray(centre, dtype=float)
        if centre.shape != (3,):
            raise ValueError(f"a joint centre must be a 3-D point; got shape {centre.shape}")
        out.append((np.asarray(limb, dtype=np.int64), centre))
    # a foot on one of these limbs makes its joint a hip
    holders = {holding_limb(foot, [limb for limb, _ in out]) for foot in feet}
    return [joint for k, joint in enumerate(out) if k in holders]


def root_path(reference, frames, anchor, radius: float | None):
    """Rotation of ``frames`` (root vertices) from ``reference`` and where ``anchor`` goes:
    carried by all vertices (``radius=None``) or by those near it (Gaussian weights of
    width ``radius``)."""
    R, t = rigid_align(reference, frames)
    if radius is None:
        return R, R @ anchor + t
    return R, carried_point(reference, frames, anchor, radius)


def carried_point(reference, frames, point, radius: float) -> np.ndarray:
    """Where ``point`` of ``reference`` goes in each frame, carried rigidly by the vertices
    near it (Gaussian weights of width ``radius``)."""
    near = np.exp(-np.sum((reference - point) ** 2, axis=1) / radius ** 2)
    R, t = rigid_align(reference, frames, weights=near)
    return R @ point + t


def hips_path(reference, frames, root, joints, radius: float):
    """Rotation of the root part of ``frames`` from ``reference``, and the mean of the hip
    joints, each carried by the root part's vertices near it (a bending spine does not
    move it; the limb's own vertices would add the skin the thigh drags)."""
    ref, moved = reference[root], frames[:, root]
    R, _ = rigid_align(ref, moved)
    points = [carried_point(ref, moved, centre, radius) for _, centre in joints]
    return R, np.mean(points, axis=0)


def path_mismatch(P, Q, groups) -> float:
    """RMS over all frames of ``Q - (s R P + t)`` with one 2-D similarity per group: how
    far one subject's root path is from a scaled, turned, moved copy of the other's."""
    squared = 0.0
    for k in np.unique(groups):
        p, q = P[groups == k], Q[groups == k]
        p, q = p - p.mean(axis=0), q - q.mean(axis=0)
        U, S, Vt = np.linalg.svd(p.T @ q)
        D = np.diag([1.0, np.sign(np.linalg.det(U @ Vt))])
        scale = float((S * np.diag(D)).sum() / max(float((p ** 2).sum()), 1e-300))
        squared += float(np.sum((scale * p @ (U @ D @ Vt) - q) ** 2))
    return float(np.sqrt(squared / len(P)))
