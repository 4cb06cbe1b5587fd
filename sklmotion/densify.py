"""Dense temporal correspondence between paired motions (METHOD.md step 3, paper sec. 5.1).

For one training pair (a source and a target motion with a few user keyposes) the
densification has two stages:

1. :func:`association_cost` -- per body part, a Bayesian linear map ``y = M x + e`` fitted on
   the keypose pairs predicts, for every source frame, a Gaussian over target poses; the cost
   of associating source frame ``i`` with target frame ``j`` is the negative log of the
   (unnormalised) probability of ``y_j`` under it, summed over the parts.
2. :func:`constrained_dtw` -- the least-cost monotone, continuous path through that cost
   matrix that passes through every keypose and never takes more than ``max_run``
   consecutive horizontal or vertical steps.

:class:`DTWDensifier` runs both on every training pair and pools the result into the
dense paired training set (one row per source frame) consumed by the regressors,
``cross_validate`` and ``learning_curve`` (``groups`` = the pair id).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

__all__ = [
    "constrained_dtw",
    "bayesian_linear_map",
    "predictive_distribution",
    "association_cost",
    "path_to_mapping",
    "DenseCorrespondence",
    "DTWDensifier",
]

# ---------------------------------------------------------------------------------------
# Constrained dynamic time warping
# ---------------------------------------------------------------------------------------

_DIAG, _HORIZ, _VERT = 0, 1, 2
# Run-limited DPs whose band windows (rows x widest band row) have up to this many cells
# keep the state values (32 bytes per cell, fewer numpy calls per row, faster); larger ones
# keep 2r+1 decision flags (bytes) per band cell, which is faster once the values no longer
# fit in cache-friendly memory (measured: 2000 x 2000 values win, 3000 x 3000 flags win).
_VALUES_MAX_CELLS = 4_000_000
# Rows of that DP are computed on windows trimmed to multiples of this many columns.
_WIDTH_QUANTUM = 64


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


def _check_max_run(max_run) -> int | None:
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


def _check_anchors(anchors, shape: tuple[int, int]) -> np.ndarray:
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


def _dp_plain(C, lo, hi, i_first, start_col, blocked, checks):
    """Monotone DTW on the band; returns per-cell flags (came-from-left, diagonal-vs-up).

    The in-row recurrence ``M_j = min(c_j + m_j, c_j + M_{j-1})`` with ``m = min(diag, up)``
    is ``M_j = S_j + cummin_k<=j(m_k - S_{k-1})`` with ``S`` the row's prefix sums (``S_{-1}
    = 0``): seven numpy calls per row, two of them scans.
    """
    n_rows = len(lo)
    widths = hi - lo + 1
    offsets = np.concatenate([[0], np.cumsum(widths)])
    flags = np.empty((2, offsets[-1]), dtype=bool)
    left_flags, diag_flags = flags
    n_cols = C.shape[1]
    prev = np.full(n_cols + 2, np.inf)  # padded: column j is index j + 1
    cur = np.full(n_cols + 2, np.inf)
    max_w = int(widths.max())
    m_buf, t_buf = np.empty(max_w), np.empty(max_w)
    S_buf = np.zeros(max_w + 1)  # S_buf[x + 1] = S_x, S_buf[0] = 0
    lo_l, hi_l, off_l = lo.tolist(), hi.tolist(), offsets.tolist()
    minimum, add, subtract, inf = np.minimum, np.add, np.subtract, np.inf
    cumsum, cummin = np.add.accumulate, np.minimum.accumulate
    less_equal, greater = np.less_equal, np.greater
    bufs = (prev, cur)
    views: dict = {}  # per (parity, a, b): the row's buffer views (rows often repeat)
    for r_idx in range(n_rows):
        i = i_first + r_idx
        a, b, o0 = lo_l[r_idx], hi_l[r_idx], off_l[r_idx]
        n = b - a + 1
        key = (r_idx & 1, a, b)
        cached = views.get(key)
        if cached is None:
            old, new = bufs[key[0]], bufs[1 - key[0]]
            cached = views[key] = (old[a:b + 1], old[a + 1:b + 2], new[a + 1:b + 2],
                                   m_buf[:n], t_buf[:n], S_buf[1:n + 1], S_buf[:n])
        diag, up, row, m, t, S, S_before = cached
        c = C[i, a:b + 1]
        if r_idx == 0:
            m[:] = inf
            m[start_col - a] = 0.0
            diag_flags[o0:o0 + n] = False
        else:
            if i in blocked:
                diag = diag.copy()
                for col in blocked[i]:
                    if a <= col <= b:
                        diag[col - a] = inf
            less_equal(diag, up, out=diag_flags[o0:o0 + n])
            minimum(diag, up, out=m)
        cumsum(c, out=S)
        subtract(m, S_before, out=t)
        cummin(t, out=row)
        greater(t, row, out=left_flags[o0:o0 + n])
        add(row, S, out=row)
        bufs[1 - key[0]][a] = inf
        if i in checks:
            _check_waypoint(checks[i], row, a)
    return flags, offsets


def _dp_run_limited(C, r, lo, hi, i_first, start_col, blocked, checks):
    """Run-limited DTW on the band with three state kinds per cell.

    ``D``: entered by a diagonal step (or the start); ``H``/``V``: the last maximal run of
    the path is horizontal/vertical and ends here (1..r steps). A run is entered from a cell
    whose state is ``D`` or of the other direction, so an ``H`` run never follows an ``H``
    run. Per cell 2r+1 boolean flags record the decisions for the backtrack (layout in
    :func:`_flag_rows`).
    """
    n_rows = len(lo)
    widths = hi - lo + 1
    offsets = np.concatenate([[0], np.cumsum(widths)])
    f_dv, f_all = _flag_rows(r)[1:3]
    flags = np.empty((2 * r + 1, offsets[-1]), dtype=bool)
    n_cols = C.shape[1]
    # Double-buffered previous-row states, padded (column j is index j + 1, index 0 is
    # column -1 and stays inf): rows [All, DH, V_1..V_r] with All = min(D, H, V) and
    # DH = min(D, H), the states a diagonal step and a vertical run may leave from.
    bufs = [np.full((r + 2, n_cols + 2), np.inf), np.full((r + 2, n_cols + 2), np.inf)]
    max_w = int(widths.max())
    G = np.full((r, max_w), np.inf)  # G[k-1, j]: horizontal run of k steps ending at j
    CM = np.empty((r, max_w))  # running minima over run lengths
    ED = np.empty((2, max_w))  # rows [E, D], E = min(D, V): the states an H run leaves from
    for r_idx in range(n_rows):
        i = i_first + r_idx
        a, b = int(lo[r_idx]), int(hi[r_idx])
        n = b - a + 1
        o0 = offsets[r_idx]
        sl = slice(o0, o0 + n)
        c = C[i, a:b + 1]
        old, new = bufs[(r_idx + 1) % 2], bufs[r_idx % 2]
        E, D = ED[0, :n], ED[1, :n]
        cols = slice(a + 1, b + 2)
        if r_idx == 0:
            D[:] = np.inf
            D[start_col - a] = c[start_col - a]
            new[2:, cols] = np.inf
            Vend = new[2, cols]
            flags[:f_dv, sl] = False
        else:
            np.add(c, old[0, a:b + 1], out=D)
            for col in blocked.get(i, ()):
                if a <= col <= b:
                    D[col - a] = np.inf
            # V_1(i, j) = c + DH(i-1, j); V_k(i, j) = c + V_{k-1}(i-1, j)
            V = new[2:, cols]
            np.add(c, old[1:r + 1, cols], out=V)
            cm = _running_min(V, CM[:, :n])
            np.less(V[1:], cm[:-1], out=flags[:f_dv, sl])
            Vend = cm[-1]
        np.minimum(D, Vend, out=E)
        np.less(Vend, D, out=flags[f_dv, sl])
        # H runs: G_1(j) = c_j + E(j-1); G_k(j) = c_j + G_{k-1}(j-1); inf for j < k
        g = G[:, :n]
        g[:, :min(r, n)] = np.inf
        np.add(c[1:], E[:-1], out=g[0, 1:])
        for k in range(2, min(r, n - 1) + 1):
            np.add(c[k:], g[k - 2, k - 1:n - 1], out=g[k - 1, k:])
        if n <= r:
            g[n - 1:, :] = np.inf
        cm = _running_min(g, CM[:, :n])
        np.less(g[1:], cm[:-1], out=flags[f_dv + 1:f_all, sl])
        Hend = cm[-1]
        # [All, DH] = min(H, [E, D]); flags [H < E, H < D]
        np.less(Hend, ED[:, :n], out=flags[f_all:, sl])
        np.minimum(Hend, ED[:, :n], out=new[:2, cols])
        new[:, a] = np.inf
        if i in checks:
            _check_waypoint(checks[i], new[0, cols], a)
    return flags, offsets


def _band_windows(C, lo, hi, i_first):
    """Each band row in a window of fixed width W = max band width, starting at its ``lo``.

    Returns ``(Cwin, W)`` with ``Cwin[r, x] = C[i_first + r, lo[r] + x]`` inside the band and
    ``inf`` beyond it: every row of the DP then has the same shape, so all its numpy views
    but the row's own can be built once.
    """
    widths = hi - lo + 1
    W = int(widths.max())
    Cwin = np.full((len(lo), W), np.inf)
    for r_idx, (a, b) in enumerate(zip(lo.tolist(), hi.tolist(), strict=True)):
        Cwin[r_idx, :b - a + 1] = C[i_first + r_idx, a:b + 1]
    return Cwin, W


def _dp_run_limited_values(C, r, lo, hi, i_first, start_col, blocked, checks):
    """The run-limited DP of :func:`_dp_run_limited`, storing the state values instead.

    Keeps ``D``, ``V`` and ``H`` (the best cost ending in each state kind) for every cell of
    the band windows (:func:`_band_windows`), 24 bytes per cell instead of ``2r+1`` flag
    bytes, but each row needs fewer numpy calls (the values are written in place by the
    calls that compute them) and few new views: a row is computed on its window trimmed to
    a multiple of ``_WIDTH_QUANTUM`` columns, whose views are cached. The backtrack
    re-derives the decisions from the values (:func:`_backtrack_values`).
    """
    n_rows = len(lo)
    Cwin, W = _band_windows(C, lo, hi, i_first)
    store = np.empty((3, n_rows, W))  # D, V, H per window cell
    lo_l = lo.tolist()
    shifts = [0] + np.diff(lo).tolist()
    Q = _WIDTH_QUANTUM
    trimmed = np.minimum(-(-(hi - lo + 1) // Q) * Q, W).tolist()
    inf = np.inf
    # double-buffered previous-row states [All, DH, V_1..V_r] in window coordinates, padded
    # by one inf cell on the left (column lo - 1) and max-shift inf cells on the right
    P = W + 1 + max(shifts)
    bufs = [np.full((r + 2, P), inf), np.full((r + 2, P), inf)]
    written = [0, 0]  # window width last written into each buffer
    # G[k-1, x + 1]: horizontal run of k steps ending at x, E_pad[x + 1] = E(x); column 0 is
    # the inf cell left of the window, so every run step adds the whole row of costs
    G = np.full((r, W + 1), inf)
    E_pad = np.full(W + 1, inf)
    views: dict = {}
    second = min(1, r - 1)

    def make_views(parity, s, w):
        old, new = bufs[1 - parity], bufs[parity]
        V_rows = list(new[2:, 1:w + 1])
        g_rows = list(G[:, 1:w + 1])
        # G_1(x) = c_x + E(x-1); G_k(x) = c_x + G_{k-1}(x-1)
        g_steps = [(E_pad[:w], g_rows[0])] + [(G[k - 1, :w], g_rows[k]) for k in range(1, r)]
        return (old[0, s:s + w], old[1:r + 1, s + 1:s + 1 + w], new[0, 1:w + 1],
                new[1, 1:w + 1], new[2:, 1:w + 1], V_rows[0], V_rows[second], V_rows[2:],
                E_pad[1:w + 1], g_steps, g_rows[0], g_rows[second], g_rows[2:])

    minimum, add = np.minimum, np.add
    for r_idx in range(n_rows):
        i = i_first + r_idx
        w = trimmed[r_idx]
        parity = r_idx & 1
        key = (parity, shifts[r_idx], w)
        cached = views.get(key)
        if cached is None:
            cached = views[key] = make_views(*key)
        (diag, up, new_all, new_dh, V, V_first, V_second, V_more, E, g_steps, g_first,
         g_second, g_more) = cached
        if written[parity] > w:  # stale values of an older, wider row
            bufs[parity][:, w + 1:written[parity] + 1] = inf
        written[parity] = w
        c = Cwin[r_idx, :w]
        D, V_end, H_end = store[0, r_idx, :w], store[1, r_idx, :w], store[2, r_idx, :w]
        if r_idx == 0:
            D[:] = inf
            D[start_col - lo_l[0]] = c[start_col - lo_l[0]]
            V_end[:] = inf
        else:
            add(c, diag, out=D)
            if i in blocked:
                for col in blocked[i]:
                    x = col - lo_l[r_idx]
                    if 0 <= x < w:
                        D[x] = inf
            add(c, up, out=V)
            minimum(V_first, V_second, out=V_end)
            for V_k in V_more:
                minimum(V_end, V_k, out=V_end)
        minimum(D, V_end, out=E)
        for src, dst in g_steps:
            add(c, src, out=dst)
        minimum(g_first, g_second, out=H_end)
        for g_k in g_more:
            minimum(H_end, g_k, out=H_end)
        minimum(H_end, E, out=new_all)
        minimum(H_end, D, out=new_dh)
        if i in checks:
            _check_waypoint(checks[i], new_all, lo_l[r_idx])
    return store


def _backtrack_values(store, lo, hi, i_first, C, r, start, end):
    """Backtrack of :func:`_dp_run_limited_values`: at each cell pick the state kind and run
    length whose recomputed cost is least (ties: any optimal predecessor is valid).

    Written inline (no helper calls per cell, values read through memoryviews, cheaper
    than ``ndarray.item``): it runs once per path cell in Python.
    """
    lo_l, hi_l = lo.tolist(), hi.tolist()
    W = store.shape[2]
    NW = store.shape[1] * W  # offset of V from D, and of H from V
    flat = memoryview(store.reshape(-1))
    cost = memoryview(C.reshape(-1))
    n_cols = C.shape[1]
    inf = np.inf
    i, j = int(end[0]), int(end[1])
    si, sj = int(start[0]), int(start[1])
    idx = (i - i_first) * W + j - lo_l[i - i_first]
    d, v, h = flat[idx], flat[idx + NW], flat[idx + 2 * NW]
    path = []
    while True:
        if h < d and h < v:  # a horizontal run of k steps ends here
            best, best_k, run = inf, 1, 0.0
            row = i - i_first
            base, low = row * W - lo_l[row], lo_l[row]
            ci = i * n_cols
            for k in range(1, r + 1):
                run += cost[ci + j - k + 1]
                if j - k < low:
                    break
                e, ev = flat[base + j - k], flat[base + NW + j - k]
                if ev < e:
                    e = ev
                if run + e < best:
                    best, best_k = run + e, k
            path.extend([(i, j - t) for t in range(best_k)])
            j -= best_k
            idx = base + j
            d, v, h = flat[idx], flat[idx + NW], inf
        elif v < d:  # a vertical run of k steps ends here
            best, best_k, run = inf, 1, 0.0
            for k in range(1, r + 1):
                run += cost[(i - k + 1) * n_cols + j]
                row = i - k - i_first
                if row < 0 or j > hi_l[row]:
                    break
                q = row * W + j - lo_l[row]
                e, eh = flat[q], flat[q + 2 * NW]
                if eh < e:
                    e = eh
                if run + e < best:
                    best, best_k = run + e, k
            path.extend([(i - t, j) for t in range(best_k)])
            i -= best_k
            row = i - i_first
            idx = row * W + j - lo_l[row]
            d, v, h = flat[idx], inf, flat[idx + 2 * NW]
        else:  # entered diagonally (or the start)
            path.append((i, j))
            if i == si and j == sj:
                break
            i, j = i - 1, j - 1
            row = i - i_first
            idx = row * W + j - lo_l[row]
            d, v, h = flat[idx], flat[idx + NW], flat[idx + 2 * NW]
    return path[::-1]


def _running_min(X: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out[k] = min(X[0..k])``: one ufunc call per row (``minimum.accumulate`` along a
    short first axis loops per column and is much slower)."""
    out[0] = X[0]
    for k in range(1, len(X)):
        np.minimum(out[k - 1], X[k], out=out[k])
    return out


