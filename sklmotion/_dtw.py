"""Constrained dynamic time warping: the DP engine behind :func:`sklmotion.densify.constrained_dtw`.

This module checks the cost matrix, the anchors and the run limit, finds the band of
cells a feasible path can visit, and runs one of the dynamic-programming passes of
:mod:`sklmotion._dtw_passes` over it (on the transpose when that has fewer rows).

Private module; the public names are re-exported by :mod:`sklmotion.densify`.
"""

from __future__ import annotations

from itertools import chain

import numpy as np

from sklmotion._dtw_passes import (
    backtrack_plain,
    backtrack_run_limited,
    backtrack_values,
    dp_plain,
    dp_run_limited,
    dp_run_limited_values,
)

# check_max_run and check_anchors are also the input checks of refine_keyposes (_keyposes.py)
__all__ = ["constrained_dtw", "check_max_run", "check_anchors"]

# Run-limited DPs whose band windows (rows x widest band row) have up to this many cells
# keep the state values (32 bytes per cell, fewer numpy calls per row, faster); larger ones
# keep 2r+1 decision flags (bytes) per band cell, which is faster once the values no longer
# fit in cache-friendly memory (measured: 2000 x 2000 values win, 3000 x 3000 flags win).
_VALUES_MAX_CELLS = 4_000_000


def _check_cost(cost) -> np.ndarray:
    C = np.asarray(cost, dtype=np.float64)
    if C.ndim != 2:
        raise ValueError(f"cost must be a 2-D (n_source, n_target) matrix; got shape {C.shape}")
    if C.shape[0] == 0 or C.shape[1] == 0:
        raise ValueError(f"cost is empty (shape {C.shape}): both sequences need at least one "
                         "frame")
    if not np.isfinite(C).all():
        bad = np.argwhere(~np.isfinite(C))
        i, j = (int(v) for v in bad[0])
        raise ValueError(f"cost must be finite; {len(bad)} entries are NaN or infinite, the "
                         f"first at (source frame {i}, target frame {j}) = {C[i, j]}")
    return np.ascontiguousarray(C)


def check_max_run(max_run) -> int | None:
    if max_run is None:
        return None
    if isinstance(max_run, bool) or not isinstance(max_run, (int, np.integer)) or max_run < 1:
        raise ValueError(f"max_run must be None or an integer >= 1; got {max_run!r}")
    return int(max_run)


def _unique_rows(A: np.ndarray) -> np.ndarray:
    """The distinct rows of an (n, 2) integer array in lexicographic order, as
    ``np.unique(A, axis=0)`` but without its structured-dtype overhead (a few times faster
    on the handful of anchors of a call)."""
    A = A[np.lexsort((A[:, 1], A[:, 0]))]
    keep = np.ones(len(A), dtype=bool)
    keep[1:] = (A[1:] != A[:-1]).any(axis=1)
    return A[keep]


def check_anchors(anchors, shape: tuple[int, int]) -> np.ndarray:
    """Validate anchors: integer (i, j) pairs in range, pairwise in order; sorted, unique."""
    if anchors is None:
        return np.empty((0, 2), dtype=np.int64)
    A = np.asarray(anchors)
    if A.size == 0:
        return np.empty((0, 2), dtype=np.int64)
    if A.ndim != 2 or A.shape[1] != 2:
        raise ValueError("anchors must be an (n_anchors, 2) array of (source frame, target "
                         f"frame) pairs; got shape {A.shape}")
    if not np.issubdtype(A.dtype, np.integer):
        if not np.issubdtype(A.dtype, np.number) or not np.all(np.isfinite(A)) or \
                not np.array_equal(A, np.round(A)):
            raise ValueError(f"anchors must be integer frame indices; got {A.tolist()}")
    A = A.astype(np.int64)
    f_s, f_t = shape
    out = (A[:, 0] < 0) | (A[:, 0] >= f_s) | (A[:, 1] < 0) | (A[:, 1] >= f_t)
    if out.any():
        raise ValueError(f"anchors {[tuple(a) for a in A[out].tolist()]} are out of range for "
                         f"a cost matrix of {f_s} source x {f_t} target frames")
    A = _unique_rows(A)  # sorted by source frame, then target frame
    backwards = np.flatnonzero(np.diff(A[:, 1]) < 0)
    if backwards.size:
        k = backwards[0]
        raise ValueError(f"anchors {tuple(A[k].tolist())} and {tuple(A[k + 1].tolist())} are "
                         "out of order: a monotone path cannot pass through both (the source "
                         "frame increases while the target frame decreases)")
    return A


