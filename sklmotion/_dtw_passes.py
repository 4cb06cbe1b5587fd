"""The dynamic-programming passes of :func:`sklmotion.densify.constrained_dtw` and their backtracks.

Each pass runs row by row, one vectorised numpy pass per row, over the band of cells a
feasible path can visit (``lo``/``hi`` per row, found by :mod:`sklmotion._dtw`), and
raises the waypoint's message as soon as a waypoint row leaves it unreachable:

* :func:`dp_plain` / :func:`backtrack_plain`: no run limit, two decision flags per cell;
* :func:`dp_run_limited` / :func:`backtrack_run_limited`: at most ``r`` consecutive
  horizontal or vertical steps, ``2r+1`` decision flags per cell (large bands);
* :func:`dp_run_limited_values` / :func:`backtrack_values`: the same DP keeping the state
  values instead, faster while they fit in memory (:mod:`sklmotion._dtw` picks).

Private module, used by :mod:`sklmotion._dtw`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dp_plain", "backtrack_plain", "dp_run_limited", "backtrack_run_limited",
           "dp_run_limited_values", "backtrack_values"]

_DIAG, _HORIZ, _VERT = 0, 1, 2
# Rows of the run-limited values DP are computed on windows trimmed to multiples of this
# many columns.
_WIDTH_QUANTUM = 64


def dp_plain(C, lo, hi, i_first, start_col, blocked, checks):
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


def dp_run_limited(C, r, lo, hi, i_first, start_col, blocked, checks):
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


def dp_run_limited_values(C, r, lo, hi, i_first, start_col, blocked, checks):
    """The run-limited DP of :func:`dp_run_limited`, storing the state values instead.

    Keeps ``D``, ``V`` and ``H`` (the best cost ending in each state kind) for every cell of
    the band windows (:func:`_band_windows`), 24 bytes per cell instead of ``2r+1`` flag
    bytes, but each row needs fewer numpy calls (the values are written in place by the
    calls that compute them) and few new views: a row is computed on its window trimmed to
    a multiple of ``_WIDTH_QUANTUM`` columns, whose views are cached. The backtrack
    re-derives the decisions from the values (:func:`backtrack_values`).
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


def backtrack_values(store, lo, hi, i_first, C, r, start, end):
    """Backtrack of :func:`dp_run_limited_values`: at each cell pick the state kind and run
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


def backtrack_plain(flags, offsets, lo, i_first, start, end):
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


def backtrack_run_limited(flags, offsets, lo, i_first, r, start, end):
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