def _flag_rows(r: int) -> tuple[int, int, int, int]:
    """Rows of the run-limited DP flags: ``[0, r-1)`` vertical run-length improvements
    (``V_k < min(V_1..V_{k-1})`` for k = 2..r), ``r-1`` V < D, ``[r, 2r-1)`` the same for
    horizontal runs, ``2r-1`` H < min(D, V), ``2r`` H < D. Returns the rows (V runs, V < D,
    H < min(D, V), H < D); the H runs start at ``r``.
    """
    return 0, r - 1, 2 * r - 1, 2 * r


def _check_waypoint(items, row_values, a):
    for col, message in items:
        if not np.isfinite(row_values[col - a]):
            raise ValueError(message)


def _backtrack_plain(flags, offsets, lo, i_first, start, end):
    i, j = int(end[0]), int(end[1])
    si, sj = int(start[0]), int(start[1])
    left, diag = memoryview(flags[0]), memoryview(flags[1])  # Python bools, cheap to read
    row_base = (offsets[:-1] - lo).tolist()  # flag index of (i, j): row_base[i - i_first] + j
    path = [(i, j)]
    while i != si or j != sj:
        idx = row_base[i - i_first] + j
        if left[idx]:
            j -= 1
        elif diag[idx]:
            i -= 1
            j -= 1
        else:
            i -= 1
        path.append((i, j))
    return path[::-1]


