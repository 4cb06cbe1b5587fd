"""A humanoid skeleton, forward kinematics and linear blend skinning.

Coordinates: z is up, the body faces +y, its left side is at negative x. Lengths are in
metres. A pose is one local rotation per joint (about the joint's rest position, in the
parent's frame) plus a root translation; joint ``j`` moves every point attached to it by
the rigid map ``x -> A_j x + t_j`` (:func:`forward_kinematics`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "JOINT_NAMES",
    "JOINT_PARENTS",
    "DEFAULT_PROPORTIONS",
    "Skeleton",
    "make_skeleton",
    "forward_kinematics",
    "linear_blend_skinning",
]

# (name, parent name). End joints (head_top, hands, toes) carry no children; they only
# give the last bone of a chain its length and direction.
_JOINTS = [
    ("pelvis", None),
    ("spine", "pelvis"),
    ("chest", "spine"),
    ("neck", "chest"),
    ("head", "neck"),
    ("head_top", "head"),
    ("l_clavicle", "chest"),
    ("l_shoulder", "l_clavicle"),
    ("l_elbow", "l_shoulder"),
    ("l_wrist", "l_elbow"),
    ("l_hand", "l_wrist"),
    ("r_clavicle", "chest"),
    ("r_shoulder", "r_clavicle"),
    ("r_elbow", "r_shoulder"),
    ("r_wrist", "r_elbow"),
    ("r_hand", "r_wrist"),
    ("l_hip", "pelvis"),
    ("l_knee", "l_hip"),
    ("l_ankle", "l_knee"),
    ("l_toe", "l_ankle"),
    ("r_hip", "pelvis"),
    ("r_knee", "r_hip"),
    ("r_ankle", "r_knee"),
    ("r_toe", "r_ankle"),
]
JOINT_NAMES: tuple[str, ...] = tuple(n for n, _ in _JOINTS)
JOINT_PARENTS: tuple[int, ...] = tuple(
    -1 if p is None else JOINT_NAMES.index(p) for _, p in _JOINTS
)

#: Proportions of the default (source) subject. Lengths in metres, ``girth`` scales
#: every limb radius, ``arm_angle`` is the rest-pose (A-pose) angle of the upper arm
#: below the horizontal, in degrees.
DEFAULT_PROPORTIONS: dict[str, float] = {
    "height": 1.75,
    "leg_length": 0.86,  # hip joint to floor
    "torso_length": 0.52,  # pelvis to neck base
    "neck_length": 0.10,
    "head_size": 0.23,
    "shoulder_width": 0.38,
    "hip_width": 0.18,
    "upper_arm": 0.29,
    "forearm": 0.26,
    "hand": 0.10,
    "foot": 0.17,
    "girth": 1.0,
    "arm_angle": 50.0,
}


@dataclass(frozen=True)
class Skeleton:
    """Joint hierarchy and rest pose.

    Attributes
    ----------
    names : tuple of str
    parents : tuple of int
        Parent index per joint, ``-1`` for the root; parents precede their children.
    rest_positions : ndarray of shape (n_joints, 3)
        Joint positions in the rest pose.
    proportions : dict
        The proportions the skeleton was built from.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    rest_positions: np.ndarray
    proportions: dict

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}; joints are {self.names}") from None

    def bones(self) -> list[tuple[int, int]]:
        """(parent, child) joint index pairs, one per bone."""
        return [(p, j) for j, p in enumerate(self.parents) if p >= 0]