def _describe(node, k: int, n: int, span: str) -> str:
    node = tuple(int(v) for v in node)
    if span == "full" and k == 0:
        return f"the start {node}"
    if span == "full" and k == n - 1:
        return f"the end {node}"
    return f"anchor {node}"


def _check_reachable(nodes: np.ndarray, r: int | None, span: str) -> None:
    """Raise if two consecutive waypoints cannot be joined under the run limit.

    With at most ``r`` steps per horizontal run, a path advancing ``di`` source frames
    advances at most ``(r + 1) * di + r`` target frames (all diagonal steps, each flanked by
    a full horizontal run), and symmetrically.
    """
    if r is None:
        return
    d = np.diff(nodes, axis=0)
    bad = np.flatnonzero((d[:, 1] > (r + 1) * d[:, 0] + r) | (d[:, 0] > (r + 1) * d[:, 1] + r))
    if bad.size:
        k = bad[0]
        n = len(nodes)
        raise ValueError(
            f"{_describe(nodes[k], k, n, span)} and {_describe(nodes[k + 1], k + 1, n, span)} "
            f"cannot be connected with at most max_run={r} consecutive horizontal or vertical "
            f"steps: they are {d[k, 0]} source frames and {d[k, 1]} target frames apart")


def _ceil_div(a: np.ndarray, b: int) -> np.ndarray:
    return -((-a) // b)


def _band(nodes: np.ndarray, r: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Per row of the span, the interval [lo, hi] of columns a feasible path can visit.

    Between consecutive waypoints the path stays in their bounding box and, with a run
    limit, between the slopes 1/(r+1) and r+1 seen from both waypoints. A row shared by two
    segments (a waypoint's row) gets the union of their intervals.
    """
    i_first, i_last = nodes[0, 0], nodes[-1, 0]
    n_rows = i_last - i_first + 1
    lo = np.full(n_rows, np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full(n_rows, -1, dtype=np.int64)
    if len(nodes) == 1:
        lo[0] = hi[0] = nodes[0, 1]
    for (i0, j0), (i1, j1) in zip(nodes[:-1], nodes[1:], strict=True):
        rows = np.arange(i0, i1 + 1)
        if r is None:
            seg_lo = np.full(rows.shape, j0)
            seg_hi = np.full(rows.shape, j1)
        else:
            u, w = rows - i0, i1 - rows
            R = r + 1
            seg_lo = np.maximum.reduce([j0 + _ceil_div(u - r, R), j1 - R * w - r,
                                        np.full(rows.shape, j0)])
            seg_hi = np.minimum.reduce([j0 + R * u + r, j1 - _ceil_div(w - r, R),
                                        np.full(rows.shape, j1)])
        s = slice(i0 - i_first, i1 - i_first + 1)
        lo[s] = np.minimum(lo[s], seg_lo)
        hi[s] = np.maximum(hi[s], seg_hi)
    return lo, hi


def _blocked_diagonals(nodes: np.ndarray) -> dict[int, list[int]]:
    """Cells whose diagonal entry would bypass an interior waypoint, by row.

    Inside the band every cell is either before a waypoint (i <= ia, j <= ja) or after it
    (i >= ia, j >= ja). The only steps from before to after that miss the waypoint are the
    diagonals (ia-1, ja) -> (ia, ja+1) and (ia, ja-1) -> (ia+1, ja); forbidding them forces
    every path through the waypoint.
    """
    blocked: dict[int, list[int]] = {}
    for ia, ja in nodes[1:-1].tolist():
        blocked.setdefault(ia, []).append(ja + 1)
        blocked.setdefault(ia + 1, []).append(ja)
    return blocked


def constrained_dtw(cost, anchors=None, max_run: int | None = 3,
                    span: str = "full") -> tuple[np.ndarray, float]:
    """Least-cost monotone, continuous path through a cost matrix, with anchors and run limit.

    The path visits cells ``(i, j)`` (source frame ``i``, target frame ``j``) with steps
    ``(1, 0)`` (vertical), ``(0, 1)`` (horizontal) and ``(1, 1)`` (diagonal). It passes
    through every anchor cell and never takes more than ``max_run`` consecutive steps in the
    same non-diagonal direction: a horizontal run of ``k`` steps covers ``k + 1`` cells of one
    row. A horizontal run directly followed by a vertical one (an L-shaped corner, as in plain
    DTW) is allowed: each run is limited on its own. Between two cells ``(di, dj)`` apart a
    path therefore exists iff ``dj <= (max_run + 1) * di + max_run`` and
    ``di <= (max_run + 1) * dj + max_run``.

    Parameters
    ----------
    cost : array-like of shape (n_source, n_target)
        Finite cost of associating each source frame with each target frame.
    anchors : array-like of shape (n_anchors, 2), optional
        ``(source frame, target frame)`` cells the path must visit (keyposes), in any row
        order; duplicates are ignored.
    max_run : int >= 1 or None, default=3
        Maximum number of consecutive horizontal (or vertical) steps. ``None``: no limit.
        ``max_run=None`` without anchors is plain DTW.
    span : {"full", "anchors"}, default="full"
        ``"full"``: the path runs from ``(0, 0)`` to ``(n_source - 1, n_target - 1)``.
        ``"anchors"``: from the first to the last anchor (for sequences not trimmed alike);
        requires at least one anchor.

    Returns
    -------
    path : ndarray of shape (n_steps, 2)
        The visited cells ``(i, j)`` in order.
    total_cost : float
        Sum of ``cost[i, j]`` over the path cells. For ``max_run=None`` and no anchors it
        equals ``tslearn.metrics.dtw_path_from_metric(cost, metric="precomputed")[1]`` (a
        plain sum, no square root) up to floating-point rounding.

    Raises
    ------
    ValueError
        Empty or non-finite cost; anchors out of range, out of order (the source frame
        increases while the target frame decreases) or too far apart for ``max_run`` (the
        message names the two anchors, the start or the end involved).

    Notes
    -----
    Dynamic programming, one vectorised numpy pass per row (no Python loop per cell; on the
    transposed matrix when the span has more source than target frames), only over the
    band of cells a feasible path can visit (bounding boxes of consecutive anchors, narrowed
    by the slopes ``1 / (max_run + 1)`` and ``max_run + 1`` with a run limit).
    Time ``O(B * max_run)`` with a run limit and ``O(B)`` without, for ``B <= n_source *
    n_target`` band cells, in ``O(min(n_source, n_target))`` numpy calls (12 per row with
    ``max_run=3``, 7 without a limit); the backtrack is ``O(n_source + n_target)``.
    Memory: with a run limit, up to 4 million cells of band windows (rows x widest band
    row) the three state values and the windowed costs (32 bytes per window cell), beyond
    that ``2 * max_run + 1`` bytes of decision flags per band cell; without a limit 2 bytes
    of flags per band cell; plus ``O(max_run * n_target)`` floats of row buffers.

    With a run limit the DP has three state kinds per cell: entered diagonally, or at the
    end of a horizontal / vertical run of 1..``max_run`` steps (a run is entered only from a
    diagonal or the other direction), so the horizontal runs of a row are explicit shifted
    sums and need no in-row recurrence. Without a limit the in-row recurrence
    ``M_j = min(c_j + m_j, c_j + M_{j-1})`` (``m_j`` the best of the diagonal and upper
    predecessors) is evaluated as ``S_j + cummin(m_k - S_{k-1})`` with ``S`` the row's prefix
    sums, which perturbs the accumulated costs by rounding only (exact on integer costs).

    Examples
    --------
    >>> import numpy as np
    >>> cost = np.array([[0., 1., 1.], [1., 0., 1.], [1., 1., 0.]])
    >>> path, total = constrained_dtw(cost)
    >>> path.tolist(), total
    ([[0, 0], [1, 1], [2, 2]], 0.0)
    >>> path, total = constrained_dtw(cost, anchors=[(0, 2)], max_run=None)
    >>> path.tolist(), total
    ([[0, 0], [0, 1], [0, 2], [1, 2], [2, 2]], 3.0)
    """
    C = _check_cost(cost)
    r = check_max_run(max_run)
    if span not in ("full", "anchors"):
        raise ValueError(f"span must be 'full' or 'anchors'; got {span!r}")
    f_s, f_t = C.shape
    A = check_anchors(anchors, C.shape)
    if span == "full":
        nodes = _unique_rows(np.vstack([[[0, 0]], A, [[f_s - 1, f_t - 1]]]))
    else:
        if len(A) == 0:
            raise ValueError("span='anchors' needs at least one anchor")
        nodes = A
    _check_reachable(nodes, r, span)
    n = len(nodes)
    messages = [""] + [
        f"no path can pass through {_describe(nodes[k - 1], k - 1, n, span)} and "
        f"{_describe(nodes[k], k, n, span)} with at most max_run={r} consecutive horizontal "
        "or vertical steps (a run would have to continue through the anchor)"
        for k in range(1, n)]
    # The DP makes one pass per row: run it on the transpose when that has fewer rows
    # (the problem is symmetric in the two sequences).
    if nodes[-1, 0] - nodes[0, 0] > nodes[-1, 1] - nodes[0, 1]:
        path = _solve(np.ascontiguousarray(C.T), nodes[:, ::-1].copy(), r, messages)[:, ::-1]
    else:
        path = _solve(C, nodes, r, messages)
    path = np.ascontiguousarray(path)
    return path, float(C[path[:, 0], path[:, 1]].sum())


def _solve(C: np.ndarray, nodes: np.ndarray, r: int | None, messages: list) -> np.ndarray:
    """The DP and backtrack for validated waypoints ``nodes`` (start, anchors..., end)."""
    start, end = nodes[0], nodes[-1]
    i_first = int(start[0])
    lo, hi = _band(nodes, r)
    if np.any(lo > hi):  # pragma: no cover - excluded by _check_reachable
        raise ValueError("the anchors leave no feasible path")
    blocked = _blocked_diagonals(nodes)
    checks: dict[int, list] = {}
    for k in range(1, len(nodes)):
        checks.setdefault(int(nodes[k, 0]), []).append((int(nodes[k, 1]), messages[k]))
    if r is None:
        flags, offsets = dp_plain(C, lo, hi, i_first, int(start[1]), blocked, checks)
        path = backtrack_plain(flags, offsets, lo, i_first, start, end)
    elif len(lo) * int((hi - lo).max() + 1) <= _VALUES_MAX_CELLS:
        store = dp_run_limited_values(C, r, lo, hi, i_first, int(start[1]), blocked, checks)
        path = backtrack_values(store, lo, hi, i_first, C, r, start, end)
    else:
        flags, offsets = dp_run_limited(C, r, lo, hi, i_first, int(start[1]), blocked,
                                         checks)
        path = backtrack_run_limited(flags, offsets, lo, i_first, r, start, end)
    return np.fromiter(chain.from_iterable(path), dtype=np.int64,
                       count=2 * len(path)).reshape(-1, 2)
