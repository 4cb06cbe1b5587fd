"""Tests of the temporal correspondence densification (sklmotion.densify)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.base import clone
from sklearn.linear_model import Ridge
from sklearn.model_selection import GroupKFold

from sklmotion.densify import (
    DTWDensifier,
    association_cost,
    bayesian_linear_map,
    constrained_dtw,
    path_to_mapping,
    predictive_distribution,
    refine_keyposes,
)

STEPS = {(1, 1), (1, 0), (0, 1)}


# ----------------------------------------------------------------------------- helpers


def admissible(path, max_run, anchors=()) -> bool:
    """Whether a list of cells is a monotone continuous path obeying the run limit."""
    cells = [tuple(c) for c in np.asarray(path).tolist()]
    if any(tuple(a) not in set(cells) for a in anchors):
        return False
    run, last = 0, None
    for (a, b), (c, d) in zip(cells[:-1], cells[1:], strict=True):
        step = (c - a, d - b)
        if step not in STEPS:
            return False
        if step == (1, 1):
            run, last = 0, None
            continue
        run = run + 1 if step == last else 1
        last = step
        if max_run is not None and run > max_run:
            return False
    return True


def brute_force(cost, start, end, max_run, anchors):
    """Least cost over all admissible paths from start to end, by exhaustive enumeration."""
    best = [np.inf]

    def extend(path, total):
        i, j = path[-1]
        if (i, j) == end:
            if total < best[0] and admissible(path, max_run, anchors):
                best[0] = total
            return
        for di, dj in STEPS:
            ni, nj = i + di, j + dj
            if ni <= end[0] and nj <= end[1]:
                path.append((ni, nj))
                extend(path, total + cost[ni, nj])
                path.pop()

    extend([start], cost[start])
    return best[0]


def random_path(rng, max_run, n_steps):
    """A random admissible path from (0, 0) with n_steps steps."""
    path, last, run = [(0, 0)], None, 0
    for _ in range(n_steps):
        choices = [s for s in STEPS if s == (1, 1) or max_run is None or s != last
                   or run < max_run]
        step = choices[rng.integers(len(choices))]
        run = run + 1 if step == last and step != (1, 1) else 1
        last = step
        i, j = path[-1]
        path.append((i + step[0], j + step[1]))
    return np.array(path)


# --------------------------------------------------------------------- constrained DTW


@pytest.fixture(params=["values", "flags"])
def dp_storage(request, monkeypatch):
    """Run a test with both DP storage modes (state values for small bands, flags beyond)."""
    import sklmotion._dtw as densify  # the DP engine behind sklmotion.densify
    import sklmotion._dtw_passes as passes  # its DP passes

    monkeypatch.setattr(densify, "_VALUES_MAX_CELLS", 10**12 if request.param == "values" else 0)
    monkeypatch.setattr(passes, "_WIDTH_QUANTUM", 2)  # exercise the trimmed row windows
    return request.param


@pytest.mark.parametrize("seed", range(8))
def test_constrained_dtw_is_optimal_against_enumeration(seed, dp_storage):
    rng = np.random.default_rng(seed)
    n_checked = 0
    for _ in range(25):
        f_s, f_t = (int(v) for v in rng.integers(1, 8, size=2))
        cost = rng.random((f_s, f_t))
        max_run = [None, 1, 2, 3][rng.integers(4)]
        anchors = [(int(rng.integers(f_s)), int(rng.integers(f_t)))
                   for _ in range(rng.integers(0, 3))]
        span = "anchors" if anchors and rng.random() < 0.3 else "full"
        if span == "full":
            start, end = (0, 0), (f_s - 1, f_t - 1)
        else:
            start, end = min(anchors), max(anchors)
        feasible = start[0] <= end[0] and start[1] <= end[1]
        best = brute_force(cost, start, end, max_run, anchors) if feasible else np.inf
        if not np.isfinite(best):
            with pytest.raises(ValueError, match="anchor|start|end"):
                constrained_dtw(cost, anchors or None, max_run=max_run, span=span)
            continue
        path, total = constrained_dtw(cost, anchors or None, max_run=max_run, span=span)
        assert tuple(path[0]) == start and tuple(path[-1]) == end
        assert admissible(path, max_run, anchors)
        assert total == pytest.approx(cost[path[:, 0], path[:, 1]].sum())
        assert total == pytest.approx(best, rel=1e-12)
        n_checked += 1
    assert n_checked >= 10  # the enumeration really compared paths


def test_exhaustive_on_full_7x7_with_anchor_and_run_limit(dp_storage):
    rng = np.random.default_rng(42)
    cost = rng.random((7, 7))
    for max_run in (None, 1, 3):
        for anchors in ([], [(2, 4)], [(1, 1), (5, 3)]):
            best = brute_force(cost, (0, 0), (6, 6), max_run, anchors)
            _, total = constrained_dtw(cost, anchors or None, max_run=max_run)
            assert total == pytest.approx(best, rel=1e-12)


@pytest.mark.parametrize("quantum", [1, 3, 64])
def test_value_and_flag_storage_agree_on_larger_problems(quantum, monkeypatch):
    import sklmotion._dtw as densify  # the DP engine behind sklmotion.densify
    import sklmotion._dtw_passes as passes  # its DP passes

    rng = np.random.default_rng(quantum)
    for _ in range(12):
        max_run = int(rng.integers(1, 5))
        truth = random_path(rng, max_run, int(rng.integers(50, 250)))
        f_s, f_t = truth[-1] + 1
        cost = rng.gamma(1.0, size=(f_s, f_t))
        anchors = truth[rng.choice(len(truth), size=int(rng.integers(0, 6)), replace=False)]
        monkeypatch.setattr(passes, "_WIDTH_QUANTUM", quantum)
        path_v, total_v = constrained_dtw(cost, anchors, max_run)
        monkeypatch.setattr(densify, "_VALUES_MAX_CELLS", 0)
        path_f, total_f = constrained_dtw(cost, anchors, max_run)
        monkeypatch.setattr(densify, "_VALUES_MAX_CELLS", 10**12)
        for path in (path_v, path_f):
            assert admissible(path, max_run, anchors.tolist())
            assert tuple(path[-1]) == (f_s - 1, f_t - 1)
        assert total_v == pytest.approx(total_f, rel=1e-12)


def reference_plain_dtw_path(cost):
    """Per-cell plain DTW with the tie rules of ``constrained_dtw``: from the left only when
    strictly cheaper than entering from the previous row, else diagonally when not worse
    than from above."""
    f_s, f_t = cost.shape
    M = np.full((f_s, f_t), np.inf)
    step = {}
    for i in range(f_s):
        for j in range(f_t):
            if i == j == 0:
                M[0, 0] = cost[0, 0]
                continue
            diag = M[i - 1, j - 1] if i and j else np.inf
            up = M[i - 1, j] if i else np.inf
            left = M[i, j - 1] if j else np.inf
            if left < min(diag, up):
                step[i, j], M[i, j] = (0, 1), cost[i, j] + left
            elif diag <= up:
                step[i, j], M[i, j] = (1, 1), cost[i, j] + diag
            else:
                step[i, j], M[i, j] = (1, 0), cost[i, j] + up
    path = [(f_s - 1, f_t - 1)]
    while path[-1] != (0, 0):
        (i, j), (di, dj) = path[-1], step[path[-1]]
        path.append((i - di, j - dj))
    return path[::-1], M[-1, -1]


def test_plain_dtw_breaks_ties_like_a_per_cell_dp():
    # integer costs: the prefix-sum row recurrence is exact, so even among the many tied
    # optimal paths the returned one must be the per-cell DP's
    rng = np.random.default_rng(7)
    for _ in range(60):
        f_s, f_t = (int(v) for v in rng.integers(1, 14, size=2))
        cost = rng.integers(0, 3, size=(f_s, f_t)).astype(float)
        if f_s > f_t:  # the DP runs over the transposed matrix then (fewer rows)
            expected_path, expected_cost = reference_plain_dtw_path(cost.T)
            expected_path = [(i, j) for j, i in expected_path]
        else:
            expected_path, expected_cost = reference_plain_dtw_path(cost)
        path, total = constrained_dtw(cost, max_run=None)
        assert [tuple(p) for p in path.tolist()] == expected_path
        assert total == expected_cost


def test_unique_rows_matches_numpy_unique():
    from sklmotion._dtw import _unique_rows

    rng = np.random.default_rng(3)
    for _ in range(200):
        A = rng.integers(-3, 5, size=(int(rng.integers(1, 12)), 2))
        np.testing.assert_array_equal(_unique_rows(A), np.unique(A, axis=0))


def test_run_limit_changes_the_answer():
    # a cheap corridor along row 0 then column 6 needs runs of 6 steps
    cost = np.ones((7, 7))
    cost[0, :] = 0.0
    cost[:, 6] = 0.0
    path, total = constrained_dtw(cost, max_run=None)
    assert total == 0.0
    path3, total3 = constrained_dtw(cost, max_run=3)
    assert total3 > 0.0 and admissible(path3, 3)


def test_horizontal_run_directly_followed_by_vertical_run_is_allowed():
    # through the corner anchor (0, 3) the only path is H H H V V V: two full runs, L-shaped
    path, _ = constrained_dtw(np.zeros((4, 4)), anchors=[(0, 3)], max_run=3)
    assert path.tolist() == [[0, 0], [0, 1], [0, 2], [0, 3], [1, 3], [2, 3], [3, 3]]


def _import_tslearn_metrics():
    """tslearn.metrics, interpreted if this process has not imported it yet.

    The numba compilation of tslearn's DTW kernels takes ~15 s on the CI machine; with
    ``numba.config.DISABLE_JIT`` set while tslearn decorates its kernels they run as plain
    Python (the same code), which is fast enough for these small matrices. The flag is
    restored right after the import, so later numba users are unaffected.
    """
    import sys

    if "tslearn.metrics" not in sys.modules:
        numba = pytest.importorskip("numba")
        previous = numba.config.DISABLE_JIT
        numba.config.DISABLE_JIT = True
        try:
            return pytest.importorskip("tslearn.metrics")
        finally:
            numba.config.DISABLE_JIT = previous
    return pytest.importorskip("tslearn.metrics")


def test_plain_dtw_matches_tslearn():
    tslearn_metrics = _import_tslearn_metrics()
    rng = np.random.default_rng(0)
    for shape in [(1, 1), (1, 5), (6, 1), (7, 7), (30, 45), (120, 80)]:
        cost = rng.random(shape) * 10
        ref_path, ref_cost = tslearn_metrics.dtw_path_from_metric(cost, metric="precomputed")
        path, total = constrained_dtw(cost, max_run=None)
        # tslearn returns the plain sum of the path cells (no square root)
        assert float(ref_cost) == pytest.approx(sum(cost[i, j] for i, j in ref_path))
        assert total == pytest.approx(float(ref_cost), rel=1e-12)


def test_span_anchors_limits_the_path():
    cost = np.random.default_rng(1).random((20, 30))
    path, total = constrained_dtw(cost, anchors=[(12, 20), (3, 5)], span="anchors")
    assert tuple(path[0]) == (3, 5) and tuple(path[-1]) == (12, 20)
    path1, total1 = constrained_dtw(cost, anchors=[(4, 7)], span="anchors")
    assert path1.tolist() == [[4, 7]] and total1 == cost[4, 7]


@st.composite
def feasible_problems(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    max_run = draw(st.sampled_from([None, 1, 2, 3, 5]))
    n_steps = draw(st.integers(0, 60))
    rng = np.random.default_rng(seed)
    truth = random_path(rng, max_run, n_steps)
    f_s, f_t = truth[-1] + 1
    n_anchors = draw(st.integers(0, 6))
    anchors = truth[rng.choice(len(truth), size=min(n_anchors, len(truth)), replace=False)]
    cost = rng.gamma(1.0, size=(f_s, f_t))
    return cost, anchors, max_run


@settings(max_examples=60, deadline=None)
@given(feasible_problems())
def test_returned_path_satisfies_the_constraints(problem):
    import sklmotion._dtw as densify  # the DP engine behind sklmotion.densify

    cost, anchors, max_run = problem
    path, total = constrained_dtw(cost, anchors=anchors, max_run=max_run)
    if max_run is not None:  # the flag-storing DP (used for large bands) agrees
        saved = densify._VALUES_MAX_CELLS
        densify._VALUES_MAX_CELLS = 0
        try:
            path_f, total_f = constrained_dtw(cost, anchors=anchors, max_run=max_run)
        finally:
            densify._VALUES_MAX_CELLS = saved
        assert admissible(path_f, max_run, anchors.tolist())
        assert total_f == pytest.approx(total, rel=1e-12)
    assert tuple(path[0]) == (0, 0)
    assert tuple(path[-1]) == (cost.shape[0] - 1, cost.shape[1] - 1)
    assert admissible(path, max_run, anchors.tolist())
    assert total == pytest.approx(cost[path[:, 0], path[:, 1]].sum())
    # a constrained optimum can never beat the unconstrained one
    _, free = constrained_dtw(cost, max_run=None)
    assert total >= free - 1e-9


@pytest.mark.parametrize("cost, match", [
    (np.empty((0, 4)), "empty"),
    (np.empty((3, 0)), "empty"),
    (np.ones(5), "2-D"),
    (np.array([[0.0, np.nan], [1.0, 0.0]]), r"finite.*\(source frame 0, target frame 1\)"),
    (np.array([[0.0, 1.0], [np.inf, 0.0]]), "finite"),
])
def test_bad_cost_raises(cost, match):
    with pytest.raises(ValueError, match=match):
        constrained_dtw(cost)


def test_bad_anchors_raise_naming_the_anchors():
    cost = np.zeros((10, 10))
    with pytest.raises(ValueError, match=r"\(2, 7\) and \(5, 3\) are out of order"):
        constrained_dtw(cost, anchors=[(5, 3), (2, 7)])
    with pytest.raises(ValueError, match=r"\[\(3, 12\)\] are out of range"):
        constrained_dtw(cost, anchors=[(1, 1), (3, 12)])
    with pytest.raises(ValueError, match=r"\(-1, 2\)"):
        constrained_dtw(cost, anchors=[(-1, 2)])
    with pytest.raises(ValueError, match="integer"):
        constrained_dtw(cost, anchors=[(1.5, 2)])
    with pytest.raises(ValueError, match=r"shape"):
        constrained_dtw(cost, anchors=[1, 2, 3])
    # 1 source frame apart but 9 target frames: needs a run of more than 3 steps
    with pytest.raises(ValueError, match=r"anchor \(1, 0\) and anchor \(2, 9\) cannot be "
                                         r"connected with at most max_run=3"):
        constrained_dtw(np.zeros((12, 12)), anchors=[(1, 0), (2, 9)])
    with pytest.raises(ValueError, match=r"the start \(0, 0\) and anchor \(0, 5\)"):
        constrained_dtw(cost, anchors=[(0, 5)], max_run=3)
    with pytest.raises(ValueError, match=r"anchor \(9, 2\) and the end \(9, 9\)"):
        constrained_dtw(cost, anchors=[(9, 2)], max_run=3)
    # no limit: the same anchors are fine
    path, _ = constrained_dtw(cost, anchors=[(0, 5), (9, 6)], max_run=None)
    assert admissible(path, None, [(0, 5), (9, 6)])


def test_runs_cannot_continue_through_an_anchor():
    # each segment alone needs a full run of 1 horizontal step at both of its ends
    # ((0,0) -> (1,3) is exactly H D H with max_run=1), so the two runs meeting at the
    # anchor (1, 3) would make 2 consecutive horizontal steps
    with pytest.raises(ValueError, match=r"no path can pass through anchor \(1, 3\) and the "
                                         r"end \(2, 6\)"):
        constrained_dtw(np.zeros((3, 7)), anchors=[(1, 3)], max_run=1)
    path, _ = constrained_dtw(np.zeros((3, 7)), anchors=[(1, 3)], max_run=2)
    assert admissible(path, 2, [(1, 3)])
    # the same with the sequences swapped (the DP then runs on the transpose): the message
    # still names the anchors in the caller's (source, target) order
    with pytest.raises(ValueError, match=r"no path can pass through anchor \(3, 1\) and the "
                                         r"end \(6, 2\)"):
        constrained_dtw(np.zeros((7, 3)), anchors=[(3, 1)], max_run=1)


def test_bad_parameters_raise():
    cost = np.zeros((4, 4))
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="max_run"):
            constrained_dtw(cost, max_run=bad)
    with pytest.raises(ValueError, match="span"):
        constrained_dtw(cost, span="middle")
    with pytest.raises(ValueError, match="at least one anchor"):
        constrained_dtw(cost, span="anchors")


# -------------------------------------------------------------------- association cost


def test_bayesian_map_mean_is_ridge_and_variance_is_woodbury():
    rng = np.random.default_rng(3)
    Xk, Yk = rng.normal(size=(5, 8)), rng.normal(size=(5, 4))
    x = rng.normal(size=(20, 8))
    s2 = 0.01
    mean, var = predictive_distribution(x, Xk, Yk, noise_variance=s2, include_noise=False)
    ridge = Ridge(alpha=s2, fit_intercept=False).fit(Xk, Yk)
    np.testing.assert_allclose(mean, ridge.predict(x), rtol=1e-9, atol=1e-12)
    # A^{-1} = I - X^T (s2 I + X X^T)^{-1} X (Woodbury, keypose-space form)
    G = np.linalg.solve(s2 * np.eye(5) + Xk @ Xk.T, Xk @ x.T)
    expected = (x * x).sum(1) - ((Xk @ x.T) * G).sum(0)
    np.testing.assert_allclose(var, expected, rtol=1e-8)
    _, var_noise = predictive_distribution(x, Xk, Yk, noise_variance=s2)
    np.testing.assert_allclose(var_noise, expected + s2, rtol=1e-8)
    coef, A_inv = bayesian_linear_map(Xk, Yk, noise_variance=s2)
    np.testing.assert_allclose(A_inv, np.linalg.inv(Xk.T @ Xk / s2 + np.eye(8)), rtol=1e-9)
    np.testing.assert_allclose(coef.T, Yk.T @ Xk @ A_inv / s2, rtol=1e-9)  # paper eq. 3


def test_bayesian_map_bad_inputs():
    with pytest.raises(ValueError, match="noise_variance"):
        bayesian_linear_map(np.eye(2), np.eye(2), noise_variance=0.0)
    with pytest.raises(ValueError, match="same number of rows"):
        bayesian_linear_map(np.eye(3), np.eye(2))


def _two_part_features(rng, f, m):
    return rng.normal(size=(f, 6 + 2 * m))


def test_association_cost_equals_a_direct_per_cell_computation():
    rng = np.random.default_rng(5)
    Xs, Xt = rng.normal(size=(9, 6 + 3 + 4)), rng.normal(size=(11, 6 + 2 + 5))
    sb = {"rigid": slice(0, 6), "torso": slice(6, 9), "arm": slice(9, 13)}
    tb = {"rigid": slice(0, 6), "torso": slice(6, 8), "arm": slice(8, 13)}
    K = np.array([[0, 0], [3, 4], [6, 7], [8, 10]])
    s2 = 0.05
    cost = association_cost(Xs, Xt, K, sb, tb, noise_variance=s2)
    expected = np.zeros((9, 11))
    for part in ("torso", "arm"):
        x, y = Xs[:, sb[part]], Xt[:, tb[part]]
        X, Y = x[K[:, 0]].T, y[K[:, 1]].T  # paper layout: one keypose per column
        A_inv = np.linalg.inv(X @ X.T / s2 + np.eye(len(X)))
        for i in range(9):
            mu = Y @ X.T @ A_inv @ x[i] / s2
            var = x[i] @ A_inv @ x[i] + s2
            for j in range(11):
                expected[i, j] += np.sum((y[j] - mu) ** 2) / (2 * var)
    np.testing.assert_allclose(cost, expected, rtol=1e-9, atol=1e-10)
    # "rigid" is excluded by default: changing it does not change the cost
    Xs2 = Xs.copy()
    Xs2[:, :6] = rng.normal(size=(9, 6))
    np.testing.assert_allclose(association_cost(Xs2, Xt, K, sb, tb, noise_variance=s2), cost)
    with_rigid = association_cost(Xs2, Xt, K, sb, tb, parts=["rigid", "torso", "arm"],
                                  noise_variance=s2)
    assert not np.allclose(with_rigid, cost)
    one = association_cost(Xs, Xt, K, sb, tb, parts="torso", noise_variance=s2)
    assert np.all(one <= cost + 1e-12)


def test_association_cost_whole_body_block_and_errors():
    rng = np.random.default_rng(6)
    Xs, Xt = rng.normal(size=(7, 5)), rng.normal(size=(8, 3))
    K = [(0, 0), (6, 7)]
    whole = association_cost(Xs, Xt, K)
    same = association_cost(Xs, Xt, K, {"body": slice(0, 5)}, {"body": slice(0, 3)})
    np.testing.assert_allclose(whole, same)
    paper = association_cost(Xs, Xt, K, include_noise=False)
    assert np.all(paper >= whole)  # a smaller variance can only raise the cost
    with pytest.raises(ValueError, match="both source_blocks and target_blocks"):
        association_cost(Xs, Xt, K, source_blocks={"body": slice(0, 5)})
    with pytest.raises(ValueError, match=r"part 'arm' is not a block of target_blocks"):
        association_cost(Xs, Xt, K, {"arm": slice(0, 5)}, {"leg": slice(0, 3)})
    with pytest.raises(ValueError, match="only 'rigid'"):
        association_cost(Xs, Xt, K, {"rigid": slice(0, 5)}, {"rigid": slice(0, 3)})
    with pytest.raises(ValueError, match=r"\[\(9, 0\)\] are out of range"):
        association_cost(Xs, Xt, [(9, 0)])
    with pytest.raises(ValueError, match="target_features is empty"):
        association_cost(Xs, np.empty((0, 3)), K)
    with pytest.raises(ValueError, match="source_features has NaN.*frame 2"):
        association_cost(np.where(np.arange(7)[:, None] == 2, np.nan, Xs), Xt, K)
    with pytest.raises(ValueError, match=r"source_blocks\[.body.\] spans columns 5:9"):
        association_cost(Xs, Xt, K, {"body": slice(5, 9)}, {"body": slice(0, 3)})
    with pytest.raises(ValueError, match="predictive variance of source frame 3"):
        Z = Xs.copy()
        Z[3] = 0.0
        association_cost(Z, Xt, K, include_noise=False)


def test_association_cost_recovers_a_linear_map():
    # target poses are an exact linear image of the source poses: the cheapest target frame
    # for every source frame is the matching one
    # (a negligible noise variance makes the posterior mean map exact)
    rng = np.random.default_rng(7)
    t = np.linspace(0, 3, 40)
    Xs = np.c_[np.sin(t), np.cos(t), np.sin(2 * t)]
    M = rng.normal(size=(3, 4))
    cost = association_cost(Xs, Xs @ M, [(0, 0), (10, 10), (20, 20), (30, 30), (39, 39)],
                            noise_variance=1e-8)
    assert np.array_equal(cost.argmin(axis=1), np.arange(40))


# --------------------------------------------------------------------------- densifier


def test_path_to_mapping_representatives():
    path = np.array([[0, 0], [0, 1], [0, 2], [1, 3], [2, 3], [2, 4]])
    cost = np.zeros((3, 5))
    cost[0, 2] = -1.0
    cost[2, 3] = 5.0
    rows, first = path_to_mapping(path, representative="first")
    assert rows.tolist() == [0, 1, 2] and first.tolist() == [0, 3, 3]
    assert path_to_mapping(path, representative="middle")[1].tolist() == [1, 3, 3]
    assert path_to_mapping(path, cost, representative="least_cost")[1].tolist() == [2, 3, 4]
    # keyposes win
    assert path_to_mapping(path, cost, keyposes=[(0, 0), (2, 3)])[1].tolist() == [0, 3, 3]
    with pytest.raises(ValueError, match="needs the cost"):
        path_to_mapping(path, representative="least_cost")
    with pytest.raises(ValueError, match="representative"):
        path_to_mapping(path, representative="last")


def _toy_pair(rng, f_s, f_t, warp_power):
    """The same 1-D motion curve sampled at two rates with a time warp; target = linear map."""
    u_s = np.linspace(0, 1, f_s)
    u_t = np.linspace(0, 1, f_t) ** warp_power
    curve = lambda u: np.c_[np.sin(5 * u), np.cos(3 * u), np.sin(9 * u + 1)]  # noqa: E731
    M = rng.normal(size=(3, 5))
    Xs, Xt = curve(u_s), curve(u_t) @ M
    truth = np.abs(u_t[None, :] - u_s[:, None]).argmin(axis=1)
    keys = np.linspace(0, f_s - 1, 4).round().astype(int)
    return Xs, Xt, np.c_[keys, truth[keys]], truth


def test_densifier_on_time_warped_toy_pairs():
    rng = np.random.default_rng(8)
    pairs, truths = [], []
    for f_s, f_t, p in [(40, 80, 1.6), (30, 45, 0.6), (50, 100, 1.0), (80, 40, 1.2)]:
        Xs, Xt, K, truth = _toy_pair(rng, f_s, f_t, p)
        pairs.append((Xs, Xt, K))
        truths.append(truth)
    densifier = DTWDensifier().fit(pairs)
    dense = densifier.dense_
    # 25 vs 50 fps both ways (pairs 0, 2 and 3), a 2:3 rate ratio (pair 1)
    assert len(dense) == 200 and dense.X.shape == (200, 3) and dense.Y.shape == (200, 5)
    assert dense.groups.tolist() == [0] * 40 + [1] * 30 + [2] * 50 + [3] * 80
    assert int(dense.is_keypose.sum()) == 16
    errors, interpolated = [], []
    for k, (Xs, Xt, K) in enumerate(pairs):
        rows, targets = densifier.mapping(k)
        assert np.array_equal(rows, np.arange(len(Xs)))
        np.testing.assert_array_equal(dense.X[dense.pair == k], Xs)
        np.testing.assert_array_equal(dense.Y[dense.pair == k], Xt[targets])
        assert np.all(np.diff(targets) >= 0)
        # the keyposes here are exact: refining them moves none by more than a frame
        used = densifier.keyposes_[k]
        np.testing.assert_array_equal(densifier.given_keyposes_[k], K)
        np.testing.assert_array_equal(used[:, 0], K[:, 0])
        assert np.abs(used[:, 1] - K[:, 1]).max() <= 1
        assert set(map(tuple, used.tolist())) <= set(zip(rows.tolist(), targets.tolist(),
                                                         strict=True))
        errors.append(np.abs(targets - truths[k]))
        interpolated.append(np.abs(np.interp(rows, K[:, 0], K[:, 1]).round() - truths[k]))
        assert np.median(errors[-1]) <= 1.0
        assert admissible(densifier.paths_[k], 3, used.tolist())
        assert densifier.cost_matrices_[k].shape == (len(Xs), len(Xt))
    assert np.concatenate(errors).mean() < np.concatenate(interpolated).mean()
    folds = list(GroupKFold(n_splits=4).split(dense.X, dense.Y, dense.groups))
    assert all(len(np.unique(dense.groups[test])) == 1 for _, test in folds)


def test_densifier_clone_pickle_and_errors(tmp_path):
    import joblib

    rng = np.random.default_rng(9)
    Xs, Xt, K, _ = _toy_pair(rng, 20, 40, 1.0)
    densifier = DTWDensifier(max_run=4, representative="least_cost", store_costs=False)
    assert clone(densifier).get_params() == densifier.get_params()
    densifier.fit([(Xs, Xt, K)])
    assert not hasattr(densifier, "cost_matrices_")
    joblib.dump(densifier, tmp_path / "d.joblib")
    back = joblib.load(tmp_path / "d.joblib")
    np.testing.assert_array_equal(back.dense_.Y, densifier.dense_.Y)
    with pytest.raises(ValueError, match="pairs is empty"):
        DTWDensifier().fit([])
    with pytest.raises(ValueError, match="pair 1 has 2 source / 5 target"):
        DTWDensifier().fit([(Xs, Xt, K), (Xs[:, :2], Xt, K)])
    with pytest.raises(ValueError, match=r"pair 0: .*cannot be connected with at most "
                                         r"max_run=1"):
        DTWDensifier(max_run=1).fit([(Xs[:5], Xt, [(0, 0), (4, 39)])])
    with pytest.raises(ValueError, match="keyposes of pair 0"):
        DTWDensifier().fit([(Xs, Xt, [(0, 0), (25, 3)])])
    with pytest.raises(ValueError, match="span"):
        DTWDensifier(span="both").fit([(Xs, Xt, K)])
    with pytest.raises(ValueError, match="noise_variance"):
        DTWDensifier(noise_variance=-1.0).fit([(Xs, Xt, K)])
    span = DTWDensifier(span="anchors").fit([(Xs, Xt, [(3, 6), (15, 30)])]).dense_
    assert span.source_frame.tolist() == list(range(3, 16))


# ---------------------------------------------------------------------------- plotting


def test_plot_correspondence_draws_path_keyposes_and_truth():
    pytest.importorskip("matplotlib")
    from sklmotion.plotting.correspondence import plot_correspondence

    rng = np.random.default_rng(10)
    cost = rng.random((12, 20))
    path, _ = constrained_dtw(cost, anchors=[(5, 8)])
    truth = np.linspace(0, 19, 12).round().astype(int)
    ax = plot_correspondence(cost, path, keyposes=[(5, 8)], truth=truth)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert set(lines) == {"warping path", "keyposes", "ground truth"}
    np.testing.assert_array_equal(lines["warping path"].get_xdata(), path[:, 1])
    np.testing.assert_array_equal(lines["warping path"].get_ydata(), path[:, 0])
    np.testing.assert_array_equal(lines["ground truth"].get_xdata(), truth)
    assert ax.images[0].get_array().shape == (12, 20)
    with pytest.raises(ValueError, match="outside the 12 x 20"):
        plot_correspondence(cost, [(0, 0), (12, 3)])
    with pytest.raises(ValueError, match="one target frame per source frame"):
        plot_correspondence(cost, path, truth=truth[:-1])


# ------------------------------------------------------------------ synthetic benchmark


@pytest.fixture(scope="module")
def small_subjects():
    from sklmotion.datasets.body import make_subject

    return (make_subject(900, name="source", random_state=0),
            make_subject(1000, {"height": 1.9}, name="target", random_state=1))


@pytest.fixture(scope="module")
def synthetic_training_pairs(small_subjects):
    """The synthetic training pairs (small subjects), encoded as the pipeline does."""
    from sklmotion.datasets.transfer import make_transfer_dataset
    from sklmotion.parts import BodyPartPCA
    from sklmotion.rigid import RigidDisplacementEncoder

    source, target = small_subjects
    ds = make_transfer_dataset(0, test_kinds=(), subjects=(source, target))

    def encode(sequences, subject):
        lengths = [s.n_frames for s in sequences]
        Z = RigidDisplacementEncoder().fit_transform(np.vstack([s.to_X() for s in sequences]),
                                                     sequence_lengths=lengths)
        pca = BodyPartPCA(subject.segmentation, n_components=20).fit(Z)
        return np.split(pca.transform(Z), np.cumsum(lengths)[:-1]), pca.blocks_

    Fs, source_blocks = encode([p.source for p in ds.train], source)
    Ft, target_blocks = encode([p.target for p in ds.train], target)
    return ds.train, Fs, Ft, source_blocks, target_blocks


def test_densified_synthetic_correspondence_beats_keypose_interpolation(
        synthetic_training_pairs):
    train, Fs, Ft, source_blocks, target_blocks = synthetic_training_pairs
    assert all(4 <= len(p.keyposes) <= 6 for p in train)
    assert any(p.source.fps != p.target.fps for p in train)  # 25 vs 50 fps
    densifier = DTWDensifier(source_blocks=source_blocks, target_blocks=target_blocks)
    dense = densifier.fit_densify([(fs, ft, p.keyposes) for fs, ft, p in
                                   zip(Fs, Ft, train, strict=True)])
    errors, interpolated = [], []
    for k, pair in enumerate(train):
        rows, targets = dense.mapping(k)
        assert np.array_equal(rows, np.arange(pair.source.n_frames))
        truth = pair.correspondence[rows]
        errors.append(np.abs(targets - truth))
        K = pair.keyposes
        interpolated.append(np.abs(np.interp(rows, K[:, 0], K[:, 1]) - truth))
    e, lin = np.concatenate(errors), np.concatenate(interpolated)
    print(f"\nsynthetic densification, {len(e)} source frames, error in target frames: "
          f"DTW median {np.median(e):.2f} p90 {np.percentile(e, 90):.2f} mean {e.mean():.2f}"
          f" | keypose interpolation median {np.median(lin):.2f} p90 "
          f"{np.percentile(lin, 90):.2f} mean {lin.mean():.2f}")
    assert len(dense) == sum(p.source.n_frames for p in train)
    assert e.mean() < lin.mean()
    assert np.median(e) <= np.median(lin)
    assert np.percentile(e, 90) <= np.percentile(lin, 90)
    assert np.median(e) <= 1.5  # frames at 50 fps


# ------------------------------------------------------------------ soft keyposes


@pytest.fixture(scope="module")
def same_style_walk(small_subjects):
    """A walk of two different bodies (25 vs 50 fps) in the same style: the pose-matching
    target frame of every source frame is its phase-matching one, so the exact keyposes
    are known. Encoded as the pipeline does."""
    from sklmotion.datasets.transfer import make_motion_pair
    from sklmotion.parts import BodyPartPCA
    from sklmotion.rigid import RigidDisplacementEncoder

    source, target = small_subjects
    pair = make_motion_pair(source, target, "walk", random_state=0)

    def encode(sequence, subject):
        Z = RigidDisplacementEncoder().fit_transform(sequence.to_X())
        pca = BodyPartPCA(subject.segmentation, n_components=10).fit(Z)
        return pca.transform(Z), pca.blocks_

    (Xs, sb), (Xt, tb) = encode(pair.source, source), encode(pair.target, target)
    exact = pair.keyposes.copy()
    exact[:, 1] = pair.correspondence[exact[:, 0]]
    return Xs, Xt, sb, tb, exact


def test_misclicked_keyposes_are_pulled_back(same_style_walk):
    Xs, Xt, sb, tb, exact = same_style_walk
    assert len(Xt) > 1.9 * len(Xs)  # 25 vs 50 fps
    kw = dict(source_blocks=sb, target_blocks=tb)
    # exact keyposes stay within one source frame's worth of target frames (two at 25
    # vs 50 fps: neighbouring target frames are nearly the same pose)
    kept = refine_keyposes(Xs, Xt, exact, **kw)
    np.testing.assert_array_equal(kept[:, 0], exact[:, 0])
    assert np.abs(kept[:, 1] - exact[:, 1]).max() <= 2
    misclicked = exact.copy()
    misclicked[:, 1] += [2, -2, 2, -2, 2]  # every keypose two target frames off
    refined = refine_keyposes(Xs, Xt, misclicked, 2, **kw)
    np.testing.assert_array_equal(refined[:, 0], exact[:, 0])
    error = np.abs(refined[:, 1] - exact[:, 1])
    assert error.mean() <= 0.5 and error.max() <= 2  # pulled back (the clicks were 2 off)
    # the densifier refines them by default, and keeps exact anchors on request
    soft = DTWDensifier(**kw).fit([(Xs, Xt, misclicked)])
    hard = DTWDensifier(keypose_tolerance=0, **kw).fit([(Xs, Xt, misclicked)])
    np.testing.assert_array_equal(soft.keyposes_[0], refined)
    np.testing.assert_array_equal(hard.keyposes_[0], misclicked)
    np.testing.assert_array_equal(soft.given_keyposes_[0], misclicked)
    on_path = {tuple(c) for c in hard.paths_[0].tolist()}
    assert all(tuple(k) in on_path for k in misclicked.tolist())
    truth = np.interp(np.arange(len(Xs)), exact[:, 0], exact[:, 1])
    assert (np.abs(soft.mapping(0)[1] - truth).mean()
            < np.abs(hard.mapping(0)[1] - truth).mean())


def test_refine_keyposes_windows_order_and_errors(same_style_walk):
    Xs, Xt, sb, tb, exact = same_style_walk
    kw = dict(source_blocks=sb, target_blocks=tb)
    far = exact.copy()
    far[2, 1] += 12  # beyond the window: it can only come back part of the way
    half = int(np.ceil(2 * (1 + len(Xt) / len(Xs))))
    refined = refine_keyposes(Xs, Xt, far, 2, **kw)
    assert refined[2, 1] == far[2, 1] - half
    tight = refine_keyposes(Xs, Xt, far, 1, **kw)
    assert tight[2, 1] == far[2, 1] - int(np.ceil(1 + len(Xt) / len(Xs)))
    # given in any order, returned sorted; close neighbours never cross
    close = np.array([[20, 40], [21, 41], [22, 42], [5, 10]])
    out = refine_keyposes(Xs, Xt, close, 2, **kw)
    assert np.all(np.diff(out[:, 0]) > 0) and np.all(np.diff(out[:, 1]) > 0)
    np.testing.assert_array_equal(out[:, 0], [5, 20, 21, 22])
    np.testing.assert_array_equal(refine_keyposes(Xs, Xt, close, 0, **kw), np.sort(close, 0))
    ends = refine_keyposes(Xs, Xt, far + [0, 2], 2, span="anchors", **kw)
    np.testing.assert_array_equal(ends[[0, -1]], (far + [0, 2])[[0, -1]])
    with pytest.raises(ValueError, match="tolerance must be an integer >= 0"):
        refine_keyposes(Xs, Xt, exact, -1, **kw)
    with pytest.raises(ValueError, match="out of order"):
        refine_keyposes(Xs, Xt, [[5, 30], [20, 10]], **kw)
    with pytest.raises(ValueError, match="keypose_tolerance"):
        DTWDensifier(keypose_tolerance=-1).fit([(Xs, Xt, exact)])
