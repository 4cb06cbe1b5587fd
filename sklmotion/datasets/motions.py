"""Synthetic skeletal motions of a subject, posed by linear blend skinning.

Each motion kind is a procedural program over a *phase* ``u`` in ``[0, 1]``, the semantic
progress of the motion (the same ``u`` means the same moment of a walk for every subject).
The program gives joint-angle channels (hip/knee/ankle flexion, arm swing at shoulder and
elbow, spine bend, pelvis tilt and twist, in degrees) and a root trajectory (forward
travel, heading, flight height, stairs). The pelvis height then follows from the legs:
every frame is lifted so that the lowest sole vertex stands on the floor (plus the flight
height while airborne), which gives the vertical bob of a gait for free; and the body
is shifted horizontally so that the sole vertices touching the ground do not slide (the
programmed travel only moves it while airborne), so feet plant instead of skating. In a
walk the thigh of a standing foot sweeps back at a steady rate and the swinging leg
retracts before it lands, so the landing foot already moves back under the body.

Stairs are a staircase in the world, one step per tread along the path: the program
places footprints on the steps and the legs reach them by inverse kinematics (the
programs are in ``sklmotion.datasets._programs``); every frame is lifted so that the foot
lowest above the step under it stands on that step, so a standing foot stays flat and
still while the body climbs.

A *style* (a dict, see :func:`make_style`) makes people move differently: stride, arm swing,
knee lift, cadence, posture lean, turn amount, crouch depth, jump height, and a monotone
time warp of the phase (``timing``), so that the frame at which a subject reaches a given
phase is not a linear resampling of another subject's.

Conventions follow :mod:`sklmotion.datasets.skeleton`: z up, the body faces +y, its left
is at -x, metres.
"""

from __future__ import annotations

import numbers
import zlib

import numpy as np
from scipy.spatial.transform import Rotation
from sklearn.utils import check_random_state

from sklmotion.datasets._programs import (
    DURATION,
    PROGRAMS,
    RANGE,
    along_path,
    leg_ik,
    stair_support,
)
from sklmotion.datasets.skeleton import forward_kinematics
from sklmotion.sequence import MeshSequence

__all__ = [
    "TRAINING_KINDS",
    "NOVEL_KINDS",
    "MOTION_KINDS",
    "DEFAULT_STYLE",
    "make_style",
    "subject_style",
    "make_motion",
    "motion_duration",
]

#: Motions of the training set (paired between the subjects).
TRAINING_KINDS: tuple[str, ...] = ("walk", "jog", "jump", "long_jump", "bend_pick_up")
#: Motions held out for testing the transfer on poses unlike the training ones.
NOVEL_KINDS: tuple[str, ...] = ("duck", "push", "upstairs", "downstairs", "run_to_walk")
MOTION_KINDS: tuple[str, ...] = TRAINING_KINDS + NOVEL_KINDS

#: The neutral style. ``stride``, ``arm_swing``, ``knee_lift``, ``cadence``, ``turn``,
#: ``crouch`` and ``bounce`` are factors (1 = neutral); ``lean`` (forward posture),
#: ``elbow`` (resting elbow bend) and ``arm_rest`` (arms lowered from the A-pose) are
#: degrees; a negative ``turn`` mirrors the direction of the turns; ``timing`` holds the
#: amplitudes ``a_m`` of the phase time warp ``u(s) = s + sum_m a_m sin(pi m s)`` (``s``
#: the normalised time; monotone as long as ``sum_m pi m |a_m| < 1``).
DEFAULT_STYLE: dict = {
    "stride": 1.0,
    "arm_swing": 1.0,
    "knee_lift": 1.0,
    "cadence": 1.0,
    "lean": 4.0,
    "turn": 1.0,
    "elbow": 15.0,
    "arm_rest": 28.0,
    "crouch": 1.0,
    "bounce": 1.0,
    "timing": (0.0, 0.0, 0.0),
}

_MAX_WARP = 0.9  # bound on sum_m pi m |a_m|: the warp's slope stays >= 0.1
_SOLE_HEIGHT = 0.05  # m: rest vertices this close to the lowest one are the soles
_CONTACT = 0.012  # m: a sole vertex this close to the floor touches it


