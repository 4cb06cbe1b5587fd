"""Cross-validation and the per-block GP fits on a dask cluster (joblib's dask backend)."""

import joblib
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV

from sklmotion.regression import MotionTransferRegressor

distributed = pytest.importorskip("distributed")

BLOCKS = {"rigid": slice(0, 3), "torso": slice(3, 7), "arm": slice(7, 10)}


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        yield client


@pytest.fixture(scope="module")
def pairs():
    rng = np.random.RandomState(0)
    X = rng.normal(size=(40, 10))
    Y = np.hstack([np.tanh(X[:, a:b] @ rng.normal(size=(b - a, b - a)) / 2)
                   for a, b in ((s.start, s.stop) for s in BLOCKS.values())])
    return X, Y + 0.01 * rng.normal(size=Y.shape)


def test_block_fits_on_dask_equal_local(client, pairs):
    X, Y = pairs
    model = MotionTransferRegressor(source_blocks=BLOCKS, target_blocks=BLOCKS,
                                    n_restarts_optimizer=1, random_state=0)
    local = clone(model).fit(X, Y)
    with distributed.get_task_stream(client) as tasks, joblib.parallel_backend("dask"):
        remote = clone(model).set_params(n_jobs=-1).fit(X, Y)
    assert len(tasks.data) >= 1  # the block fits ran on the cluster
    assert [repr(k) for k in remote.kernels_] == [repr(k) for k in local.kernels_]
    np.testing.assert_allclose(remote.predict(X), local.predict(X), rtol=1e-12, atol=1e-12)


def test_grid_search_on_dask_equals_local(client, pairs):
    X, Y = pairs
    grid = GridSearchCV(
        MotionTransferRegressor(source_blocks=BLOCKS, target_blocks=BLOCKS),
        {"alpha": [0.01, 0.1]}, cv=2)
    local = clone(grid).fit(X, Y)
    with distributed.get_task_stream(client) as tasks, joblib.parallel_backend("dask"):
        remote = clone(grid).set_params(n_jobs=-1).fit(X, Y)
    assert len(tasks.data) >= 4  # 2 candidates x 2 folds
    assert remote.best_params_ == local.best_params_
    np.testing.assert_allclose(remote.cv_results_["mean_test_score"],
                               local.cv_results_["mean_test_score"], rtol=1e-10)
