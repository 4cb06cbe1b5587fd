"""One blocks dict selects the same columns in every estimator that takes blocks."""

import numpy as np
import pytest

from sklmotion._blocks import block_columns, parse_blocks
from sklmotion.densify import association_cost
from sklmotion.regression import AffineMappingRegressor, MotionTransferRegressor


@pytest.mark.parametrize(("block", "expected"), [
    (slice(0, 2), [0, 1]),
    (slice(None, 2), [0, 1]),
    (slice(3, None), [3, 4]),
    ((0, 2), [0, 2]),
    ([4, 1], [1, 4]),
    (np.array([2, 3]), [2, 3]),
    (range(1, 4), [1, 2, 3]),
    ([-1], [4]),
])
def test_block_reads_as_numpy_column_selection(block, expected):
    X = np.arange(10).reshape(2, 5)
    columns = block_columns("b", block, 5)
    assert X[0, columns].tolist() == expected
    np.testing.assert_array_equal(X[:, columns], np.sort(X[:, block], axis=1))


@pytest.mark.parametrize(("block", "error", "message"), [
    (slice(3, 7), ValueError, r"spans columns 3:7 but the data has only 5"),
    (slice(0, 4, 2), ValueError, "step 1"),
    (slice(2, 2), ValueError, "empty"),
    ([], ValueError, "selects no column"),
    ([0, 5], ValueError, "outside the 5 columns"),
    ([1, 1], ValueError, "twice"),
    ([True, False], TypeError, "not booleans"),
    ([0.0, 1.0], TypeError, "integers"),
    ("ab", TypeError, "a block must be"),
    ([[0, 1]], TypeError, "1-D"),
])
def test_bad_blocks_raise(block, error, message):
    with pytest.raises(error, match=message):
        block_columns("b", block, 5, "source_blocks")


def test_parse_blocks_default_and_errors():
    assert parse_blocks(None, 4) == {"body": slice(0, 4)}
    assert parse_blocks(None, 4, default=None) is None
    with pytest.raises(ValueError, match="non-empty mapping"):
        parse_blocks({}, 4, "target_blocks")


def test_same_dict_same_columns_in_densifier_and_regressors():
    """{"a": (0, 2)} is columns 0 and 2 for the association cost and both regressors."""
    rng = np.random.default_rng(0)
    Xs, Xt = rng.normal(size=(30, 5)), rng.normal(size=(30, 4))
    keys = [(0, 0), (10, 12), (29, 29)]
    as_indices = {"a": (0, 2), "b": [1, 3, 4]}
    as_explicit = {"a": np.array([0, 2]), "b": np.array([1, 3, 4])}
    target = {"a": slice(0, 2), "b": slice(2, 4)}
    # the association cost: the same as on the explicitly selected columns
    np.testing.assert_allclose(
        association_cost(Xs, Xt, keys, as_indices, target, parts=["a"]),
        association_cost(Xs[:, [0, 2]], Xt[:, :2], keys))
    np.testing.assert_allclose(
        association_cost(Xs, Xt, keys, as_indices, target),
        association_cost(Xs, Xt, keys, as_explicit, target))
    # the regressors: block "a" sees columns 0 and 2 only, so it matches a one-block
    # model fitted on those columns (and is unaffected by the other columns)
    for model in (MotionTransferRegressor(optimizer=None), AffineMappingRegressor()):
        blocked = model.set_params(source_blocks=as_indices, target_blocks=target)
        blocked.fit(Xs, Xt)
        single = type(model)(**{**model.get_params(), "source_blocks": None,
                                "target_blocks": None}).fit(Xs[:, [0, 2]], Xt[:, :2])
        assert np.arange(5)[blocked.source_slices_[0]].tolist() == [0, 2]
        np.testing.assert_allclose(blocked.predict(Xs[:5])[:, :2], single.predict(Xs[:5, [0, 2]]))
        scrambled = Xs[:5].copy()
        scrambled[:, [1, 3, 4]] = 0.0
        np.testing.assert_allclose(blocked.predict(scrambled)[:, :2],
                                   blocked.predict(Xs[:5])[:, :2])
