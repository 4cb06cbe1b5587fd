"""Constants of :class:`~sklmotion.placement.GroundedPlacement` fitted on the training
pairs: the orientation offset between the two subjects, the speed-dependent travel ratio
and the heading scale (private; arrays in, numbers out)."""

from __future__ import annotations

import numpy as np

from sklmotion._ground import heading_rotation, swing_twist


def group_rates(fps, groups) -> dict:
    """Frame rate of each training pair: one for all, or one per pair (``groups`` label
    the pairs ``0 .. n - 1``)."""
    labels = np.unique(groups)
    rates = np.atleast_1d(np.asarray(fps, dtype=float))
    if rates.size == 1:
        rates = np.full(int(labels.max()) + 1 if len(labels) else 1, float(rates[0]))
    if rates.ndim != 1 or (len(labels) and rates.size <= labels.max()):
        raise ValueError(f"fps must be one frame rate or one per training pair "
                         f"({int(labels.max()) + 1 if len(labels) else 0}); got {rates.size}")
    if not np.all(np.isfinite(rates) & (rates > 0)):
        raise ValueError(f"fps must be positive finite frame rates; got {rates.tolist()}")
    return {int(k): float(rates[int(k)]) for k in labels}


def half_second_steps(groups, rates: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half-second steps ``(a, b)`` between matched rows of the same training pair (rows
    of a pair are consecutive), with the source frame rate of each step."""
    a, b, rate = [], [], []
    for k, fps in rates.items():
        rows = np.flatnonzero(groups == k)
        lag = max(1, int(round(fps / 2)))
        n = max(len(rows) - lag, 0)
        a.append(rows[:n]), b.append(rows[lag:lag + n]), rate.append(np.full(n, fps))
    return np.concatenate(a).astype(int), np.concatenate(b).astype(int), np.concatenate(rate)


def jumps(points, fps: float, height: float, max_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a body jumps: the steps ``j`` (from ``points[j]`` to ``points[j + 1]``, one
    point per frame such as its centroid) over which it moves faster than ``max_speed``
    body heights per second, and every step's length in body heights (``height``)."""
    moved = np.linalg.norm(np.diff(np.asarray(points, dtype=float), axis=0), axis=1) / height
    return np.flatnonzero(moved * fps > max_speed), moved


def uncut_rows(points_s, points_t, groups, rates: dict, heights, max_speed: float):
    """Which matched rows the placement is fitted on, and the cuts found.

    A *cut* is a step between consecutive matched rows of one training pair over which
    either subject's body (``points_s``, ``points_t``: one point per row, e.g. its
    centroid) moves faster than ``max_speed`` body heights (``heights``: the two
    subjects') per second at the pair's source frame rate (``rates``): a cut in the
    capture, or a calibration frame recorded elsewhere. Each pair keeps its longest
    uncut stretch of rows.

    Returns ``(keep, cuts)``: a boolean mask over the rows, and per cut ``(pair, row
    within the pair, source distance, target distance)``, the distances in each
    subject's body heights.
    """
    groups = np.asarray(groups)
    keep = np.ones(len(groups), dtype=bool)
    cuts = []
    for k, fps in rates.items():
        rows = np.flatnonzero(groups == k)
        if len(rows) < 2:
            continue
        (fast_s, moved_s), (fast_t, moved_t) = (
            jumps(np.asarray(p)[rows], fps, h, max_speed)
            for p, h in ((points_s, heights[0]), (points_t, heights[1])))
        fast = np.union1d(fast_s, fast_t)
        if not len(fast):
            continue
        cuts += [(int(k), int(j), float(moved_s[j]), float(moved_t[j])) for j in fast]
        bounds = np.r_[0, fast + 1, len(rows)]
        longest = int(np.argmax(np.diff(bounds)))
        keep[rows] = False
        keep[rows[bounds[longest]:bounds[longest + 1]]] = True
    return keep, cuts


def shrunk_scale(a, b, prior: float, weight: float) -> float:
    """Least-squares ``s`` in ``a ~ s b`` shrunk towards ``prior``."""
    a, b = np.ravel(a), np.ravel(b)
    bb = float(b @ b)
    lam = weight * max(bb, 1e-12)
    return float((a @ b + lam * prior) / (bb + lam))


def orientation_offset(Q_s: np.ndarray, Q_t: np.ndarray, first: np.ndarray,
                       up: np.ndarray) -> np.ndarray:
    """The constant rotation turning the source's root into the target's holding the
    same pose: its tilt from every matched frame ``(Q_s[i], Q_t[i])``, its heading only
    from the first matches of the pairs, ``first`` (a target that turns less than the
    source drifts apart in heading during a motion)."""
    U, _, Wt = np.linalg.svd(np.einsum("nab,nac->bc", Q_s, Q_t))
    tilt = swing_twist((U @ np.diag([1, 1, np.linalg.det(U @ Wt)]) @ Wt)[None], up)[1][0]
    turn0 = (swing_twist(Q_t[first], up)[0]
             - swing_twist(np.matmul(Q_s[first], tilt), up)[0])
    turn0 = np.arctan2(np.sin(turn0).mean(), np.cos(turn0).mean())
    return heading_rotation(np.array([turn0]), up)[0] @ tilt


def travel_scales(source_lengths: np.ndarray, target_lengths: np.ndarray,
                  speed: np.ndarray, prior: float, weight: float) -> tuple[float, float]:
    """``(scale, slope)`` of target step length = (scale + slope * source speed) *
    source step length, by least squares shrunk towards ``(prior, 0)``: a target with
    another gait covers other ratios walking and running."""
    ls, lt = np.asarray(source_lengths), np.asarray(target_lengths)
    F = np.stack([ls, ls * speed], axis=1)
    lam = weight * max(float(ls @ ls), 1e-12)
    coef = np.linalg.solve(F.T @ F + lam * np.eye(2), F.T @ lt + lam * np.array([prior, 0]))
    return float(coef[0]), float(coef[1])


def heading_scale(source_from: np.ndarray, source_to: np.ndarray, target_from: np.ndarray,
                  target_to: np.ndarray, weight: float) -> float:
    """How much the target turns per source turn over the same steps (headings in
    radians), shrunk towards 1."""
    def turned(a, b):
        return np.abs((b - a + np.pi) % (2 * np.pi) - np.pi).sum()

    return shrunk_scale(turned(target_from, target_to), turned(source_from, source_to), 1.0,
                        weight)
