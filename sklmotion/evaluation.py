"""The paper's evaluation protocol (sec. 7) on annotated motion pairs.

The paper evaluates the pose mapping on *fully annotated* frame correspondences: every
frame of every training pair is paired with its true counterpart, the frame pairs are
split at random 70% / 30% into training and cross-validation rows, and learning curves
show the vertex RMSE of the decoded target meshes against the training fraction, in both
directions. These helpers build those sets from :class:`~sklmotion.datasets.MotionPair`
objects (or anything with ``source``, ``target``, ``keyposes``, ``correspondence``):

- :func:`encode_subject` fits the per-subject encoders (rigid displacement + body-part PCA);
- :func:`true_frames` gives the ground-truth output frame of every input frame;
- :func:`ground_truth_pairs` pools the encoded ground-truth frame pairs of all motions;
- :func:`dtw_pairs` the same rows labelled by :class:`~sklmotion.densify.DTWDensifier`
  from the keyposes alone (what a user without annotations trains on);
- :func:`error_budget` (for one transferred motion and its truth) how much of the
  error each stage causes: every block of the prediction swapped for its true value;
- :func:`vertex_deviation` (for one transferred motion, no truth needed) the model's
  expected deviation of every vertex, from its calibrated posterior std;
- :func:`train_cv_split` the fixed 70/30 split, its training rows ordered so that
  ``sklearn.model_selection.learning_curve(..., cv=[(train, cv)], shuffle=False)`` trains on
  nested prefixes, optionally seeded with the keypose rows first (the paper's fig. 8).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from sklearn.frozen import FrozenEstimator
from sklearn.utils import check_random_state

from sklmotion._error_budget import ErrorBudget, error_budget, placement_metrics
from sklmotion._transfer_training import fit_subject_encoders
from sklmotion._uncertainty import vertex_deviation
from sklmotion.datasets.transfer import phase_correspondence
from sklmotion.densify import DTWDensifier
from sklmotion.parts import BodyPartPCA
from sklmotion.rigid import RigidDisplacementEncoder
from sklmotion.segmentation import Segmentation
from sklmotion.sequence import MeshSequence

__all__ = [
    "DIRECTIONS",
    "EncodedSubject",
    "ErrorBudget",
    "error_budget",
    "placement_metrics",
    "vertex_deviation",
    "FramePairs",
    "encode_subject",
    "true_frames",
    "ground_truth_pairs",
    "dtw_pairs",
    "train_cv_split",
]

#: The two mapping directions of the evaluation.
DIRECTIONS = ("source->target", "target->source")


def _check_direction(direction: str) -> bool:
    """True for source->target, False for target->source; else a clear error."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}; got {direction!r}")
    return direction == DIRECTIONS[0]


@dataclass(eq=False)
class EncodedSubject:
    """A subject's fitted encoders and the features of each of its training motions.

    Attributes
    ----------
    rigid : RigidDisplacementEncoder
    parts : BodyPartPCA
    features : list of ndarray of shape (n_frames_k, n_features)
        ``parts.transform(rigid.transform(motion k))``, one array per motion.
    """

    rigid: RigidDisplacementEncoder
    parts: BodyPartPCA
    features: list = field(default_factory=list)


def encode_subject(
    sequences: Sequence[MeshSequence],
    segmentation: Segmentation | None = None,
    n_components: int | dict = 20,
    *,
    part_alignment: str = "rigid",
    random_state=0,
) -> EncodedSubject:
    """Fit one subject's encoders on all its motions (as :class:`MotionTransfer` does).

    :class:`~sklmotion.rigid.RigidDisplacementEncoder` on the stacked motions, then
    :class:`~sklmotion.parts.BodyPartPCA` on the aligned frames.

    Parameters
    ----------
    sequences : list of MeshSequence
        The subject's motions (one topology).
    segmentation : Segmentation or None, default=None
        Body parts; None is whole-body mode (one part, ``n_components`` coefficients).
    n_components : int or dict, default=20
        PCA coefficients per part (the paper: 20).
    part_alignment : {"rigid", "none"}, default="rigid"
        Passed to :class:`BodyPartPCA`.
    random_state : int or None, default=0
        Passed to :class:`BodyPartPCA`.

    Returns
    -------
    EncodedSubject

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.sequence import MeshSequence
    >>> rng = np.random.default_rng(0)
    >>> faces = np.array([[0, 1, 2], [0, 2, 3]])
    >>> takes = [MeshSequence(rng.normal(size=(n, 4, 3)), faces) for n in (6, 5)]
    >>> enc = encode_subject(takes, n_components=3)
    >>> [f.shape for f in enc.features], enc.parts.blocks_
    ([(6, 9), (5, 9)], {'rigid': slice(0, 6, None), 'body': slice(6, 9, None)})
    """
    seqs = list(sequences)
    if not seqs or not all(isinstance(s, MeshSequence) for s in seqs):
        raise TypeError("sequences must be a non-empty list of MeshSequence objects")
    _, lengths, rigid, Z, parts = fit_subject_encoders(
        seqs, segmentation, n_components=n_components, part_alignment=part_alignment,
        random_state=random_state)
    F = parts.transform(Z)
    return EncodedSubject(rigid, parts, np.split(F, np.cumsum(lengths)[:-1]))


