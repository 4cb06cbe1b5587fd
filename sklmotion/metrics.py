"""Error measures between predicted and true target meshes.

:func:`vertex_rmse` is the paper's evaluation measure (sec. 7): the root mean square,
over vertices and frames, of the per-vertex Euclidean error. :func:`vertex_rmse_scorer`
wraps it for ``scoring=`` in ``cross_validate``, ``learning_curve`` or
``GridSearchCV``.

Placement in the world: :func:`placed_rmse` (the error as placed, travel included, next
to :func:`shape_rmse`, the error after a rigid alignment per frame), :func:`foot_skating`
(how fast feet slide while they should stand) and :func:`floor_error` (hovering or
sinking while in contact).
"""

from __future__ import annotations

import numpy as np

__all__ = ["vertex_rmse", "vertex_errors", "shape_rmse", "vertex_rmse_scorer",
           "placed_rmse", "foot_skating", "floor_error"]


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


def _paired_vertices(y_true, y_pred) -> tuple[np.ndarray, np.ndarray]:
    """``y_true`` and ``y_pred`` as (n_frames, n_vertices, 3) arrays of one shape."""
    true = _as_vertices(y_true, "y_true")
    pred = _as_vertices(y_pred, "y_pred")
    if true.shape != pred.shape:
        raise ValueError(
            f"y_true and y_pred have different shapes (frames, vertices, 3): "
            f"{true.shape} vs {pred.shape}"
        )
    return true, pred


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
    true, pred = _paired_vertices(y_true, y_pred)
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

    true, pred = _paired_vertices(y_true, y_pred)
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


def placed_rmse(y_true, y_pred) -> float:
    """:func:`vertex_rmse` of the frames as placed in the world (start and travel included).

    The counterpart of :func:`shape_rmse`: their difference is the placement error.
    """
    return vertex_rmse(y_true, y_pred)


def _up_and_floor(V: np.ndarray, up_axis, floor):
    from sklmotion.placement import up_axis_and_floor

    return up_axis_and_floor(V, up_axis, floor)


def foot_skating(vertices, feet, fps: float, contacts=None, up_axis=None, floor=None,
                 contact_height: float = 0.02) -> float:
    """Mean horizontal speed of the feet while they are in contact with the ground.

    For each foot and each pair of consecutive frames in which it is in contact, the
    horizontal displacement of its touching vertices (those within ``contact_height`` of
    the foot's lowest vertex, so that a rolling heel or toe is not counted as sliding),
    divided by the frame time; the mean over all such steps, in mesh units per second
    (m/s for metres). 0 for a planted foot.

    Parameters
    ----------
    vertices : array-like of shape (n_frames, n_vertices, 3) or (n_frames, 3 * n_vertices)
    feet : list of array-like of int
        Vertex indices of each foot (e.g. ``MotionTransfer.placement_.target_feet_``).
    fps : float
        Frame rate of ``vertices``.
    contacts : array-like of bool of shape (n_frames, n_feet), optional
        Contact frames of each foot (e.g. the source's, ``metadata["contacts"]`` of a
        transfer). Default: a foot is in contact when its lowest vertex is within
        ``contact_height`` of the floor.
    up_axis, floor : optional
        Default: found from ``vertices`` (:func:`sklmotion.placement.up_axis_and_floor`).
    contact_height : float, default=0.02
        In mesh units.

    Returns
    -------
    float
        NaN when no foot is in contact in two consecutive frames.

    Examples
    --------
    >>> import numpy as np
    >>> foot = np.array([[[0, 0, 0], [0.1, 0, 0], [0, 0, 1.7]]], float).repeat(3, axis=0)
    >>> foot[:, :2, 0] += np.array([0, 0.01, 0.02])[:, None]  # slides 1 cm a frame
    >>> round(foot_skating(foot, [[0, 1]], fps=25, up_axis="z"), 6)
    0.25
    """
    V = _as_vertices(vertices, "vertices")
    up, fl = _up_and_floor(V, up_axis, floor)
    h = V @ up
    if contacts is None:
        contacts = np.stack([h[:, np.asarray(f)].min(axis=1) - fl < contact_height
                             for f in feet], axis=1)
    contacts = np.asarray(contacts, dtype=bool)
    if contacts.shape != (len(V), len(feet)):
        raise ValueError(f"contacts must have shape (n_frames, n_feet) = ({len(V)}, "
                         f"{len(feet)}); got {contacts.shape}")
    speeds = []
    for k, f in enumerate(feet):
        f = np.asarray(f)
        for i in np.flatnonzero(contacts[1:, k] & contacts[:-1, k]) + 1:
            hf = h[i, f]
            touching = f[hf < hf.min() + contact_height]
            step = V[i, touching] - V[i - 1, touching]
            step -= np.outer(step @ up, up)
            speeds.append(np.linalg.norm(step.mean(axis=0)) * fps)
    return float(np.mean(speeds)) if speeds else float("nan")


def floor_error(vertices, contact_frames=None, up_axis=None, floor=None) -> float:
    """Mean distance of the lowest vertex to the floor in the frames that touch it.

    Hovering and sinking alike: ``mean |min_v height(v) - floor|`` over the contact
    frames, in mesh units.

    Parameters
    ----------
    vertices : array-like of shape (n_frames, n_vertices, 3) or (n_frames, 3 * n_vertices)
    contact_frames : array-like of bool of shape (n_frames,), optional
        Frames in which the body should touch the floor (e.g. any source foot in
        contact). Default: all frames.
    up_axis : optional
        Default: found from ``vertices`` (:func:`sklmotion.placement.up_axis_and_floor`).
    floor : float or array-like of shape (n_frames,), optional
        The floor height, or the ground height under the body per frame (stairs).
        Default: found from ``vertices``; give the target subject's floor to measure
        against it.

    Returns
    -------
    float
        NaN without contact frames.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.zeros((2, 3, 3)); V[:, 2, 2] = 1.7; V[1, :, 2] += 0.05  # 5 cm up
    >>> round(floor_error(V, up_axis="z", floor=0.0), 6)
    0.025
    """
    V = _as_vertices(vertices, "vertices")
    per_frame = floor is not None and np.ndim(floor) == 1
    up, fl = _up_and_floor(V, up_axis, None if per_frame else floor)
    if per_frame:
        fl = np.asarray(floor, dtype=float)
        if fl.shape != (len(V),):
            raise ValueError(f"floor must be a number or one height per frame ({len(V)}); "
                             f"got shape {fl.shape}")
    lowest = (V @ up).min(axis=1)
    mask = np.ones(len(V), bool) if contact_frames is None else np.asarray(contact_frames, bool)
    if mask.shape != (len(V),):
        raise ValueError(f"contact_frames must have shape ({len(V)},); got {mask.shape}")
    fl = np.broadcast_to(fl, lowest.shape)
    return float(np.mean(np.abs(lowest[mask] - fl[mask]))) if mask.any() else float("nan")
