"""The default transfer benchmark: two subjects, paired motions, keyposes, ground truth.

Two different people (shape, mesh resolution, frame rate 25 vs 50 fps, personal movement
style) perform the same motion kinds. Every source/target pair of the same kind comes with
about five user-style keyposes (frame pairs at matching moments, clicked slightly off) and
the exact frame-to-frame ground-truth correspondence: for each source frame, the target
frame at the same motion phase (``metadata["phase"]`` of :func:`make_motion`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sklmotion.datasets.body import Subject, make_subject_pair
from sklmotion.datasets.motions import NOVEL_KINDS, TRAINING_KINDS, check_kind, make_motion
from sklmotion.sequence import MeshSequence

__all__ = [
    "SOURCE_STYLE",
    "TARGET_STYLE",
    "MotionPair",
    "TransferDataset",
    "phase_correspondence",
    "click_keyposes",
    "make_motion_pair",
    "make_transfer_dataset",
]

#: Movement style of the default source subject: long strides, lively arm swing, upright.
SOURCE_STYLE: dict = {
    "stride": 1.12, "arm_swing": 1.3, "knee_lift": 0.9, "cadence": 1.0, "lean": 2.0,
    "turn": 1.0, "elbow": 12.0, "arm_rest": 26.0, "crouch": 1.1, "bounce": 1.1,
    "timing": (0.04, -0.015, 0.008),
}
#: Movement style of the default target subject: shorter strides, slower, high knees,
#: stooped, arms held closer and more bent, a different time warp.
TARGET_STYLE: dict = {
    "stride": 0.86, "arm_swing": 0.7, "knee_lift": 1.2, "cadence": 0.86, "lean": 8.0,
    "turn": 0.8, "elbow": 26.0, "arm_rest": 32.0, "crouch": 0.9, "bounce": 0.85,
    "timing": (-0.035, 0.018, -0.006),
}
SOURCE_FPS = 25.0
TARGET_FPS = 50.0


@dataclass(eq=False)
class MotionPair:
    """A source and a target sequence of the same motion kind, with their correspondence.

    Attributes
    ----------
    source, target : MeshSequence
    keyposes : ndarray of shape (n_keyposes, 2), int
        ``(source frame, target frame)`` pairs given as a user would click them: near
        matching moments, strictly increasing in both columns.
    correspondence : ndarray of shape (source.n_frames,), int
        Ground truth: for each source frame, the target frame at the same motion phase
        (non-decreasing).
    kind : str
    """

    source: MeshSequence
    target: MeshSequence
    keyposes: np.ndarray
    correspondence: np.ndarray
    kind: str

    def __post_init__(self) -> None:
        k = np.asarray(self.keyposes)
        c = np.asarray(self.correspondence)
        where = f"MotionPair {self.kind!r}"
        if k.ndim != 2 or k.shape[1] != 2 or not np.issubdtype(k.dtype, np.integer):
            raise ValueError(f"{where}: keyposes must be an (L, 2) int array; got {k.shape}")
        if c.shape != (self.source.n_frames,) or not np.issubdtype(c.dtype, np.integer):
            raise ValueError(f"{where}: correspondence must be {self.source.n_frames} ints "
                             f"(one per source frame); got shape {c.shape}")
        for col, seq, name in ((0, self.source, "source"), (1, self.target, "target")):
            if k.size and (k[:, col].min() < 0 or k[:, col].max() >= seq.n_frames):
                raise ValueError(f"{where}: {name} keypose frames must lie in "
                                 f"[0, {seq.n_frames - 1}]; got {k[:, col].tolist()}")
        if c.size and (c.min() < 0 or c.max() >= self.target.n_frames):
            raise ValueError(f"{where}: correspondence refers to target frames outside "
                             f"[0, {self.target.n_frames - 1}]")
        self.keyposes = k.astype(np.int64)
        self.correspondence = c.astype(np.int64)

    def __repr__(self) -> str:
        return (f"MotionPair(kind={self.kind!r}, source={self.source.n_frames} frames "
                f"@ {self.source.fps:g} fps, target={self.target.n_frames} frames "
                f"@ {self.target.fps:g} fps, keyposes={len(self.keyposes)})")


@dataclass(eq=False)
class TransferDataset:
    """Two subjects with paired training motions and paired novel test motions.

    Attributes
    ----------
    source, target : Subject
    train : list of MotionPair
        Training kinds (walk, jog, jump, long jump, bend and pick up).
    test : list of MotionPair
        Novel kinds (duck, push, upstairs, downstairs, run to walk), with ground truth.
    """

    source: Subject
    target: Subject
    train: list[MotionPair] = field(default_factory=list)
    test: list[MotionPair] = field(default_factory=list)

    def pair(self, kind: str) -> MotionPair:
        """The training or test pair of a motion kind."""
        for p in self.train + self.test:
            if p.kind == kind:
                return p
        kinds = [p.kind for p in self.train + self.test]
        raise KeyError(f"no pair of kind {kind!r}; kinds: {kinds}")

    def __repr__(self) -> str:
        def rows(pairs):
            return "".join(f"\n    {p!r}," for p in pairs)

        n_s = sum(p.source.n_frames for p in self.train)
        return (f"TransferDataset(\n  source={self.source!r},\n  target={self.target!r},\n"
                f"  train=[{rows(self.train)}\n  ],  # {n_s} source frames\n"
                f"  test=[{rows(self.test)}\n  ],\n)")


def phase_correspondence(source_phase: np.ndarray, target_phase: np.ndarray) -> np.ndarray:
    """For each source frame, the target frame whose phase is nearest.

    Parameters
    ----------
    source_phase, target_phase : 1-D arrays, non-decreasing

    Returns
    -------
    ndarray of int, shape (len(source_phase),), non-decreasing

    Examples
    --------
    >>> phase_correspondence([0.0, 0.5, 1.0], [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]).tolist()
    [0, 2, 5]
    """
    ps = np.asarray(source_phase, dtype=float)
    pt = np.asarray(target_phase, dtype=float)
    for name, p in (("source_phase", ps), ("target_phase", pt)):
        if p.ndim != 1 or p.size == 0 or np.any(np.diff(p) < 0):
            raise ValueError(f"{name} must be a non-empty, non-decreasing 1-D array")
    right = np.clip(np.searchsorted(pt, ps), 1, max(pt.size - 1, 1))
    if pt.size == 1:
        return np.zeros(ps.size, dtype=np.int64)
    left = right - 1
    pick_left = np.abs(ps - pt[left]) <= np.abs(pt[right] - ps)
    return np.where(pick_left, left, right).astype(np.int64)


def click_keyposes(
    source_phase: np.ndarray,
    target_phase: np.ndarray,
    n_keyposes: int = 5,
    random_state: int | np.random.Generator | None = None,
) -> np.ndarray:
    """Keyposes as a person would click them: matching moments, a frame or two off.

    Moments are spread over the motion (phases near ``0.05 ... 0.95``, each moved by up to
    0.03); the source frame is the one at that phase moved by up to one frame, the target
    frame is the exact counterpart moved by up to two frames. Both columns are strictly
    increasing.

    Returns
    -------
    ndarray of shape (n_keyposes, 2), int

    Examples
    --------
    >>> import numpy as np
    >>> k = click_keyposes(np.linspace(0, 1, 70), np.linspace(0, 1, 150), random_state=0)
    >>> k.shape, bool(np.all(np.diff(k, axis=0) > 0))
    ((5, 2), True)
    """
    ps = np.asarray(source_phase, dtype=float)
    pt = np.asarray(target_phase, dtype=float)
    if n_keyposes < 1 or n_keyposes > min(ps.size, pt.size):
        raise ValueError(f"n_keyposes must be in [1, {min(ps.size, pt.size)}]; got {n_keyposes}")
    rng = np.random.default_rng(random_state)
    moments = np.linspace(0.05, 0.95, n_keyposes) + rng.uniform(-0.03, 0.03, n_keyposes)
    src = phase_correspondence(np.clip(moments, 0, 1), ps)
    truth = phase_correspondence(ps[src], pt)
    src = np.clip(src + rng.integers(-1, 2, n_keyposes), 0, ps.size - 1)
    tgt = np.clip(truth + rng.integers(-2, 3, n_keyposes), 0, pt.size - 1)
    for col, n in ((src, ps.size), (tgt, pt.size)):  # keep the clicks in order
        for i in range(1, n_keyposes):
            col[i] = max(col[i], col[i - 1] + 1)
        if col[-1] >= n:
            raise ValueError("sequences too short for that many keyposes")
    return np.column_stack([src, tgt]).astype(np.int64)


def make_motion_pair(
    source: Subject,
    target: Subject,
    kind: str,
    source_fps: float = SOURCE_FPS,
    target_fps: float = TARGET_FPS,
    source_style: dict | None = None,
    target_style: dict | None = None,
    n_keyposes: int = 5,
    random_state: int | np.random.Generator | None = None,
) -> MotionPair:
    """Both subjects perform ``kind``; keyposes and ground truth from their phases.

    Examples
    --------
    >>> from sklmotion.datasets.body import make_subject
    >>> a = make_subject(900, name="a", random_state=0)
    >>> b = make_subject(1000, {"height": 1.9}, name="b", random_state=1)
    >>> make_motion_pair(a, b, "walk", random_state=0)  # doctest: +ELLIPSIS
    MotionPair(kind='walk', source=... frames @ 25 fps, target=... frames @ 50 fps, keyposes=5)
    """
    kind = check_kind(kind)
    rng = np.random.default_rng(random_state)
    seeds = rng.integers(0, 2**31 - 1, size=3)
    s = make_motion(source, kind, fps=source_fps, style=source_style,
                    random_state=int(seeds[0]))
    t = make_motion(target, kind, fps=target_fps, style=target_style,
                    random_state=int(seeds[1]))
    ps, pt = s.metadata["phase"], t.metadata["phase"]
    return MotionPair(s, t, click_keyposes(ps, pt, n_keyposes, random_state=int(seeds[2])),
                      phase_correspondence(ps, pt), kind)


def make_transfer_dataset(
    random_state: int | None = 0,
    *,
    train_kinds: tuple[str, ...] = TRAINING_KINDS,
    test_kinds: tuple[str, ...] = NOVEL_KINDS,
    subjects: tuple[Subject, Subject] | None = None,
    n_keyposes: int = 5,
) -> TransferDataset:
    """The default benchmark: two subjects, five paired training motions, novel test pairs.

    The source (:func:`~sklmotion.datasets.body.make_subject_pair`, ~2700 vertices) moves
    in :data:`SOURCE_STYLE` at 25 fps, the target (~5000 vertices) in :data:`TARGET_STYLE`
    at 50 fps. The five training pairs hold about 350 source frames in total.

    Parameters
    ----------
    random_state : int or None, default=0
        Seeds the subjects' shapes and every take's variation; same seed, same dataset.
    train_kinds, test_kinds : tuple of str
        Motion kinds of the two splits (defaults: all training and all novel kinds).
    subjects : (Subject, Subject), optional
        Use these subjects instead of generating the default pair.
    n_keyposes : int, default=5
        Keyposes per pair.

    Returns
    -------
    TransferDataset

    Examples
    --------
    >>> ds = make_transfer_dataset(0, train_kinds=("walk",), test_kinds=())  # doctest: +SKIP
    >>> ds.train[0].source.fps, ds.train[0].target.fps  # doctest: +SKIP
    (25.0, 50.0)
    """
    train_kinds = tuple(check_kind(k) for k in train_kinds)
    test_kinds = tuple(check_kind(k) for k in test_kinds)
    if subjects is None:
        source, target = make_subject_pair(random_state=random_state)
    else:
        source, target = subjects
    rng = np.random.default_rng(random_state)
    seeds = dict(zip(TRAINING_KINDS + NOVEL_KINDS,
                     rng.integers(0, 2**31 - 1, size=len(TRAINING_KINDS + NOVEL_KINDS)),
                     strict=True))

    def pairs(kinds):
        return [make_motion_pair(source, target, k, source_style=SOURCE_STYLE,
                                 target_style=TARGET_STYLE, n_keyposes=n_keyposes,
                                 random_state=int(seeds[k])) for k in kinds]

    return TransferDataset(source, target, pairs(train_kinds), pairs(test_kinds))