# ------------------------------------------------------------------------------ styles


def make_style(random_state: int | np.random.Generator | None = None) -> dict:
    """Draw a random personal movement style.

    Parameters
    ----------
    random_state : int, numpy Generator, RandomState or None

    Returns
    -------
    dict
        The keys of :data:`DEFAULT_STYLE`, values drawn in plausible human ranges.

    Examples
    --------
    >>> a, b = make_style(0), make_style(1)
    >>> sorted(a) == sorted(DEFAULT_STYLE), a == make_style(0), a == b
    (True, True, False)
    """
    rng = check_random_state(_as_seed(random_state))
    raw = rng.standard_normal(3) / np.arange(1, 4)
    total = rng.uniform(0.15, 0.35)
    timing = raw / (np.pi * np.sum(np.arange(1, 4) * np.abs(raw))) * total
    return {
        "stride": float(rng.uniform(0.82, 1.18)),
        "arm_swing": float(rng.uniform(0.6, 1.4)),
        "knee_lift": float(rng.uniform(0.8, 1.25)),
        "cadence": float(rng.uniform(0.85, 1.15)),
        "lean": float(rng.uniform(0.0, 10.0)),
        "turn": float(rng.uniform(0.7, 1.3)),
        "elbow": float(rng.uniform(5.0, 30.0)),
        "arm_rest": float(rng.uniform(22.0, 34.0)),
        "crouch": float(rng.uniform(0.8, 1.2)),
        "bounce": float(rng.uniform(0.8, 1.2)),
        "timing": tuple(float(a) for a in timing),
    }


def subject_style(subject) -> dict:
    """The personal style of a subject, derived deterministically from its name.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> subject_style(SimpleNamespace(name="ann")) == subject_style(SimpleNamespace(name="ann"))
    True
    """
    return make_style(zlib.crc32(str(subject.name).encode("utf-8")))


def _as_seed(random_state):
    if isinstance(random_state, np.random.Generator):
        return np.random.RandomState(random_state.integers(0, 2**31 - 1))
    return random_state


def _check_style(style: dict | None, subject) -> dict:
    base = subject_style(subject)
    if style is None:
        return base
    if not isinstance(style, dict):
        raise TypeError(f"style must be a dict or None; got {type(style).__name__}")
    unknown = sorted(set(style) - set(DEFAULT_STYLE))
    if unknown:
        raise ValueError(f"unknown style key(s) {unknown}; known: {sorted(DEFAULT_STYLE)}")
    out = {**base, **style}
    for key, value in out.items():
        if key == "timing":
            a = np.asarray(value, dtype=float).ravel()
            if not np.all(np.isfinite(a)):
                raise ValueError(f"style 'timing' must be finite numbers; got {value!r}")
            if np.pi * np.sum(np.arange(1, a.size + 1) * np.abs(a)) >= 1.0:
                raise ValueError(
                    "style 'timing' amplitudes a_m must satisfy sum_m pi*m*|a_m| < 1 so that "
                    f"the time warp stays monotone; got {tuple(a)}")
            out[key] = tuple(float(x) for x in a)
        elif not (isinstance(value, numbers.Real) and np.isfinite(value)):
            raise ValueError(f"style {key!r} must be a finite number; got {value!r}")
        elif key in ("stride", "arm_swing", "knee_lift", "cadence", "crouch",
                     "bounce") and value <= 0:
            raise ValueError(f"style {key!r} must be > 0; got {value}")
    return out


def _take_variation(style: dict, rng: np.random.RandomState) -> dict:
    """Small per-take variation of a style (nobody walks the same way twice)."""
    out = dict(style)
    for key in ("stride", "arm_swing", "knee_lift", "cadence", "turn", "crouch", "bounce"):
        out[key] = style[key] * float(np.exp(0.03 * rng.standard_normal()))
    a = np.asarray(style["timing"], dtype=float) + 0.01 * rng.standard_normal(
        len(style["timing"])) / np.arange(1, len(style["timing"]) + 1)
    slope = np.pi * np.sum(np.arange(1, a.size + 1) * np.abs(a))
    if slope > _MAX_WARP:
        a *= _MAX_WARP / slope
    out["timing"] = tuple(float(x) for x in a)
    return out