def _backtrack_run_limited(flags, offsets, lo, i_first, r, start, end):
    _, f_dv, f_all, f_dh = _flag_rows(r)
    n_flags = flags.shape[1]
    flat = memoryview(flags.reshape(-1))  # flag row k of cell index idx: k * n_flags + idx
    row_base = (offsets[:-1] - lo).tolist()
    dv, all_, dh = f_dv * n_flags, f_all * n_flags, f_dh * n_flags

    def index(i, j):
        return row_base[i - i_first] + j

    def run_length(base, idx):
        for k in range(r, 1, -1):
            if flat[(base + k - 2) * n_flags + idx]:
                return k
        return 1

    def best_kind(idx):
        if flat[all_ + idx]:
            return _HORIZ
        return _VERT if flat[dv + idx] else _DIAG

    i, j = int(end[0]), int(end[1])
    si, sj = int(start[0]), int(start[1])
    kind = best_kind(index(i, j))
    path = []
    while True:
        idx = index(i, j)
        if kind == _DIAG:
            path.append((i, j))
            if i == si and j == sj:
                break
            i, j = i - 1, j - 1
            kind = best_kind(index(i, j))
        elif kind == _HORIZ:
            k = run_length(r, idx)
            path.extend((i, j - t) for t in range(k))
            j -= k
            kind = _VERT if flat[dv + index(i, j)] else _DIAG
        else:
            k = run_length(0, idx)
            path.extend((i - t, j) for t in range(k))
            i -= k
            kind = _HORIZ if flat[dh + index(i, j)] else _DIAG
    return path[::-1]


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
    r = _check_max_run(max_run)
    if span not in ("full", "anchors"):
        raise ValueError(f"span must be 'full' or 'anchors'; got {span!r}")
    f_s, f_t = C.shape
    A = _check_anchors(anchors, C.shape)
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
        flags, offsets = _dp_plain(C, lo, hi, i_first, int(start[1]), blocked, checks)
        path = _backtrack_plain(flags, offsets, lo, i_first, start, end)
    elif len(lo) * int((hi - lo).max() + 1) <= _VALUES_MAX_CELLS:
        store = _dp_run_limited_values(C, r, lo, hi, i_first, int(start[1]), blocked, checks)
        path = _backtrack_values(store, lo, hi, i_first, C, r, start, end)
    else:
        flags, offsets = _dp_run_limited(C, r, lo, hi, i_first, int(start[1]), blocked,
                                         checks)
        path = _backtrack_run_limited(flags, offsets, lo, i_first, r, start, end)
    return np.fromiter(chain.from_iterable(path), dtype=np.int64,
                       count=2 * len(path)).reshape(-1, 2)


