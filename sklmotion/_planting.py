"""The horizontal root path that keeps the contact feet planted: one sparse least-squares
solve per sequence (:func:`planted_path`). Private module, used by
:class:`~sklmotion.placement.GroundedPlacement`, whose parameters (``plant_weight``,
``travel_weight``, ``travel_span``, ``turn_weight``) it takes.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

__all__ = ["planted_path"]


def planted_path(start, velocity, cur, prev, contacts, lever: float, fps: float, *,
                 plant_weight: float, travel_weight: float, travel_span: float,
                 turn_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares horizontal root path ``(n, 2)`` and turn corrections ``(n,)``.

    Follow ``velocity`` from ``start``; while a foot stays in contact from frame
    ``i - 1`` to ``i``, its touching vertices (``cur``: their mean at ``i``, ``prev``:
    the same vertices' mean at ``i - 1``, relative to the root point) must not move,
    allowing a small turn of the body about the up axis (two planted feet can only
    both stay put if the body may turn a little); the turns are kept small and
    smooth (weighted by ``lever``, a typical foot distance, and ``turn_weight``). The
    planted steps weigh ``plant_weight``; with ``travel_weight`` > 0 the path also
    travels, over every ``travel_span`` seconds, as far as ``velocity`` says.
    """
    n = len(velocity) + 1
    steps = np.argwhere(contacts[1:] & contacts[:-1])  # (i - 1, foot)
    if len(steps) == 0 or plant_weight == 0:
        path = start + np.concatenate([np.zeros((1, 2)), np.cumsum(velocity, axis=0)])
        return path, np.zeros(n)
    rows, cols, vals, rhs = [], [], [], []
    r = 0

    def add(coefs, value):
        nonlocal r
        for c, v in coefs:
            rows.append(r), cols.append(c), vals.append(v)
        rhs.append(value)
        r += 1

    for d in range(2):
        add([(d, 1e3)], 1e3 * start[d])
    for i in range(1, n):
        for d in range(2):
            add([(2 * i + d, 1.0), (2 * (i - 1) + d, -1.0)], velocity[i - 1, d])
    span = max(1, int(round(travel_span * fps)))
    cumulative = np.concatenate([np.zeros((1, 2)), np.cumsum(velocity, axis=0)])
    if travel_weight > 0:  # the scaled travel over longer spans
        for i in range(0, n - span):
            for d in range(2):
                add([(2 * (i + span) + d, travel_weight),
                     (2 * i + d, -travel_weight)],
                    travel_weight * (cumulative[i + span, d] - cumulative[i, d]))
    for i in range(n):
        add([(2 * n + i, turn_weight * lever)], 0.0)
        if i:
            add([(2 * n + i, lever), (2 * n + i - 1, -lever)], 0.0)
    w = float(plant_weight)
    for i0, k in steps:
        i = i0 + 1
        f, g = cur[i, k], prev[i, k]
        jf, jg = (-f[1], f[0]), (-g[1], g[0])  # up x f in the horizontal basis
        for d in range(2):
            add([(2 * i + d, w), (2 * i0 + d, -w), (2 * n + i, w * jf[d]),
                 (2 * n + i0, -w * jg[d])], -w * (f[d] - g[d]))
    M = sp.csr_matrix((vals, (rows, cols)), shape=(r, 3 * n))
    sol = spsolve((M.T @ M).tocsc(), M.T @ np.asarray(rhs))
    return sol[:2 * n].reshape(n, 2), sol[2 * n:]
