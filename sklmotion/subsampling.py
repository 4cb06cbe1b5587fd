"""Subsampling dense training pairs by time.

Consecutive frames of a capture are nearly the same pose, so a long training motion holds
far more pairs than a Gaussian process needs. :func:`subsample_by_time` keeps every
keypose row (the user's own correspondences) and spreads the remaining budget uniformly in
time over each motion.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np

__all__ = ["subsample_by_time"]


def _spread(n: int, k: int) -> np.ndarray:
    """k of range(n) evenly spread in time: the centres of k equal bins (distinct, k <= n)."""
    return np.floor((np.arange(k) + 0.5) * n / k).astype(np.int64)


def subsample_by_time(pair, is_keypose, max_pairs: int) -> np.ndarray:
    """Rows to keep: every keypose row, the rest spread uniformly in time per motion.

    The budget left after the keypose rows is shared among the training motions in
    proportion to their number of non-keypose rows (largest remainders), and inside each
    motion the kept rows are the centres of equal stretches of its non-keypose rows (rows
    are assumed in time order within a motion, as ``DenseCorrespondence`` stores them).

    Parameters
    ----------
    pair : array-like of int, shape (n_rows,)
        Training motion (pair) of each row.
    is_keypose : array-like of bool, shape (n_rows,)
        Rows that are user keyposes; they are always kept.
    max_pairs : int
        Number of rows to keep (>= 1). If it is at least ``n_rows`` every row is kept;
        if the keyposes alone exceed it they are all kept anyway (with a warning).

    Returns
    -------
    rows : ndarray of int
        Sorted row indices.

    Examples
    --------
    >>> import numpy as np
    >>> pair = np.repeat([0, 1], [10, 5])
    >>> key = np.zeros(15, dtype=bool)
    >>> key[[0, 9, 12]] = True
    >>> subsample_by_time(pair, key, 7)
    array([ 0,  2,  5,  7,  9, 12, 13])
    """
    pair = np.asarray(pair)
    is_keypose = np.asarray(is_keypose, dtype=bool)
    if pair.ndim != 1 or is_keypose.shape != pair.shape:
        raise ValueError(
            f"pair and is_keypose must be 1-D of one length, got shapes {pair.shape} and "
            f"{is_keypose.shape}"
        )
    if isinstance(max_pairs, bool) or not isinstance(max_pairs, numbers.Integral) \
            or max_pairs < 1:
        raise ValueError(f"max_pairs must be an int >= 1, got {max_pairs!r}")
    n_rows = pair.shape[0]
    if max_pairs >= n_rows:
        return np.arange(n_rows)
    n_key = int(is_keypose.sum())
    if n_key > max_pairs:
        warnings.warn(
            f"max_pairs={max_pairs} is below the {n_key} keypose rows; keeping all keyposes",
            UserWarning, stacklevel=2,
        )
    budget = max(int(max_pairs) - n_key, 0)
    motions = np.unique(pair)
    free = [np.flatnonzero((pair == p) & ~is_keypose) for p in motions]
    sizes = np.array([len(f) for f in free], dtype=float)
    share = budget * sizes / max(sizes.sum(), 1.0)
    quota = np.floor(share).astype(int)
    left = budget - int(quota.sum())
    if left > 0:
        quota[np.argsort(-(share - quota), kind="stable")[:left]] += 1
    quota = np.minimum(quota, sizes.astype(int))
    kept = [np.flatnonzero(is_keypose)]
    kept += [rows[_spread(len(rows), k)] for rows, k in zip(free, quota, strict=True) if k]
    return np.sort(np.concatenate(kept))
