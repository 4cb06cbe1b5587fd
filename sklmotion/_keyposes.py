"""Soft keyposes: move each clicked keypose to the association-cost optimum near it.

Private module; the public name is re-exported by :mod:`sklmotion.densify`.
"""

from __future__ import annotations

import numpy as np

from sklmotion._association import association_cost, check_features, check_keyposes
from sklmotion._dtw import check_anchors, check_max_run, constrained_dtw

__all__ = ["refine_keyposes"]


def _loo_cost(Xs, Xt, fit_keys, rows: slice, cols: slice, **cost_kw) -> np.ndarray:
    """Association cost of the cells ``rows x cols`` from maps fitted on ``fit_keys``.

    ``association_cost`` fits on keyposes that index its own inputs, so the fitting poses
    go first and the block after them.
    """
    n = len(fit_keys)
    xs = np.vstack([Xs[fit_keys[:, 0]], Xs[rows]])
    xt = np.vstack([Xt[fit_keys[:, 1]], Xt[cols]])
    ids = np.arange(n)
    return association_cost(xs, xt, np.c_[ids, ids], **cost_kw)[n:, n:]


def _windows(K: np.ndarray, half_width: int, f_t: int) -> tuple[np.ndarray, np.ndarray]:
    """Target-frame window of each keypose, never reaching half-way to a neighbour's.

    Keyposes sorted by source frame, then target frame; two keyposes of the same source
    frame (or target frame) keep their place (empty window).
    """
    j = K[:, 1]
    lo = np.maximum(j - half_width, 0)
    hi = np.minimum(j + half_width, f_t - 1)
    gap = np.diff(j)
    lo[1:] = np.maximum(lo[1:], j[1:] - (gap - 1) // 2)
    hi[:-1] = np.minimum(hi[:-1], j[:-1] + (gap - 1) // 2)
    same_row = np.zeros(len(K), dtype=bool)
    same = (np.diff(K[:, 0]) == 0) | (gap == 0)
    same_row[1:] |= same
    same_row[:-1] |= same
    lo[same_row] = hi[same_row] = j[same_row]
    return lo, hi


def refine_keyposes(source_features, target_features, keyposes, tolerance: int = 2, *,
                    source_blocks=None, target_blocks=None, parts=None,
                    noise_variance: float = 0.01, include_noise: bool = True,
                    max_run: int | None = 3, span: str = "full",
                    max_sweeps: int = 10) -> np.ndarray:
    """Keyposes moved to where the association cost puts them (soft anchors).

    A keypose clicked a frame or two off drags the whole warping path near it, because the
    path is forced through it and the association maps are fitted on it. Each keypose's
    target frame is therefore moved, within a window around the clicked frame, to the
    least-cost cell at its source frame of the optimal path between its two neighbours,
    with the association maps fitted on the *other* keyposes (the cost is fitted on the
    keyposes themselves, so a keypose's own fit would simply confirm it). Sweeps over all
    keyposes repeat, each with the latest positions of the others, until none moves.

    Parameters
    ----------
    source_features : array-like of shape (f_s, n_source_features)
    target_features : array-like of shape (f_t, n_target_features)
    keyposes : array-like of shape (n_keyposes, 2)
        ``(source frame, target frame)`` pairs as clicked.
    tolerance : int, default=2
        How many frames a click may be off in *either* sequence. A keypose's window is
        ``+-ceil(tolerance * (1 + f_t / f_s))`` target frames: a source frame off by
        ``tolerance`` shifts the matching target frame by ``tolerance * f_t / f_s``
        (about the frame-rate ratio). Windows stop before half-way to the neighbouring
        keyposes, so the order is kept. ``0`` returns the keyposes unchanged.
    source_blocks, target_blocks, parts, noise_variance, include_noise
        As in :func:`association_cost`.
    max_run : int or None, default=3
        Run limit of :func:`constrained_dtw`.
    span : {"full", "anchors"}, default="full"
        As in :func:`constrained_dtw`; with ``"anchors"`` the first and last keyposes
        delimit the path and stay where they are.
    max_sweeps : int, default=10
        Upper bound on the sweeps (they usually settle in two to four).

    Returns
    -------
    keyposes : ndarray of shape (n_unique_keyposes, 2)
        Sorted by source frame, duplicates removed; source frames unchanged.

    Raises
    ------
    ValueError
        Bad features or keyposes (out of range, out of order), as
        :func:`constrained_dtw` would report them.

    Notes
    -----
    The refinement trusts the association maps. They are fitted on few keyposes, and a
    map fitted on the other keyposes can be biased where they do not span the poses
    (e.g. features the keyposes leave unexplored, or a prior that is strong relative to
    the features' scale); the keyposes then move the wrong way, at most to the edge of
    their windows. Give ``tolerance=0`` for keyposes known to be exact.

    Examples
    --------
    >>> import numpy as np
    >>> source = np.linspace(0, 10, 30)[:, None]  # 30 frames ...
    >>> target = 2 * np.linspace(0, 10, 59)[:, None]  # ... and the same motion at 2x the rate
    >>> clicked = [(5, 10), (12, 27), (20, 40), (26, 52)]  # the second one 3 frames late
    >>> refine_keyposes(source, target, clicked).tolist()
    [[5, 10], [12, 24], [20, 40], [26, 52]]
    """
    Xs = check_features(source_features, "source_features")
    Xt = check_features(target_features, "target_features")
    f_s, f_t = len(Xs), len(Xt)
    K = check_anchors(check_keyposes(keyposes, f_s, f_t), (f_s, f_t))
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, np.integer)) or \
            tolerance < 0:
        raise ValueError(f"tolerance must be an integer >= 0; got {tolerance!r}")
    r = check_max_run(max_run)
    if span not in ("full", "anchors"):
        raise ValueError(f"span must be 'full' or 'anchors'; got {span!r}")
    if tolerance == 0 or len(K) < 2:
        return K
    cost_kw = dict(source_blocks=source_blocks, target_blocks=target_blocks, parts=parts,
                   noise_variance=noise_variance, include_noise=include_noise)
    lo, hi = _windows(K, int(np.ceil(tolerance * (1 + f_t / f_s))), f_t)
    movable = np.flatnonzero(hi > lo)
    if span == "anchors":
        movable = movable[(movable != 0) & (movable != len(K) - 1)]
    K = K.copy()
    for _ in range(max_sweeps):
        moved = False
        for k in movable:
            i = int(K[k, 0])
            start = K[k - 1] if k > 0 else np.array([0, 0])
            end = K[k + 1] if k < len(K) - 1 else np.array([f_s - 1, f_t - 1])
            if start[0] == i or end[0] == i:  # the keypose shares a row with a waypoint
                continue
            rows, cols = slice(start[0], end[0] + 1), slice(start[1], end[1] + 1)
            C = _loo_cost(Xs, Xt, np.delete(K, k, axis=0), rows, cols, **cost_kw)
            row = C[i - start[0]]
            a, b = lo[k] - start[1], hi[k] - start[1]
            # Cells of this row outside the window cost more than any whole path that
            # avoids them: the least-cost path between the neighbours crosses the row
            # inside the window whenever it can.
            penalised = C.copy()
            big = float(np.abs(C).sum()) + 1.0
            penalised[i - start[0], :a] += big
            penalised[i - start[0], b + 1:] += big
            try:
                path, _ = constrained_dtw(penalised, None, r)
            except ValueError:  # the window is not reachable under the run limit
                continue
            js = path[path[:, 0] == i - start[0], 1]
            js = js[(js >= a) & (js <= b)]
            if not len(js):
                continue
            j = int(start[1] + js[np.argmin(row[js])])
            if j != K[k, 1]:
                K[k, 1] = j
                moved = True
        if not moved:
            break
    return K