def _phase(n_frames: int, timing: tuple) -> np.ndarray:
    """Monotone time warp of the normalised frame times onto the motion phase in [0, 1]."""
    s = np.linspace(0.0, 1.0, n_frames)
    m = np.arange(1, len(timing) + 1)
    u = s + np.sin(np.pi * np.outer(s, m)) @ np.asarray(timing, dtype=float)
    u[0], u[-1] = 0.0, 1.0
    return u


# ---------------------------------------------------------------- channels -> skeleton


def _rot(axis, degrees) -> Rotation:
    return Rotation.from_rotvec(np.outer(np.deg2rad(degrees), axis))


def _local_rotations(skeleton, ch: dict, n: int, style: dict) -> np.ndarray:
    """Per-joint local rotation matrices (n, n_joints, 3, 3) from the channels."""
    X, Y, Z = np.eye(3)

    def get(key):
        return np.broadcast_to(np.asarray(ch.get(key, 0.0), dtype=float), (n,))

    R = np.tile(np.eye(3), (n, skeleton.n_joints, 1, 1))
    pitch = get("pelvis_pitch")
    R[:, skeleton.index("pelvis")] = (_rot(Z, get("heading") + get("pelvis_yaw"))
                                      * _rot(X, -pitch)).as_matrix()
    for joint in ("spine", "chest", "neck"):
        R[:, skeleton.index(joint)] = _rot(X, -get(joint)).as_matrix()
    rest = skeleton.rest_positions
    for s, sx in (("l", -1.0), ("r", 1.0)):
        thigh, knee = get(f"{s}_thigh"), np.clip(get(f"{s}_knee"), *RANGE["knee"])
        hip = np.clip(thigh + pitch, *RANGE["hip"])
        ankle = np.clip(get(f"{s}_foot") - (hip - pitch - knee), *RANGE["ankle"])
        R[:, skeleton.index(f"{s}_hip")] = (
            _rot(X, hip) * _rot(Y, -sx * get(f"{s}_hip_abd"))).as_matrix()
        R[:, skeleton.index(f"{s}_knee")] = _rot(X, -knee).as_matrix()
        R[:, skeleton.index(f"{s}_ankle")] = _rot(X, ankle).as_matrix()
        abd = get(f"{s}_shoulder_abd") - style["arm_rest"]
        R[:, skeleton.index(f"{s}_shoulder")] = (
            _rot(X, np.clip(get(f"{s}_shoulder"), *RANGE["shoulder"]))
            * _rot(Y, -sx * abd)).as_matrix()
        upper = rest[skeleton.index(f"{s}_elbow")] - rest[skeleton.index(f"{s}_shoulder")]
        axis = np.cross(upper / np.linalg.norm(upper), Y)
        R[:, skeleton.index(f"{s}_elbow")] = _rot(
            axis / np.linalg.norm(axis), np.clip(get(f"{s}_elbow"), *RANGE["elbow"])).as_matrix()
    return R


def _root_path(travel: np.ndarray, heading_deg: np.ndarray) -> np.ndarray:
    """Planar pelvis displacement: forward travel integrated along the heading."""
    h = np.deg2rad(heading_deg)
    step = np.diff(travel, prepend=travel[:1])
    mid = np.concatenate([h[:1], (h[1:] + h[:-1]) / 2.0])
    dx = np.cumsum(-np.sin(mid) * step)
    dy = np.cumsum(np.cos(mid) * step)
    return np.stack([dx, dy, np.zeros_like(dx)], axis=1)


def _skin(rest_vertices: np.ndarray, weights: np.ndarray, A: np.ndarray,
          t: np.ndarray) -> np.ndarray:
    """Linear blend skinning as one matrix product (same result as
    :func:`~sklmotion.datasets.skeleton.linear_blend_skinning`, ~20x faster here)."""
    n_f, n_j = A.shape[:2]
    if weights.shape != (rest_vertices.shape[0], n_j):
        raise ValueError(f"skinning weights must have shape ({rest_vertices.shape[0]}, {n_j}); "
                         f"got {weights.shape}")
    M = np.concatenate([A, t[..., None]], axis=-1)  # (f, j, 3, 4)
    blended = (weights @ M.transpose(1, 0, 2, 3).reshape(n_j, -1)).reshape(-1, n_f, 3, 4)
    out = np.einsum("vfab,vb->fva", blended[..., :3], rest_vertices, optimize=True)
    return out + blended[..., 3].transpose(1, 0, 2)