# ---------------------------------------------------------------------------------------
# Association cost: per-part Bayesian linear map fitted on the keyposes
# ---------------------------------------------------------------------------------------


def _check_features(X, name: str) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (n_frames, n_features) array; got shape "
                         f"{X.shape}")
    if X.shape[0] == 0 or X.shape[1] == 0:
        raise ValueError(f"{name} is empty (shape {X.shape})")
    if not np.isfinite(X).all():
        i = int(np.argwhere(~np.isfinite(X))[0, 0])
        raise ValueError(f"{name} has NaN or infinite values (first in frame {i})")
    return X


def _check_keyposes(keyposes, f_s: int, f_t: int, where: str = "") -> np.ndarray:
    K = np.asarray(keyposes)
    if K.ndim != 2 or K.shape[1] != 2 or K.shape[0] == 0:
        raise ValueError(f"keyposes{where} must be a non-empty (n_keyposes, 2) array of "
                         f"(source frame, target frame) pairs; got shape {K.shape}")
    if not np.issubdtype(K.dtype, np.integer):
        if not np.issubdtype(K.dtype, np.number) or not np.array_equal(K, np.round(K)):
            raise ValueError(f"keyposes{where} must be integer frame indices; got {K.tolist()}")
    K = K.astype(np.int64)
    bad = (K[:, 0] < 0) | (K[:, 0] >= f_s) | (K[:, 1] < 0) | (K[:, 1] >= f_t)
    if bad.any():
        raise ValueError(f"keyposes{where} {[tuple(k) for k in K[bad].tolist()]} are out of "
                         f"range for {f_s} source and {f_t} target frames")
    return K


