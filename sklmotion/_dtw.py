"""Constrained dynamic time warping: the DP engine behind :func:`sklmotion.densify.constrained_dtw`.

Private module; the public names are re-exported by :mod:`sklmotion.densify`.
"""

from __future__ import annotations

from itertools import chain

import numpy as np

__all__ = ["constrained_dtw"]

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