def _sole_vertices(rest_vertices: np.ndarray) -> np.ndarray:
    z = rest_vertices[:, 2]
    return np.flatnonzero(z < z.min() + _SOLE_HEIGHT)


def _foot_lock(vertices: np.ndarray, feet: list[np.ndarray],
               support: list[np.ndarray]) -> np.ndarray:
    """Horizontal root correction per frame that keeps the standing foot from sliding.

    Between consecutive frames, the vertices of the lowest foot (above the ground under
    it, ``support``: one height per foot and frame) that touch that ground (within
    ``_CONTACT``) in both frames must not move horizontally; the whole body is shifted by
    minus their mean slip. Airborne frames keep the programmed travel. Returns the
    cumulative correction, shape (n_frames, 2).
    """
    n = len(vertices)
    heights = [vertices[:, f, 2] - g[:, None] for f, g in zip(feet, support, strict=True)]
    correction = np.zeros((n, 2))
    for i in range(1, n):
        k = int(np.argmin([h[i].min() for h in heights]))
        touching = (heights[k][i] < _CONTACT) & (heights[k][i - 1] < _CONTACT)
        slip = np.zeros(2)
        if touching.any():
            idx = feet[k][touching]
            slip = (vertices[i, idx, :2] - vertices[i - 1, idx, :2]).mean(axis=0)
        correction[i] = correction[i - 1] - slip
    return correction


# ----------------------------------------------------------------------------- public


def motion_duration(kind: str, style: dict | None = None) -> float:
    """Default duration in seconds of a motion kind for a style (``cadence`` shortens it).

    Examples
    --------
    >>> motion_duration("walk", {"cadence": 1.0})
    2.8
    """
    kind = check_kind(kind)
    cadence = (style or {}).get("cadence", 1.0)
    return DURATION[kind] / float(cadence)


def check_kind(kind) -> str:
    if not isinstance(kind, str) or kind not in PROGRAMS:
        raise ValueError(
            f"unknown motion kind {kind!r}; training kinds: {', '.join(TRAINING_KINDS)}; "
            f"novel kinds: {', '.join(NOVEL_KINDS)}")
    return kind


def _check_subject(subject) -> None:
    for attr in ("vertices", "faces", "skeleton", "skinning_weights", "name"):
        if not hasattr(subject, attr):
            raise TypeError(f"subject must be a Subject (missing attribute {attr!r}); "
                            f"got {type(subject).__name__}")