def _inverse_mapping(correspondence: np.ndarray, n_target: int) -> np.ndarray:
    """For each target frame, the source frame whose mapped target frame is nearest."""
    j = np.arange(n_target)
    right = np.clip(np.searchsorted(correspondence, j), 0, len(correspondence) - 1)
    left = np.clip(right - 1, 0, None)
    pick_left = np.abs(correspondence[left] - j) <= np.abs(correspondence[right] - j)
    return np.where(pick_left, left, right).astype(np.int64)


def true_frames(pair, direction: str = "source->target") -> np.ndarray:
    """The ground-truth output frame of every input frame of one motion pair.

    ``source->target``: ``pair.correspondence`` (one target frame per source frame).
    ``target->source``: one source frame per *target* frame. When both sequences carry
    ``metadata["phase"]`` (the synthetic captures do) it is the source frame at the
    nearest motion phase, the same definition ``correspondence`` was built with;
    otherwise the source frame whose corresponding target frame is nearest.

    Parameters
    ----------
    pair : MotionPair
    direction : {"source->target", "target->source"}

    Returns
    -------
    ndarray of int, one entry per input frame, non-decreasing

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from sklmotion.sequence import MeshSequence
    >>> import numpy as np
    >>> seq = lambda n: MeshSequence(np.zeros((n, 3, 3)), np.array([[0, 1, 2]]))
    >>> pair = SimpleNamespace(source=seq(3), target=seq(6),
    ...                        correspondence=np.array([0, 2, 5]))
    >>> true_frames(pair, "target->source").tolist()
    [0, 0, 1, 1, 2, 2]
    """
    forward = _check_direction(direction)
    corr = np.asarray(pair.correspondence, dtype=np.int64)
    if forward:
        return corr
    ps = pair.source.metadata.get("phase") if pair.source.metadata else None
    pt = pair.target.metadata.get("phase") if pair.target.metadata else None
    if ps is not None and pt is not None:
        return phase_correspondence(pt, ps)
    return _inverse_mapping(corr, pair.target.n_frames)


@dataclass(eq=False)
class FramePairs:
    """Encoded input/output frame pairs of several motions in one direction.

    Rows are ordered by motion, then by increasing input frame; there is one row per
    input frame (the same rows, in the same order, for :func:`ground_truth_pairs` and
    :func:`dtw_pairs`).

    Attributes
    ----------
    X : ndarray of shape (n_rows, n_input_features)
        Input subject features of each row's input frame.
    Y : ndarray of shape (n_rows, n_output_features)
        Output subject features of the frame it is paired with.
    pair : ndarray of shape (n_rows,)
        Motion index of each row (``groups`` for ``GroupKFold``).
    input_frame, output_frame : ndarray of shape (n_rows,)
        Frame indices within each motion's input / output sequence.
    is_keypose : ndarray of shape (n_rows,)
        Whether the input frame is one of the motion's keypose frames.
    input_encoder, output_encoder : BodyPartPCA
        The fitted encoders of the input and output subjects.
    direction : str
    """

    X: np.ndarray
    Y: np.ndarray
    pair: np.ndarray
    input_frame: np.ndarray
    output_frame: np.ndarray
    is_keypose: np.ndarray
    input_encoder: BodyPartPCA
    output_encoder: BodyPartPCA
    direction: str

    @property
    def groups(self) -> np.ndarray:
        """The motion index of each row."""
        return self.pair

    def __len__(self) -> int:
        return len(self.pair)

    def regressor_params(self) -> dict:
        """``source_blocks`` and ``target_encoder`` for a regressor of this direction.

        Both wrapped in :class:`~sklearn.frozen.FrozenEstimator`, so ``clone`` (and with
        it ``learning_curve``) keeps them fitted; the vertex scorer then decodes the
        output features with ``output_encoder``.
        """
        return {"source_blocks": FrozenEstimator(self.input_encoder),
                "target_encoder": FrozenEstimator(self.output_encoder)}

    def __repr__(self) -> str:
        return (f"FramePairs({self.direction}, n_rows={len(self)}, "
                f"n_motions={len(np.unique(self.pair))}, "
                f"n_keypose_rows={int(self.is_keypose.sum())}, "
                f"X={self.X.shape[1]} / Y={self.Y.shape[1]} features)")


