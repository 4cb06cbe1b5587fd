"""Dense temporal correspondence between paired motions (paper sec. 5.1).

For one training pair (a source and a target motion with a few user keyposes) the
densification has two stages:

1. :func:`association_cost` -- per body part, a Bayesian linear map ``y = M x + e`` fitted on
   the keypose pairs predicts, for every source frame, a Gaussian over target poses; the cost
   of associating source frame ``i`` with target frame ``j`` is the negative log of the
   (unnormalised) probability of ``y_j`` under it, summed over the parts.
2. :func:`constrained_dtw` -- the least-cost monotone, continuous path through that cost
   matrix that passes through every keypose and never takes more than ``max_run``
   consecutive horizontal or vertical steps.

Before both, :func:`refine_keyposes` moves each keypose, within a few frames of where it
was clicked, to where the association cost of the other keyposes puts it (soft anchors),
so that a keypose clicked a frame or two off does not drag the path with it.

:class:`DTWDensifier` runs both on every training pair and pools the result into the
dense paired training set (one row per source frame) consumed by the regressors,
``cross_validate`` and ``learning_curve`` (``groups`` = the pair id).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from sklmotion._association import (
    association_cost,
    bayesian_linear_map,
    check_features,
    check_keyposes,
    predictive_distribution,
)
from sklmotion._dtw import constrained_dtw
from sklmotion._keyposes import refine_keyposes
from sklmotion._validation import Bool, Interval, Options, check_params

__all__ = [
    "constrained_dtw",
    "bayesian_linear_map",
    "predictive_distribution",
    "association_cost",
    "refine_keyposes",
    "path_to_mapping",
    "DenseCorrespondence",
    "DTWDensifier",
]

_REPRESENTATIVES = ("middle", "least_cost", "first")


@dataclass(eq=False)
class DenseCorrespondence:
    """The dense paired training set: one row per source frame of every training pair.

    Rows are ordered by pair, then by increasing source frame (target frames are then
    non-decreasing within a pair).

    Attributes
    ----------
    X : ndarray of shape (n_rows, n_source_features)
        Source frame features (all columns, not only the parts used for the cost).
    Y : ndarray of shape (n_rows, n_target_features)
        Features of the target frame each source frame is mapped to (the paper's phi).
    pair : ndarray of shape (n_rows,)
        Index of the training pair of each row; :attr:`groups` for ``GroupKFold``.
    source_frame, target_frame : ndarray of shape (n_rows,)
        Frame indices of each row within its pair's sequences.
    is_keypose : ndarray of shape (n_rows,)
        Whether ``(source_frame, target_frame)`` is one of the user keyposes.
    paths : list of ndarray of shape (n_steps, 2)
        The full warping path of each pair.
    path_costs : ndarray of shape (n_pairs,)
        Total association cost along each path.
    """

    X: np.ndarray
    Y: np.ndarray
    pair: np.ndarray
    source_frame: np.ndarray
    target_frame: np.ndarray
    is_keypose: np.ndarray
    paths: list = field(default_factory=list)
    path_costs: np.ndarray = field(default_factory=lambda: np.empty(0))

    @property
    def groups(self) -> np.ndarray:
        """The pair id of each row (``groups=`` for ``GroupKFold``, ``cross_validate``...)."""
        return self.pair

    def __len__(self) -> int:
        return len(self.pair)

    def mapping(self, pair: int) -> tuple[np.ndarray, np.ndarray]:
        """``(source frames, target frames)`` of one pair: phi restricted to its rows."""
        rows = self.pair == pair
        if not rows.any():
            raise ValueError(f"no rows for pair {pair}; pairs are 0..{len(self.paths) - 1}")
        return self.source_frame[rows], self.target_frame[rows]

    def __repr__(self) -> str:
        return (f"DenseCorrespondence(n_rows={len(self)}, n_pairs={len(self.paths)}, "
                f"n_keypose_rows={int(self.is_keypose.sum())})")


def path_to_mapping(path, cost=None, keyposes=None, representative: str = "middle"
                    ) -> tuple[np.ndarray, np.ndarray]:
    """One target frame per source frame of a warping path.

    A path visits several target frames for a source frame during a horizontal run. The
    representative is a keypose's target frame when the source frame is a keypose (so every
    keypose survives), otherwise the middle cell of the run (``"middle"``, the lower one of
    two), the least-cost cell (``"least_cost"``, needs ``cost``: the most probable
    association among those the path allows) or the first one (``"first"``).

    Returns
    -------
    source_frames, target_frames : ndarray of shape (n_source_frames_on_path,)

    Examples
    --------
    >>> import numpy as np
    >>> path = np.array([[0, 0], [0, 1], [1, 2], [1, 3], [1, 4]])
    >>> [a.tolist() for a in path_to_mapping(path, representative="middle")]
    [[0, 1], [0, 3]]
    """
    if representative not in _REPRESENTATIVES:
        raise ValueError(f"representative must be one of {_REPRESENTATIVES}; got "
                         f"{representative!r}")
    P = np.asarray(path, dtype=np.int64)
    rows, start, counts = np.unique(P[:, 0], return_index=True, return_counts=True)
    if representative == "first":
        pick = start
    elif representative == "middle":
        pick = start + (counts - 1) // 2
    else:
        if cost is None:
            raise ValueError("representative='least_cost' needs the cost matrix")
        values = np.asarray(cost)[P[:, 0], P[:, 1]]
        order = np.lexsort((np.arange(len(P)), values, P[:, 0]))  # per row, cheapest first
        pick = order[np.searchsorted(P[order, 0], rows)]
    targets = P[pick, 1].copy()
    if keyposes is not None:
        # a keypose's source frame maps to its target frame (the first keypose listed wins
        # if several share a source frame); keyposes off the path are ignored
        on_path = {tuple(p) for p in P.tolist()}
        for i, j in np.asarray(keyposes, dtype=np.int64)[::-1].tolist():
            k = np.searchsorted(rows, i)
            if (i, j) in on_path:
                targets[k] = j
    return rows, targets


class DTWDensifier(BaseEstimator):
    """Dense frame correspondences of training motion pairs from a few keyposes.

    For every pair: the keyposes refined within ``keypose_tolerance`` frames
    (:func:`refine_keyposes`), the association cost of :func:`association_cost` (per-part
    Bayesian linear maps fitted on the pair's keyposes), then :func:`constrained_dtw` through
    the keyposes with at most ``max_run`` consecutive horizontal or vertical steps, then one
    target frame per source frame (:func:`path_to_mapping`). The rows of all pairs are
    pooled into a :class:`DenseCorrespondence`. Sequences of different lengths and frame
    rates need nothing special as long as the rate ratio stays below ``max_run + 1`` (e.g.
    25 vs 50 fps: about two target frames per source frame).

    The input is a list of pairs, not one ``X`` array, so the estimator checks of
    ``parametrize_with_checks`` do not apply; ``clone``, ``get_params`` and pickling work as
    usual.

    Parameters
    ----------
    max_run : int or None, default=3
        Run limit of :func:`constrained_dtw` (steps, not cells).
    noise_variance : float, default=0.01
        Noise variance ``s2`` of the per-part linear maps.
    include_noise : bool, default=True
        Add ``s2`` to the predictive variance (see :func:`predictive_distribution`);
        ``False`` is the paper's formula.
    parts : str or list of str, optional
        Blocks used for the cost; default all blocks except ``"rigid"``.
    source_blocks, target_blocks : mapping of str to slice, optional
        Named column blocks of the source / target features (the encoders' ``blocks_``);
        ``None`` for both: the whole feature vector is one block.
    span : {"full", "anchors"}, default="full"
        Path from first to last frames, or only between the first and last keyposes (rows
        are then produced only for the source frames in that span).
    representative : {"middle", "least_cost", "first"}, default="middle"
        Which target frame of a horizontal run a source frame maps to (keyposes always map
        to their own target frame); see :func:`path_to_mapping`. ``"middle"`` is the
        default because it came closest to the ground truth in our measurements
        (``asv_bench/RESULTS.md``).
    store_costs : bool, default=True
        Keep each pair's cost matrix in ``cost_matrices_`` (for plotting).
    keypose_tolerance : int, default=2
        How many frames, in either sequence, a user's keypose may be off. Each keypose's
        target frame moves within ``+-ceil(keypose_tolerance * (1 + f_t / f_s))`` target
        frames to the association-cost optimum of the other keyposes
        (:func:`refine_keyposes`), and the path goes through the moved keyposes. ``0``
        keeps the keyposes as exact anchors (the paper). The default because keyposes
        clicked 1-2 frames off, as people click them, otherwise shift the whole
        correspondence near them: on realistic pairs (two bodies posed by motion capture,
        clicks 1-2 frames off) refining more than halved the mean frame error of the
        dense correspondence (e.g. 0.97 -> 0.43 target frames, 0.35 with the true
        keyposes).

    Attributes
    ----------
    dense_ : DenseCorrespondence
        The pooled dense pairs (``X``, ``Y``, ``groups``, frames, keypose flags, paths).
    paths_ : list of ndarray of shape (n_steps, 2)
        Warping path per pair (same objects as ``dense_.paths``).
    keyposes_ : list of ndarray of shape (n_keyposes, 2)
        The keyposes the path goes through, per pair: refined (sorted by source frame) if
        ``keypose_tolerance > 0``, else as given.
    given_keyposes_ : list of ndarray of shape (n_keyposes, 2)
        The validated keyposes as given, per pair.
    cost_matrices_ : list of ndarray of shape (f_s, f_t)
        Association cost per pair (only if ``store_costs``).
    n_pairs_ : int

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 1, 20)
    >>> source = np.c_[np.sin(3 * t), np.cos(3 * t)]
    >>> u = np.linspace(0, 1, 40)  # the same motion at twice the frame rate
    >>> target = np.c_[np.sin(3 * u), np.cos(3 * u), u]
    >>> densifier = DTWDensifier().fit([(source, target, [(0, 0), (10, 20), (19, 39)])])
    >>> dense = densifier.dense_
    >>> dense.X.shape, dense.Y.shape, int(dense.is_keypose.sum())
    ((20, 2), (20, 3), 3)
    """

    def __init__(self, *, max_run: int | None = 3, noise_variance: float = 0.01,
                 include_noise: bool = True, parts=None, source_blocks=None,
                 target_blocks=None, span: str = "full", representative: str = "middle",
                 store_costs: bool = True, keypose_tolerance: int = 2):
        self.max_run = max_run
        self.noise_variance = noise_variance
        self.include_noise = include_noise
        self.parts = parts
        self.source_blocks = source_blocks
        self.target_blocks = target_blocks
        self.span = span
        self.representative = representative
        self.store_costs = store_costs
        self.keypose_tolerance = keypose_tolerance

    _param_rules = {
        "max_run": [None, Interval(numbers.Integral, 1)],
        "noise_variance": [Interval(numbers.Real, 0, None, closed="neither")],
        "include_noise": [Bool()],
        "span": [Options("full", "anchors")],
        "representative": [Options(*_REPRESENTATIVES)],
        "store_costs": [Bool()],
        "keypose_tolerance": [Interval(numbers.Integral, 0)],
    }

    def _check_params(self) -> None:
        check_params(self)

    def fit(self, pairs: Sequence, y=None) -> DTWDensifier:
        """Densify every training pair.

        Parameters
        ----------
        pairs : sequence of (source_features, target_features, keyposes)
            Per pair: the source sequence features ``(f_s, n_source_features)``, the target
            sequence features ``(f_t, n_target_features)`` and the keyposes
            ``(n_keyposes, 2)`` as (source frame, target frame). Feature widths must be the
            same in every pair.
        y : None
            Ignored.

        Returns
        -------
        self
        """
        self._check_params()
        pairs = list(pairs)
        if not pairs:
            raise ValueError("pairs is empty: give at least one (source, target, keyposes)")
        widths = None
        X, Y, pair_id, src_f, tgt_f, is_key, paths, totals, keys, costs = ([] for _ in range(10))
        given_keys = []
        for k, item in enumerate(pairs):
            if len(item) != 3:
                raise ValueError(f"pair {k} must be (source_features, target_features, "
                                 f"keyposes); got {len(item)} items")
            Xs = check_features(item[0], f"pair {k}: source features")
            Xt = check_features(item[1], f"pair {k}: target features")
            if widths is None:
                widths = (Xs.shape[1], Xt.shape[1])
            elif (Xs.shape[1], Xt.shape[1]) != widths:
                raise ValueError(f"pair {k} has {Xs.shape[1]} source / {Xt.shape[1]} target "
                                 f"feature columns; pair 0 has {widths[0]} / {widths[1]}")
            given = check_keyposes(item[2], len(Xs), len(Xt), where=f" of pair {k}")
            try:
                cost, K, path, total = self._densify_pair(Xs, Xt, given)
            except ValueError as exc:
                raise ValueError(f"pair {k}: {exc}") from exc
            given_keys.append(given)
            rows, targets = path_to_mapping(path, cost, K, self.representative)
            key_set = {tuple(p) for p in K.tolist()}
            X.append(Xs[rows])
            Y.append(Xt[targets])
            pair_id.append(np.full(len(rows), k, dtype=np.int64))
            src_f.append(rows)
            tgt_f.append(targets)
            is_key.append(np.array([(i, j) in key_set for i, j in zip(rows.tolist(),
                                                                      targets.tolist(),
                                                                      strict=True)],
                                   dtype=bool))
            paths.append(path)
            totals.append(total)
            keys.append(K)
            if self.store_costs:
                costs.append(cost)
        self.dense_ = DenseCorrespondence(
            X=np.vstack(X), Y=np.vstack(Y), pair=np.concatenate(pair_id),
            source_frame=np.concatenate(src_f), target_frame=np.concatenate(tgt_f),
            is_keypose=np.concatenate(is_key), paths=paths, path_costs=np.asarray(totals))
        self.paths_ = paths
        self.keyposes_ = keys
        self.given_keyposes_ = given_keys
        if self.store_costs:
            self.cost_matrices_ = costs
        self.n_pairs_ = len(pairs)
        return self

    def _densify_pair(self, Xs, Xt, given):
        """Cost, keyposes used, path and path cost of one pair."""
        cost_kw = dict(source_blocks=self.source_blocks, target_blocks=self.target_blocks,
                       parts=self.parts, noise_variance=self.noise_variance,
                       include_noise=self.include_noise)
        K = given
        if self.keypose_tolerance:
            K = refine_keyposes(Xs, Xt, given, self.keypose_tolerance, max_run=self.max_run,
                                span=self.span, **cost_kw)
            cost = association_cost(Xs, Xt, K, **cost_kw)
            try:
                return (cost, K, *constrained_dtw(cost, K, self.max_run, self.span))
            except ValueError:
                # Each move was checked against its neighbours, but a run can still not
                # fit through two moved keyposes in a row: keep the keyposes as given.
                K = given
        cost = association_cost(Xs, Xt, K, **cost_kw)
        return (cost, K, *constrained_dtw(cost, K, self.max_run, self.span))

    def fit_densify(self, pairs: Sequence) -> DenseCorrespondence:
        """``fit(pairs)`` and return the :class:`DenseCorrespondence`."""
        return self.fit(pairs).dense_

    def mapping(self, pair: int) -> tuple[np.ndarray, np.ndarray]:
        """``(source frames, target frames)`` of one fitted pair (phi)."""
        check_is_fitted(self, "dense_")
        return self.dense_.mapping(pair)