def bayesian_linear_map(source_keys, target_keys, noise_variance: float = 0.01
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Posterior of the linear map ``y = M x + e`` fitted on keypose pairs.

    ``e ~ N(0, s2 I)`` with ``s2 = noise_variance`` and a zero-mean unit Gaussian prior on
    the rows of ``M``. With ``X`` the ``(m_s, L)`` stacked source keyposes,
    ``A = X X^T / s2 + I`` and the posterior mean of ``M`` is ``Y X^T A^{-1} / s2``: the
    ridge-regression solution with ``alpha = s2``.

    Parameters
    ----------
    source_keys : array-like of shape (n_keyposes, m_s)
    target_keys : array-like of shape (n_keyposes, m_t)
    noise_variance : float, default=0.01

    Returns
    -------
    coef : ndarray of shape (m_s, m_t)
        ``mu(x) = x @ coef`` is the predictive mean at a source pose (row) ``x``;
        ``coef = A^{-1} X Y^T / s2``.
    A_inv : ndarray of shape (m_s, m_s)
        Posterior covariance of each row of ``M``; ``x^T A_inv x`` is the predictive
        variance of ``M x`` per output.

    Examples
    --------
    >>> import numpy as np
    >>> coef, A_inv = bayesian_linear_map(np.eye(2), 2 * np.eye(2), noise_variance=1.0)
    >>> coef
    array([[1., 0.],
           [0., 1.]])
    """
    Xk = np.asarray(source_keys, dtype=np.float64)
    Yk = np.asarray(target_keys, dtype=np.float64)
    if Xk.ndim != 2 or Yk.ndim != 2 or len(Xk) != len(Yk) or len(Xk) == 0:
        raise ValueError("source_keys and target_keys must be 2-D with one row per keypose "
                         f"(the same number of rows); got shapes {Xk.shape} and {Yk.shape}")
    s2 = float(noise_variance)
    if not s2 > 0:
        raise ValueError(f"noise_variance must be > 0; got {noise_variance!r}")
    A = Xk.T @ Xk / s2 + np.eye(Xk.shape[1])
    factor = cho_factor(A, lower=True)
    A_inv = cho_solve(factor, np.eye(Xk.shape[1]))
    coef = cho_solve(factor, Xk.T @ Yk) / s2
    return coef, A_inv


def predictive_distribution(source_features, source_keys, target_keys,
                            noise_variance: float = 0.01, include_noise: bool = True
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Predictive mean and (isotropic) variance of the target pose at every source frame.

    ``mu_i = Y X^T A^{-1} x_i / s2`` and ``var_i = x_i^T A^{-1} x_i`` (+ ``s2`` if
    ``include_noise``), see :func:`bayesian_linear_map`. The paper omits ``s2``; adding it
    (the default) keeps ``var_i >= s2``, so the cost stays finite and not absurdly peaked for
    frames whose ``x_i^T A^{-1} x_i`` is tiny (poses near the origin, i.e. near the mean pose
    of centred PCA coefficients, or along well-determined directions).

    Returns
    -------
    mean : ndarray of shape (n_frames, m_t)
    variance : ndarray of shape (n_frames,)

    Examples
    --------
    >>> import numpy as np
    >>> mean, var = predictive_distribution(np.array([[1.0], [0.0]]), [[1.0]], [[3.0]],
    ...                                     noise_variance=1.0)
    >>> mean.ravel(), var
    (array([1.5, 0. ]), array([1.5, 1. ]))
    """
    Xs = np.asarray(source_features, dtype=np.float64)
    coef, A_inv = bayesian_linear_map(source_keys, target_keys, noise_variance)
    if Xs.ndim != 2 or Xs.shape[1] != coef.shape[0]:
        raise ValueError(f"source_features must have {coef.shape[0]} columns like the "
                         f"keyposes; got shape {Xs.shape}")
    mean = Xs @ coef
    variance = np.einsum("ij,jk,ik->i", Xs, A_inv, Xs)
    if include_noise:
        variance = variance + float(noise_variance)
    return mean, variance


def _resolve_blocks(blocks, n_features: int, name: str) -> dict:
    if blocks is None:
        return {"body": np.arange(n_features)}
    if not isinstance(blocks, Mapping) or not blocks:
        raise ValueError(f"{name} must be a non-empty mapping of block name -> slice (or "
                         f"column indices); got {blocks!r}")
    out = {}
    for part, cols in blocks.items():
        idx = np.arange(n_features)[cols] if isinstance(cols, slice) else np.asarray(cols)
        if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer) or \
                idx.min() < -n_features or idx.max() >= n_features:
            raise ValueError(f"{name}[{part!r}] = {cols!r} does not select columns of a "
                             f"{n_features}-column feature array")
        out[part] = idx
    return out


