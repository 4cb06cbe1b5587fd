"""Error measures between predicted and true target meshes.

:func:`vertex_rmse` is the paper's evaluation measure (sec. 7): the root mean square,
over vertices and frames, of the per-vertex Euclidean error. :func:`vertex_rmse_scorer`
wraps it for ``scoring=`` in ``cross_validate``, ``learning_curve`` or
``GridSearchCV``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["vertex_rmse", "vertex_errors", "shape_rmse", "vertex_rmse_scorer"]


def _as_vertices(A, name: str) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim == 2:
        if A.shape[1] % 3:
            raise ValueError(
                f"{name} has {A.shape[1]} columns, not a multiple of 3: expected flattened "
                "vertices (n_frames, 3 * n_vertices)"
            )
        A = A.reshape(A.shape[0], -1, 3)
    if A.ndim != 3 or A.shape[2] != 3:
        raise ValueError(
            f"{name} must have shape (n_frames, 3 * n_vertices) or (n_frames, n_vertices, 3), "
            f"got {A.shape}"
        )
    return A


def vertex_errors(y_true, y_pred) -> np.ndarray:
    """Euclidean distance of each predicted vertex to its true position.

    Parameters
    ----------
    y_true, y_pred : array-like of shape (n_frames, 3 * n_vertices) or (n_frames, n_vertices, 3)
        True and predicted vertices, flattened in C order or not.

    Returns
    -------
    errors : ndarray of shape (n_frames, n_vertices)

    Examples
    --------
    >>> import numpy as np
    >>> vertex_errors(np.zeros((1, 6)), np.array([[3.0, 4.0, 0.0, 0.0, 0.0, 1.0]]))
    array([[5., 1.]])
    """
    true = _as_vertices(y_true, "y_true")
    pred = _as_vertices(y_pred, "y_pred")
    if true.shape != pred.shape:
        raise ValueError(
            f"y_true and y_pred have different shapes (frames, vertices, 3): "
            f"{true.shape} vs {pred.shape}"
        )
    return np.linalg.norm(pred - true, axis=2)


def vertex_rmse(y_true, y_pred) -> float:
    """Root mean square over vertices and frames of the per-vertex Euclidean error.

    ``sqrt(mean_{frames, vertices} |v_pred - v_true|^2)``, in mesh units.

    Parameters
    ----------
    y_true, y_pred : array-like of shape (n_frames, 3 * n_vertices) or (n_frames, n_vertices, 3)
        True and predicted vertices.

    Returns
    -------
    rmse : float

    Examples
    --------
    >>> import numpy as np
    >>> vertex_rmse(np.zeros((2, 2, 3)), np.array([[[3.0, 4.0, 0.0], [0.0, 0.0, 5.0]],
    ...                                            [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]]))
    3.5355...
    """
    errors = vertex_errors(y_true, y_pred)
    return float(np.sqrt(np.mean(errors**2)))


def shape_rmse(y_true, y_pred) -> float:
    """:func:`vertex_rmse` after rigidly aligning each predicted frame to its true frame.

    Measures the shape (pose) error alone, leaving out where the body is placed in space:
    each frame of ``y_pred`` is moved by the rotation and translation (Procrustes, no
    scale) that best fit it onto the same frame of ``y_true``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> true = np.random.default_rng(0).normal(size=(2, 10, 3))
    >>> moved = true @ Rotation.from_rotvec([0.3, 0.0, 0.1]).as_matrix().T + 5.0
    >>> vertex_rmse(true, moved) > 1, shape_rmse(true, moved) < 1e-12
    (True, True)
    """
    from sklmotion.procrustes import apply_rigid, rigid_align

    true = _as_vertices(y_true, "y_true")
    pred = _as_vertices(y_pred, "y_pred")
    if true.shape != pred.shape:
        raise ValueError(
            f"y_true and y_pred have different shapes (frames, vertices, 3): "
            f"{true.shape} vs {pred.shape}"
        )
    R, t = rigid_align(pred, true)
    return vertex_rmse(true, apply_rigid(pred, R, t))


def vertex_rmse_scorer(estimator, X, y) -> float:
    """Scorer: minus the vertex RMSE of ``estimator`` on (X, y); greater is better.

    A callable with scikit-learn's scorer signature, for ``scoring=vertex_rmse_scorer``
    in ``cross_validate``, ``learning_curve`` or ``GridSearchCV``. ``y`` holds the true
    *target features* (the same columns the estimator is fitted on). Both ``y`` and
    the prediction are decoded to target vertices with the estimator's
    ``decode_vertices`` (its ``target_encoder``; see
    :meth:`sklmotion.regression.MotionTransferRegressor.decode_vertices`), so the score
    compares meshes, not coefficients. The truncation error of the encoder itself is not
    part of the score. An estimator without ``decode_vertices`` (any sklearn regressor)
    is scored on its predictions taken as flattened vertices.

    Parameters
    ----------
    estimator : fitted estimator
    X : array-like of shape (n_samples, n_source_features)
    y : array-like of shape (n_samples, n_target_features)

    Returns
    -------
    score : float
        ``-vertex_rmse(decoded y, decoded prediction)``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.linear_model import LinearRegression
    >>> X = np.arange(12.0).reshape(4, 3)
    >>> model = LinearRegression().fit(X, 2 * X)
    >>> round(vertex_rmse_scorer(model, X, 2 * X), 6)
    -0.0
    """
    if hasattr(estimator, "predict_vertices") and hasattr(estimator, "decode_vertices"):
        pred = estimator.predict_vertices(X)
        true = estimator.decode_vertices(np.asarray(y, dtype=float))
    else:
        pred = estimator.predict(X)
        true = y
    pred = np.asarray(pred, dtype=float).reshape(len(X), -1)
    true = np.asarray(true, dtype=float).reshape(len(X), -1)
    return -vertex_rmse(true, pred)
