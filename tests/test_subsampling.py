"""subsample_by_time: keyposes kept, the rest spread uniformly in time per motion."""

import numpy as np
import pytest

from sklmotion.subsampling import subsample_by_time


def layout(lengths=(120, 40, 240), n_key=5, seed=0):
    rng = np.random.RandomState(seed)
    pair = np.repeat(np.arange(len(lengths)), lengths)
    key = np.zeros(len(pair), dtype=bool)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    for start, n in zip(starts, lengths, strict=True):
        key[start + rng.choice(n, n_key, replace=False)] = True
    return pair, key


@pytest.mark.parametrize("max_pairs", [15, 16, 50, 133, 399])
def test_keeps_keyposes_and_spreads_the_rest_uniformly(max_pairs):
    pair, key = layout()
    rows = subsample_by_time(pair, key, max_pairs)
    assert len(rows) == max_pairs == len(np.unique(rows))
    assert np.all(np.diff(rows) > 0)
    assert set(np.flatnonzero(key)) <= set(rows)
    budget = max_pairs - key.sum()
    for p in range(3):
        free = np.flatnonzero((pair == p) & ~key)
        kept = np.flatnonzero(np.isin(free, rows))  # positions among the free rows
        share = budget * len(free) / (~key).sum()
        assert abs(len(kept) - share) < 1  # proportional to the motion's length
        if len(kept) > 1:
            gaps = np.diff(kept)
            step = len(free) / len(kept)
            assert gaps.min() >= np.floor(step) and gaps.max() <= np.ceil(step)


def test_edge_cases_and_errors():
    pair, key = layout()
    np.testing.assert_array_equal(subsample_by_time(pair, key, 400), np.arange(400))
    np.testing.assert_array_equal(subsample_by_time(pair, key, 10_000), np.arange(400))
    with pytest.warns(UserWarning, match="below the 15 keypose rows"):
        rows = subsample_by_time(pair, key, 10)
    np.testing.assert_array_equal(rows, np.flatnonzero(key))
    for bad in (0, 2.5, True, None):
        with pytest.raises(ValueError, match="max_pairs must be an int >= 1"):
            subsample_by_time(pair, key, bad)
    with pytest.raises(ValueError, match="one length"):
        subsample_by_time(pair, key[:-1], 10)