def _select_parts(src: dict, tgt: dict, parts) -> list:
    if parts is None:
        parts = [p for p in src if p != "rigid"]
        if not parts:
            raise ValueError("the blocks hold only 'rigid'; pass parts=['rigid'] to use it")
    else:
        parts = [parts] if isinstance(parts, str) else list(parts)
        if not parts:
            raise ValueError("parts must name at least one block")
    for p in parts:
        missing = [n for n, b in (("source_blocks", src), ("target_blocks", tgt)) if p not in b]
        if missing:
            raise ValueError(f"part {p!r} is not a block of {' and '.join(missing)} "
                             f"(source blocks: {list(src)}, target blocks: {list(tgt)})")
    return parts


def association_cost(source_features, target_features, keyposes, source_blocks=None,
                     target_blocks=None, parts=None, noise_variance: float = 0.01,
                     include_noise: bool = True) -> np.ndarray:
    """Cost of associating every source frame with every target frame (paper eq. 5-7).

    Per part ``k``, a Bayesian linear map fitted on the keypose pairs predicts
    ``N(mu_i^k, var_i^k I)`` at source frame ``i`` (:func:`predictive_distribution`); the cost
    is ``C_ij = sum_k |y_j^k - mu_i^k|^2 / (2 var_i^k)``, the negative log of the paper's
    unnormalised probability ``P_ij = prod_k P_ij^k``.

    Parameters
    ----------
    source_features : array-like of shape (f_s, n_source_features)
        One row per source frame, e.g. the output of ``BodyPartPCA.transform``.
    target_features : array-like of shape (f_t, n_target_features)
    keyposes : array-like of shape (n_keyposes, 2)
        ``(source frame, target frame)`` pairs the maps are fitted on.
    source_blocks, target_blocks : mapping of str to slice or column indices, optional
        The named column blocks of each subject (an encoder's ``blocks_``). Both or neither;
        ``None`` treats all columns as one whole-body block named ``"body"``.
    parts : str or list of str, optional
        Blocks to use, matched by name between the subjects. Default: every source block
        except ``"rigid"`` (the 6 rigid displacement numbers carry the global motion, not the
        pose); include ``"rigid"`` explicitly to use it.
    noise_variance : float, default=0.01
        ``s2``, the noise variance of the linear map.
    include_noise : bool, default=True
        Add ``s2`` to the predictive variance (standard Bayesian regression). The paper uses
        ``x^T A^{-1} x`` alone; ``False`` reproduces it.

    Returns
    -------
    cost : ndarray of shape (f_s, f_t)

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 1, 5)[:, None]
    >>> cost = association_cost(t, 2 * t, keyposes=[(1, 1), (4, 4)])
    >>> cost.shape, [int(j) for j in cost.argmin(axis=1)]
    ((5, 5), [0, 1, 2, 3, 4])
    """
    Xs = _check_features(source_features, "source_features")
    Xt = _check_features(target_features, "target_features")
    K = _check_keyposes(keyposes, len(Xs), len(Xt))
    if (source_blocks is None) != (target_blocks is None):
        raise ValueError("pass both source_blocks and target_blocks, or neither")
    src = _resolve_blocks(source_blocks, Xs.shape[1], "source_blocks")
    tgt = _resolve_blocks(target_blocks, Xt.shape[1], "target_blocks")
    cost = np.zeros((len(Xs), len(Xt)))
    for part in _select_parts(src, tgt, parts):
        x, y = Xs[:, src[part]], Xt[:, tgt[part]]
        mean, var = predictive_distribution(x, x[K[:, 0]], y[K[:, 1]], noise_variance,
                                            include_noise)
        if not np.all(var > 0):
            i = int(np.flatnonzero(~(var > 0))[0])
            raise ValueError(f"part {part!r}: the predictive variance of source frame {i} is "
                             f"{var[i]:g}; use include_noise=True to keep it positive")
        d2 = (mean ** 2).sum(1)[:, None] + (y ** 2).sum(1)[None, :] - 2.0 * mean @ y.T
        np.maximum(d2, 0.0, out=d2)
        cost += d2 / (2.0 * var[:, None])
    return cost