def _check_pairs(pairs, source: EncodedSubject, target: EncodedSubject) -> list:
    pairs = list(pairs)
    if not pairs:
        raise ValueError("pairs is empty: give the motion pairs the encoders were fitted on")
    for name, enc in (("source", source), ("target", target)):
        if len(enc.features) != len(pairs):
            raise ValueError(f"the {name} encoding holds {len(enc.features)} motions but "
                             f"{len(pairs)} pairs were given: encode the same motions, in "
                             "the same order")
    for k, p in enumerate(pairs):
        for name, enc, seq in (("source", source, p.source), ("target", target, p.target)):
            if len(enc.features[k]) != seq.n_frames:
                raise ValueError(f"pair {k} ({getattr(p, 'kind', '?')!r}): its {name} has "
                                 f"{seq.n_frames} frames but the {name} encoding of motion "
                                 f"{k} has {len(enc.features[k])}: encode the same motions, "
                                 "in the same order")
    return pairs


def _roles(pairs, source, target, forward):
    """(input encoding, output encoding, keypose columns (input, output) per pair)."""
    if forward:
        return source, target, [np.asarray(p.keyposes) for p in pairs]
    return target, source, [np.asarray(p.keyposes)[:, ::-1] for p in pairs]


def ground_truth_pairs(
    pairs, source: EncodedSubject, target: EncodedSubject, direction: str = "source->target"
) -> FramePairs:
    """Every input frame of every motion paired with its true output frame, encoded.

    Parameters
    ----------
    pairs : list of MotionPair
        The motions ``source`` and ``target`` were encoded from, in the same order.
    source, target : EncodedSubject
        From :func:`encode_subject` on ``[p.source for p in pairs]`` and
        ``[p.target for p in pairs]``.
    direction : {"source->target", "target->source"}
        ``source->target``: one row per source frame, with its target frame
        (``correspondence``); ``target->source``: one row per target frame, with its
        source frame (:func:`true_frames`).

    Returns
    -------
    FramePairs

    Examples
    --------
    >>> from sklmotion.datasets import make_transfer_dataset  # doctest: +SKIP
    >>> data = make_transfer_dataset(0, test_kinds=())  # doctest: +SKIP
    >>> source = encode_subject([p.source for p in data.train],  # doctest: +SKIP
    ...                         data.source.segmentation)
    >>> target = encode_subject([p.target for p in data.train],  # doctest: +SKIP
    ...                         data.target.segmentation)
    >>> ground_truth_pairs(data.train, source, target, "target->source")  # doctest: +SKIP
    FramePairs(target->source, n_rows=803, n_motions=5, n_keypose_rows=25, X=106 / Y=106 features)
    """
    forward = _check_direction(direction)
    pairs = _check_pairs(pairs, source, target)
    inp, out, keys = _roles(pairs, source, target, forward)
    X, Y, motion, in_f, out_f, is_key = ([] for _ in range(6))
    for k, p in enumerate(pairs):
        mapped = true_frames(p, direction)
        frames = np.arange(len(mapped))
        X.append(inp.features[k][frames])
        Y.append(out.features[k][mapped])
        motion.append(np.full(len(frames), k, dtype=np.int64))
        in_f.append(frames)
        out_f.append(mapped)
        is_key.append(np.isin(frames, keys[k][:, 0]))
    return FramePairs(np.vstack(X), np.vstack(Y), np.concatenate(motion),
                      np.concatenate(in_f), np.concatenate(out_f), np.concatenate(is_key),
                      inp.parts, out.parts, direction)


def dtw_pairs(
    pairs,
    source: EncodedSubject,
    target: EncodedSubject,
    direction: str = "source->target",
    *,
    max_run: int | None = 3,
    keypose_tolerance: int = 2,
) -> FramePairs:
    """The same rows as :func:`ground_truth_pairs`, labelled from the keyposes by DTW.

    :class:`~sklmotion.densify.DTWDensifier` on each motion's features and keyposes
    (swapped for ``target->source``), so every input frame gets the output frame the
    densification finds instead of the true one; keypose frames keep the output frame
    of their keypose as the densifier refined it (as clicked with
    ``keypose_tolerance=0``). The input features are those of :func:`ground_truth_pairs`,
    row for row: comparing the two isolates the effect of the labels.

    Parameters
    ----------
    pairs, source, target, direction
        As in :func:`ground_truth_pairs`.
    max_run : int or None, default=3
        Passed to :class:`DTWDensifier`.
    keypose_tolerance : int, default=2
        Passed to :class:`DTWDensifier`.

    Returns
    -------
    FramePairs
    """
    forward = _check_direction(direction)
    pairs = _check_pairs(pairs, source, target)
    inp, out, keys = _roles(pairs, source, target, forward)
    dense = DTWDensifier(max_run=max_run, source_blocks=inp.parts.blocks_,
                         target_blocks=out.parts.blocks_, store_costs=False,
                         keypose_tolerance=keypose_tolerance).fit(
        list(zip(inp.features, out.features, keys, strict=True))).dense_
    is_key = np.concatenate([np.isin(np.arange(len(f)), k[:, 0])
                             for f, k in zip(inp.features, keys, strict=True)])
    return FramePairs(dense.X, dense.Y, dense.pair, dense.source_frame, dense.target_frame,
                      is_key, inp.parts, out.parts, direction)


