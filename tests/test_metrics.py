"""vertex_rmse / vertex_errors / vertex_rmse_scorer."""

import numpy as np
import pytest
from sklearn.dummy import DummyRegressor
from sklearn.model_selection import GridSearchCV, cross_validate

from sklmotion.metrics import vertex_errors, vertex_rmse, vertex_rmse_scorer
from sklmotion.regression import MotionTransferRegressor


def test_vertex_rmse_against_loop_reference():
    rng = np.random.RandomState(0)
    true = rng.normal(size=(4, 7, 3))
    pred = true + rng.normal(size=(4, 7, 3)) * 0.1
    squared = [np.sum((pred[f, v] - true[f, v]) ** 2) for f in range(4) for v in range(7)]
    reference = np.sqrt(np.mean(squared))
    assert vertex_rmse(true, pred) == pytest.approx(reference)
    # flattened and 3-D layouts agree
    assert vertex_rmse(true.reshape(4, -1), pred.reshape(4, -1)) == pytest.approx(reference)
    assert vertex_errors(true, pred).shape == (4, 7)
    # invariant: the RMSE of a uniform translation is the translation length
    assert vertex_rmse(true, true + [0.0, 3.0, 4.0]) == pytest.approx(5.0)


def test_vertex_rmse_bad_shapes():
    with pytest.raises(ValueError, match="not a multiple of 3"):
        vertex_rmse(np.zeros((2, 4)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="different shapes"):
        vertex_rmse(np.zeros((2, 6)), np.zeros((2, 9)))
    with pytest.raises(ValueError, match="must have shape"):
        vertex_rmse(np.zeros((2, 3, 2)), np.zeros((2, 3, 2)))


def test_scorer_in_model_selection():
    rng = np.random.RandomState(1)
    X = rng.normal(size=(40, 3))
    Y = np.column_stack([np.sin(X), np.cos(X)])  # 6 columns = 2 "vertices"
    result = cross_validate(MotionTransferRegressor(), X, Y, cv=3, scoring=vertex_rmse_scorer)
    dummy = cross_validate(DummyRegressor(), X, Y, cv=3, scoring=vertex_rmse_scorer)
    assert np.all(result["test_score"] <= 0)
    assert result["test_score"].mean() > dummy["test_score"].mean()
    search = GridSearchCV(MotionTransferRegressor(), {"alpha": [0.01, 10.0]}, cv=3,
                          scoring=vertex_rmse_scorer).fit(X, Y)
    assert search.best_params_ == {"alpha": 0.01}
    model = MotionTransferRegressor().fit(X, Y)
    assert vertex_rmse_scorer(model, X, Y) == pytest.approx(-vertex_rmse(Y, model.predict(X)))


def test_shape_rmse_ignores_per_frame_placement_only():
    from scipy.spatial.transform import Rotation

    from sklmotion.metrics import shape_rmse

    rng = np.random.default_rng(5)
    true = rng.normal(size=(3, 20, 3))
    pred = true + rng.normal(scale=0.05, size=true.shape)  # a real shape error
    rots = Rotation.random(3, random_state=6).as_matrix()
    placed = np.einsum("fab,fvb->fva", rots, pred) + rng.normal(size=(3, 1, 3))
    # per frame, computed another way: scipy's optimal rotation on centred sets
    expected = []
    for f in range(3):
        c_t, c_p = true[f].mean(0), placed[f].mean(0)
        R, _ = Rotation.align_vectors(true[f] - c_t, placed[f] - c_p)
        expected.append(np.sum((R.apply(placed[f] - c_p) - (true[f] - c_t)) ** 2, axis=1))
    assert shape_rmse(true, placed) == pytest.approx(np.sqrt(np.mean(expected)), rel=1e-9)
    assert shape_rmse(true, placed) == pytest.approx(shape_rmse(true, pred), rel=1e-9)
    assert shape_rmse(true, placed) < vertex_rmse(true, placed)
    with pytest.raises(ValueError, match="different shapes"):
        shape_rmse(true, placed[:, :10])


def test_placement_metrics():
    from sklmotion.metrics import floor_error, foot_skating, placed_rmse, vertex_rmse

    rng = np.random.default_rng(0)
    body = rng.uniform([-0.2, -0.1, 0.0], [0.2, 0.1, 1.7], size=(1, 60, 3)).repeat(5, axis=0)
    foot = np.argsort(body[0, :, 2])[:6]  # the lowest vertices
    assert foot_skating(body, [foot], fps=25, up_axis="z") == 0.0
    sliding = body.copy()
    sliding[:, :, 1] += 0.02 * np.arange(5)[:, None]  # 2 cm a frame along y
    assert foot_skating(sliding, [foot], fps=25, up_axis="z") == pytest.approx(0.5)
    # vertical motion is not skating, and no contact frames give NaN
    lifted = body.copy()
    lifted[:, :, 2] += 0.01 * np.arange(5)[:, None]
    contacts = np.ones((5, 1), bool)
    assert foot_skating(lifted, [foot], 25, contacts=contacts, up_axis="z") == pytest.approx(0)
    assert np.isnan(foot_skating(body, [foot], 25, contacts=~contacts, up_axis="z"))
    low = body[0, :, 2].min()
    assert floor_error(lifted, up_axis="z", floor=low) == pytest.approx(0.02)
    assert floor_error(lifted, up_axis="z", floor=low + 0.01 * np.arange(5)) == \
        pytest.approx(0, abs=1e-12)
    some = np.array([True, False, True, True, False])
    assert floor_error(lifted, some, up_axis="z", floor=low + 0.01 * np.arange(5)) == \
        pytest.approx(0, abs=1e-12)
    assert placed_rmse(body, sliding) == vertex_rmse(body, sliding)
    with pytest.raises(ValueError, match="contacts"):
        foot_skating(body, [foot], 25, contacts=np.ones((4, 1), bool))