# ---------------------------------------------------------------------------------------
# The densifier: pooled dense training pairs
# ---------------------------------------------------------------------------------------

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

    For every pair: the association cost of :func:`association_cost` (per-part Bayesian
    linear maps fitted on the pair's keyposes), then :func:`constrained_dtw` through the
    keyposes with at most ``max_run`` consecutive horizontal or vertical steps, then one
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
        to their own target frame); see :func:`path_to_mapping`. On the synthetic
        benchmark (25 vs 50 fps) ``"middle"`` was slightly closer to the ground truth than
        ``"least_cost"`` (mean error 1.5 vs 1.7 target frames).
    store_costs : bool, default=True
        Keep each pair's cost matrix in ``cost_matrices_`` (for plotting).

    Attributes
    ----------
    dense_ : DenseCorrespondence
        The pooled dense pairs (``X``, ``Y``, ``groups``, frames, keypose flags, paths).
    paths_ : list of ndarray of shape (n_steps, 2)
        Warping path per pair (same objects as ``dense_.paths``).
    keyposes_ : list of ndarray of shape (n_keyposes, 2)
        The validated keyposes per pair.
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
                 store_costs: bool = True):
        self.max_run = max_run
        self.noise_variance = noise_variance
        self.include_noise = include_noise
        self.parts = parts
        self.source_blocks = source_blocks
        self.target_blocks = target_blocks
        self.span = span
        self.representative = representative
        self.store_costs = store_costs

    def _check_params(self) -> None:
        _check_max_run(self.max_run)
        if not (isinstance(self.noise_variance, (int, float, np.floating))
                and self.noise_variance > 0):
            raise ValueError(f"noise_variance must be a float > 0; got {self.noise_variance!r}")
        if self.span not in ("full", "anchors"):
            raise ValueError(f"span must be 'full' or 'anchors'; got {self.span!r}")
        if self.representative not in _REPRESENTATIVES:
            raise ValueError(f"representative must be one of {_REPRESENTATIVES}; got "
                             f"{self.representative!r}")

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
        for k, item in enumerate(pairs):
            if len(item) != 3:
                raise ValueError(f"pair {k} must be (source_features, target_features, "
                                 f"keyposes); got {len(item)} items")
            Xs = _check_features(item[0], f"pair {k}: source features")
            Xt = _check_features(item[1], f"pair {k}: target features")
            if widths is None:
                widths = (Xs.shape[1], Xt.shape[1])
            elif (Xs.shape[1], Xt.shape[1]) != widths:
                raise ValueError(f"pair {k} has {Xs.shape[1]} source / {Xt.shape[1]} target "
                                 f"feature columns; pair 0 has {widths[0]} / {widths[1]}")
            K = _check_keyposes(item[2], len(Xs), len(Xt), where=f" of pair {k}")
            cost = association_cost(Xs, Xt, K, self.source_blocks, self.target_blocks,
                                    self.parts, self.noise_variance, self.include_noise)
            try:
                path, total = constrained_dtw(cost, K, self.max_run, self.span)
            except ValueError as exc:
                raise ValueError(f"pair {k}: {exc}") from exc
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
        if self.store_costs:
            self.cost_matrices_ = costs
        self.n_pairs_ = len(pairs)
        return self

    def fit_densify(self, pairs: Sequence) -> DenseCorrespondence:
        """``fit(pairs)`` and return the :class:`DenseCorrespondence`."""
        return self.fit(pairs).dense_

    def mapping(self, pair: int) -> tuple[np.ndarray, np.ndarray]:
        """``(source frames, target frames)`` of one fitted pair (phi)."""
        check_is_fitted(self, "dense_")
        return self.dense_.mapping(pair)