def make_motion(
    subject,
    kind: str,
    n_frames: int | None = None,
    fps: float = 25.0,
    style: dict | None = None,
    random_state: int | np.random.Generator | None = None,
) -> MeshSequence:
    """Animate a subject: a procedural skeletal motion posed by linear blend skinning.

    Parameters
    ----------
    subject : Subject
        Rest mesh, skeleton and skinning weights (:func:`~sklmotion.datasets.body.make_subject`).
    kind : str
        One of :data:`TRAINING_KINDS` (``walk``, ``jog``, ``jump``, ``long_jump``,
        ``bend_pick_up``) or :data:`NOVEL_KINDS` (``duck``, ``push``, ``upstairs``,
        ``downstairs``, ``run_to_walk``).
    n_frames : int, optional
        Number of frames (>= 2). Default: the kind's duration for this style
        (:func:`motion_duration`, 2.4-3.4 s at cadence 1) times ``fps``.
    fps : float, default=25.0
    style : dict, optional
        Overrides of the subject's personal style (:func:`subject_style`); keys of
        :data:`DEFAULT_STYLE`.
    random_state : int, numpy Generator, RandomState or None
        Seeds a small per-take variation of the style (amplitudes, cadence, time warp).

    Returns
    -------
    MeshSequence
        ``name`` is ``"<subject>_<kind>"``. ``metadata`` holds ``"kind"``, ``"subject"``,
        ``"fps"``, ``"phase"`` (ndarray (n_frames,), strictly increasing from 0 to 1, the
        semantic progress of the motion), ``"style"`` (the style used, variation
        included), ``"root_translation"`` (n_frames, 3) pelvis displacement and
        ``"heading"`` (n_frames,) in radians (positive turns left, about +z) and
        ``"floor_height"`` (n_frames,), the height of the ground under the feet (stairs).

    Examples
    --------
    >>> from sklmotion.datasets.body import make_subject
    >>> subject = make_subject(n_vertices=900, random_state=0)
    >>> seq = make_motion(subject, "walk", n_frames=10, random_state=0)
    >>> seq.n_frames, seq.n_vertices, seq.metadata["kind"]
    (10, 900, 'walk')
    >>> float(seq.metadata["phase"][0]), float(seq.metadata["phase"][-1])
    (0.0, 1.0)
    """
    kind = check_kind(kind)
    _check_subject(subject)
    if not (isinstance(fps, numbers.Real) and np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite number > 0; got {fps!r}")
    rng = check_random_state(_as_seed(random_state))
    st = _take_variation(_check_style(style, subject), rng)
    if n_frames is None:
        n_frames = max(2, int(round(motion_duration(kind, st) * fps)))
    if isinstance(n_frames, bool) or not isinstance(n_frames, numbers.Integral):
        raise TypeError(f"n_frames must be an int; got {type(n_frames).__name__}")
    if n_frames < 2:
        raise ValueError(f"n_frames must be at least 2; got {n_frames}")
    n = int(n_frames)
    u = _phase(n, st["timing"])
    skeleton = subject.skeleton
    leg = float(skeleton.proportions["leg_length"])
    ch = PROGRAMS[kind](u, st, leg)
    rest = np.asarray(subject.vertices, dtype=float)
    soles = _sole_vertices(rest)
    feet = [soles[rest[soles, 0] < 0], soles[rest[soles, 0] >= 0]]  # left, right
    if "l_ankle_path" in ch:  # footprints given: the legs follow by inverse kinematics
        ankle_y = skeleton.rest_positions[skeleton.index("l_ankle"), 1]
        leg_ik(skeleton, ch, n, sole_offset=float(rest[soles, 1].mean() - ankle_y))
    R = _local_rotations(skeleton, ch, n, st)
    heading = np.broadcast_to(np.asarray(ch.get("heading", 0.0), float), (n,))
    root = _root_path(np.broadcast_to(np.asarray(ch["travel"], float), (n,)), heading)
    A, t = forward_kinematics(skeleton, R, root)
    vertices = _skin(rest, np.asarray(subject.skinning_weights, dtype=float), A, t)
    ground = rest[soles, 2].min()
    if "stairs" in ch:  # each foot stands on the step under its sole's centre
        path = root[:, :2] + skeleton.rest_positions[skeleton.index("pelvis"), :2]
        support = [stair_support(along_path(vertices[:, f, :2].mean(axis=1), path),
                                  ch["stairs"]) for f in feet]
    else:  # flat ground
        support = [np.zeros(n), np.zeros(n)]
    # lifted so that the foot lowest above its ground stands on it (plus any flight)
    clearance = np.min([vertices[:, f, 2].min(axis=1) - g for f, g in
                        zip(feet, support, strict=True)], axis=0)
    lift = np.broadcast_to(np.asarray(ch.get("flight", 0.0), float), (n,)) + ground - clearance
    vertices[:, :, 2] += lift[:, None]
    root[:, 2] = lift
    correction = _foot_lock(vertices, feet, [g + ground for g in support])
    vertices[:, :, :2] += correction[:, None]
    root[:, :2] += correction
    floor = np.minimum(support[0], support[1])
    metadata = {
        "kind": kind,
        "subject": subject.name,
        "fps": float(fps),
        "phase": u,
        "style": st,
        "root_translation": root,
        "heading": np.deg2rad(heading).copy(),
        "floor_height": floor,
    }
    return MeshSequence(vertices, subject.faces, fps=fps, name=f"{subject.name}_{kind}",
                        metadata=metadata)