def train_cv_split(
    n_rows: int,
    test_size: float = 0.3,
    *,
    seed_rows=None,
    seeds_first: bool = False,
    random_state=0,
) -> tuple[np.ndarray, np.ndarray]:
    """A fixed random train / cross-validation split, training rows in learning order.

    The rows are shuffled once; the last ``round(test_size * n_rows)`` become the
    cross-validation rows, the others the training rows in their shuffled order, so
    prefixes of ``train`` are nested random subsets (``learning_curve`` with
    ``cv=[(train, cv)]`` and ``shuffle=False`` trains on prefixes). ``seed_rows``
    (e.g. ``FramePairs.is_keypose``) are always kept out of the cross-validation rows,
    so curves with and without seeding share one cross-validation set; with
    ``seeds_first`` they come first in ``train`` (the paper's fig. 8: training subsets
    seeded with the keyposes), the other rows following in the same shuffled order.

    Parameters
    ----------
    n_rows : int
    test_size : float, default=0.3
        Fraction of the rows held out for cross-validation.
    seed_rows : array-like of bool of shape (n_rows,) or of int, optional
        Rows that must be training rows.
    seeds_first : bool, default=False
        Put ``seed_rows`` first in ``train``.
    random_state : int, RandomState or None, default=0

    Returns
    -------
    train : ndarray of int
        Training row indices, in learning order.
    cv : ndarray of int
        Cross-validation row indices, sorted.

    Examples
    --------
    >>> import numpy as np
    >>> train, cv = train_cv_split(10, seed_rows=[7, 8], seeds_first=True)
    >>> len(train), len(cv), sorted(train[:2].tolist()), bool(np.isin([7, 8], cv).any())
    (7, 3, [7, 8], False)
    """
    if not isinstance(n_rows, numbers.Integral) or n_rows < 2:
        raise ValueError(f"n_rows must be an int >= 2; got {n_rows!r}")
    if not isinstance(test_size, numbers.Real) or not 0 < test_size < 1:
        raise ValueError(f"test_size must be a float in (0, 1); got {test_size!r}")
    seeds = _seed_mask(seed_rows, n_rows)
    n_cv = int(round(test_size * n_rows))
    if n_cv < 1 or n_cv > n_rows - 1:
        raise ValueError(f"test_size={test_size} leaves {n_cv} of {n_rows} rows for "
                         "cross-validation; need at least one row on each side")
    if n_cv > n_rows - seeds.sum():
        raise ValueError(f"{int(seeds.sum())} seed rows must stay in training, leaving "
                         f"{n_rows - int(seeds.sum())} rows for the {n_cv} "
                         "cross-validation rows")
    order = check_random_state(random_state).permutation(n_rows)
    candidates = order[~seeds[order]]
    cv = np.sort(candidates[len(candidates) - n_cv:])
    train = order[~np.isin(order, cv)]
    if seeds_first:
        train = np.concatenate([train[seeds[train]], train[~seeds[train]]])
    return train.astype(np.int64), cv.astype(np.int64)


def _seed_mask(seed_rows, n_rows: int) -> np.ndarray:
    if seed_rows is None:
        return np.zeros(n_rows, dtype=bool)
    s = np.asarray(seed_rows)
    if s.dtype == bool:
        if s.shape != (n_rows,):
            raise ValueError(f"seed_rows as a mask must have shape ({n_rows},); got {s.shape}")
        return s.copy()
    if s.size and (not np.issubdtype(s.dtype, np.integer) or s.min() < 0 or s.max() >= n_rows):
        raise ValueError(f"seed_rows must be a boolean mask or row indices in [0, {n_rows}); "
                         f"got {s.tolist()[:10]}")
    mask = np.zeros(n_rows, dtype=bool)
    mask[s.astype(np.int64)] = True
    return mask