def make_skeleton(proportions: dict | None = None) -> Skeleton:
    """Build the rest-pose skeleton (an A-pose) from body proportions.

    Parameters
    ----------
    proportions : dict, optional
        Overrides of :data:`DEFAULT_PROPORTIONS`; unknown keys raise ``KeyError``.

    Examples
    --------
    >>> sk = make_skeleton({"height": 1.9})
    >>> sk.n_joints, round(float(sk.rest_positions[sk.index("head_top"), 2]), 2)
    (24, 1.9)
    """
    p = dict(DEFAULT_PROPORTIONS)
    for key, value in (proportions or {}).items():
        if key not in p:
            raise KeyError(f"unknown proportion {key!r}; known: {sorted(p)}")
        p[key] = float(value)
    # Scale the vertical chain so that the head top lands exactly at `height`.
    ankle_h = 0.08 * p["leg_length"] / 0.86
    chain = p["leg_length"] + p["torso_length"] + p["neck_length"] + p["head_size"]
    s = p["height"] / chain
    leg, torso, neck, head = (p[k] * s for k in ("leg_length", "torso_length",
                                                  "neck_length", "head_size"))
    hip_z = leg
    pos: dict[str, np.ndarray] = {}
    pos["pelvis"] = np.array([0.0, 0.0, hip_z + 0.05 * torso])
    pos["spine"] = np.array([0.0, 0.0, hip_z + 0.35 * torso])
    pos["chest"] = np.array([0.0, 0.0, hip_z + 0.70 * torso])
    pos["neck"] = np.array([0.0, 0.0, hip_z + torso])
    pos["head"] = np.array([0.0, 0.0, hip_z + torso + neck])
    pos["head_top"] = np.array([0.0, 0.0, hip_z + torso + neck + head])
    a = np.deg2rad(p["arm_angle"])
    arm_dir = np.array([np.cos(a), 0.0, -np.sin(a)])
    for side, sx in (("l", -1.0), ("r", 1.0)):
        d = arm_dir * np.array([sx, 1.0, 1.0])
        clav = pos["chest"] + np.array([sx * 0.03, 0.0, 0.20 * torso])
        sh = np.array([sx * p["shoulder_width"] / 2, 0.0, hip_z + 0.92 * torso])
        pos[f"{side}_clavicle"] = clav
        pos[f"{side}_shoulder"] = sh
        pos[f"{side}_elbow"] = sh + d * p["upper_arm"]
        pos[f"{side}_wrist"] = pos[f"{side}_elbow"] + d * p["forearm"]
        pos[f"{side}_hand"] = pos[f"{side}_wrist"] + d * p["hand"]
        hx = sx * p["hip_width"] / 2
        pos[f"{side}_hip"] = np.array([hx, 0.0, hip_z])
        pos[f"{side}_knee"] = np.array([hx, 0.0, ankle_h + 0.52 * (hip_z - ankle_h)])
        pos[f"{side}_ankle"] = np.array([hx, 0.0, ankle_h])
        pos[f"{side}_toe"] = np.array([hx, p["foot"] * 0.8, 0.02])
    rest = np.array([pos[n] for n in JOINT_NAMES])
    return Skeleton(JOINT_NAMES, JOINT_PARENTS, rest, p)


def forward_kinematics(
    skeleton: Skeleton, local_rotations: np.ndarray, root_translation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World transforms of every joint for every frame.

    Parameters
    ----------
    skeleton : Skeleton
    local_rotations : ndarray of shape (n_frames, n_joints, 3, 3)
        Rotation of each joint about its rest position, relative to its parent. The root's
        rotation turns the whole body about the pelvis.
    root_translation : ndarray of shape (n_frames, 3)
        Displacement of the pelvis from its rest position.

    Returns
    -------
    A : ndarray of shape (n_frames, n_joints, 3, 3)
    t : ndarray of shape (n_frames, n_joints, 3)
        Joint ``j`` maps a rest-pose point ``x`` to ``A[f, j] @ x + t[f, j]``.
    """
    R = np.asarray(local_rotations, dtype=float)
    d = np.asarray(root_translation, dtype=float)
    n_f, n_j = R.shape[:2]
    if n_j != skeleton.n_joints or R.shape[2:] != (3, 3):
        raise ValueError(
            f"local_rotations must have shape (n_frames, {skeleton.n_joints}, 3, 3); "
            f"got {R.shape}"
        )
    if d.shape != (n_f, 3):
        raise ValueError(f"root_translation must have shape ({n_f}, 3); got {d.shape}")
    p = skeleton.rest_positions
    A = np.empty_like(R)
    t = np.empty((n_f, n_j, 3))
    for j, par in enumerate(skeleton.parents):
        local_t = p[j] - R[:, j] @ p[j]
        if par < 0:
            A[:, j] = R[:, j]
            t[:, j] = local_t + d
        else:
            A[:, j] = A[:, par] @ R[:, j]
            t[:, j] = np.einsum("fab,fb->fa", A[:, par], local_t) + t[:, par]
    return A, t


def linear_blend_skinning(
    rest_vertices: np.ndarray, weights: np.ndarray, A: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Pose rest vertices by linear blend skinning.

    Parameters
    ----------
    rest_vertices : ndarray of shape (n_vertices, 3)
    weights : ndarray of shape (n_vertices, n_joints)
        Skinning weights, rows summing to one.
    A, t : joint transforms from :func:`forward_kinematics`.

    Returns
    -------
    ndarray of shape (n_frames, n_vertices, 3)
    """
    v = np.asarray(rest_vertices, dtype=float)
    w = np.asarray(weights, dtype=float)
    if w.shape != (v.shape[0], A.shape[1]):
        raise ValueError(
            f"weights must have shape ({v.shape[0]}, {A.shape[1]}); got {w.shape}"
        )
    used = np.flatnonzero(w.max(axis=0) > 0)
    w = w[:, used]
    blended_A = np.einsum("vj,fjab->fvab", w, A[:, used])
    blended_t = np.einsum("vj,fja->fva", w, t[:, used])
    return np.einsum("fvab,vb->fva", blended_A, v) + blended_t
