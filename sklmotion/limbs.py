"""Where each limb sits relative to the torso: joint-centred placement features.

A limb's placement relative to the torso (root part) is the rigid map ``x -> R x + t``
from the limb's reference coordinates to the torso's reference coordinates. Regressing
``(t, rotation vector)`` directly couples the two (turning the limb about its own centroid
moves ``t``) and the rotation vector wraps at pi, so a regressor extrapolates it badly.
:func:`joint_features` instead writes the same map about the limb's *joint centre*:

- the rotation ``R`` as its first two columns (the continuous 6-D form of Zhou et al.,
  "On the continuity of rotation representations in neural networks", 2019), which a
  Gaussian process or a linear model can interpolate and extrapolate, turned back into a
  rotation by Gram-Schmidt (:func:`rotation_from_6d`);
- the joint's offset ``d = R c_limb + t - c_torso``: how far the joint centre moved in
  the torso's coordinates (small and nearly constant for a real joint).

``c_limb`` / ``c_torso`` is one point seen from both parts' reference coordinates: the
pivot about which the limb turns over the training frames (:func:`fit_joint_centre`).

:func:`fit_limb_priors` and :func:`apply_limb_priors` turn a target's joint features
into corrections of a prior built on the identity retargeting "copy the source limb's
joint rotation relative to the torso" (and its joint offsets scaled to the target's
size): a linear map shrunk towards that copy, so that the linear part of a style (a
target swinging its arms less) is learnt and extrapolates, and directions the training
poses never explored keep copying the source. A regressor fitted on the residuals
falls back, far from the training poses, to its training mean: the prior plus the mean
correction, instead of a mean limb pose.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "rotation_to_6d",
    "rotation_from_6d",
    "fit_joint_centre",
    "joint_features",
    "placement_from_joint_features",
    "fit_limb_priors",
    "apply_limb_priors",
    "N_JOINT_FEATURES",
]

#: Numbers per limb: 6 for the rotation, 3 for the joint offset.
N_JOINT_FEATURES = 9
_ROTATION = slice(0, 6)


def rotation_to_6d(R: np.ndarray) -> np.ndarray:
    """The first two columns of each rotation, ``(..., 3, 3) -> (..., 6)``."""
    R = np.asarray(R, dtype=float)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def rotation_from_6d(F: np.ndarray) -> np.ndarray:
    """Nearest-by-Gram-Schmidt rotation of 6-D features, ``(..., 6) -> (..., 3, 3)``.

    Exact inverse of :func:`rotation_to_6d` on rotations; any other input (e.g. a
    regressor's prediction) is re-orthonormalised: first column normalised, second
    made orthogonal to it and normalised, third their cross product.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> R = Rotation.from_rotvec([[0.3, -1.0, 2.5]]).as_matrix()
    >>> bool(np.allclose(rotation_from_6d(rotation_to_6d(R)), R))
    True
    """
    F = np.asarray(F, dtype=float)
    a, b = F[..., 0:3], F[..., 3:6]
    norm_a = np.linalg.norm(a, axis=-1, keepdims=True)
    e1 = a / np.where(norm_a > 0, norm_a, 1.0)
    e1 = np.where(norm_a > 0, e1, [1.0, 0.0, 0.0])
    b = b - np.sum(e1 * b, axis=-1, keepdims=True) * e1
    norm_b = np.linalg.norm(b, axis=-1, keepdims=True)
    fallback = np.cross(e1, np.where(np.abs(e1[..., :1]) < 0.9, [1.0, 0.0, 0.0],
                                     [0.0, 1.0, 0.0]))
    e2 = np.where(norm_b > 1e-12, b / np.where(norm_b > 0, norm_b, 1.0), fallback)
    e2 /= np.linalg.norm(e2, axis=-1, keepdims=True)
    e3 = np.cross(e1, e2)
    return np.stack([e1, e2, e3], axis=-1)


def fit_joint_centre(R: np.ndarray, t: np.ndarray, initial: np.ndarray,
                     regularization: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
    """The point about which a limb turns relative to the torso over some frames.

    Least squares over the frames for the point ``c_limb`` (limb coordinates) that the
    placements ``(R_f, t_f)`` (limb -> torso coordinates) keep fixed at ``c_torso``::

        min  sum_f |R_f c_limb + t_f - c_torso|^2 + lam F |c_limb - initial|^2

    The ridge term (``lam = regularization``) pulls towards ``initial`` (e.g. the centre
    of the limb's overlap band) when the frames barely turn the limb, where the pivot is
    not determined; ``c_torso`` then follows as the mean of ``R_f c_limb + t_f``.

    Parameters
    ----------
    R : ndarray of shape (n_frames, 3, 3)
    t : ndarray of shape (n_frames, 3)
    initial : ndarray of shape (3,)
    regularization : float, default=1e-2

    Returns
    -------
    c_limb, c_torso : ndarray of shape (3,)
    """
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    n = len(R)
    # c_torso = mean_f (R_f c + t_f) eliminates it: sum_f |(R_f - Rbar) c + (t_f - tbar)|^2
    Rc = R - R.mean(axis=0)
    tc = t - t.mean(axis=0)
    A = np.einsum("fab,fac->bc", Rc, Rc) + regularization * n * np.eye(3)
    b = -np.einsum("fab,fa->b", Rc, tc) + regularization * n * np.asarray(initial, float)
    c_limb = np.linalg.solve(A, b)
    c_torso = (R @ c_limb + t).mean(axis=0)
    return c_limb, c_torso


def joint_features(R: np.ndarray, t: np.ndarray, c_limb: np.ndarray,
                   c_torso: np.ndarray) -> np.ndarray:
    """9 numbers per frame: the rotation's 6-D form and the joint's offset.

    Parameters
    ----------
    R : ndarray of shape (n_frames, 3, 3)
    t : ndarray of shape (n_frames, 3)
        The placements ``x -> R x + t`` from limb to torso reference coordinates.
    c_limb, c_torso : ndarray of shape (3,)
        The joint centre in each part's coordinates (:func:`fit_joint_centre`).

    Returns
    -------
    ndarray of shape (n_frames, 9)
    """
    d = np.einsum("fab,b->fa", R, c_limb) + t - c_torso
    return np.hstack([rotation_to_6d(R), d])


def placement_from_joint_features(F: np.ndarray, c_limb: np.ndarray,
                                  c_torso: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`joint_features` (rotations re-orthonormalised): ``(R, t)``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> R = Rotation.from_rotvec([[0.2, 0.1, -0.4], [1.0, 2.0, 0.5]]).as_matrix()
    >>> t = np.array([[0.1, 0.2, 0.3], [-1.0, 0.0, 2.0]])
    >>> c, p = np.array([0.0, 1.0, 0.0]), np.array([0.5, 0.5, 0.0])
    >>> R2, t2 = placement_from_joint_features(joint_features(R, t, c, p), c, p)
    >>> bool(np.allclose(R2, R) and np.allclose(t2, t))
    True
    """
    F = np.asarray(F, dtype=float)
    R = rotation_from_6d(F[:, _ROTATION])
    t = c_torso + F[:, 6:9] - np.einsum("fab,b->fa", R, c_limb)
    return R, t


def fit_limb_priors(X: np.ndarray, Y: np.ndarray, source_blocks: dict, target_blocks: dict,
                    offset_scale: float = 1.0, regularization: float | None = 0.1) -> dict:
    """Per limb, a linear map from source to target joint features, shrunk to a copy.

    For every joint placement block in both layouts (same name, 9 columns each) fits
    ``y ~ y_mean + (x - x_mean) W`` by ridge regression towards the *copy* map
    ``W0 = diag(1, 1, 1, 1, 1, 1, s, s, s)`` (the source limb's rotation as it is, its
    joint offsets scaled by ``s = offset_scale``, e.g. the target / source torso size)::

        min_W |Yc - Xc W|^2 + lam |W - W0|^2,    lam = regularization * n * mean(var(Xc))

    Directions of the source features the training frames explore get the learnt
    linear style (e.g. a target that swings its arms less); unexplored directions keep
    copying the source. ``regularization=None`` is the copy map itself (plain
    retargeting as the prior).

    Returns
    -------
    dict
        Block name -> ``(source_slice, target_slice, x_mean, y_mean, W)``, for
        :func:`apply_limb_priors`.
    """
    priors = {}
    W0 = np.diag([1.0] * 6 + [float(offset_scale)] * 3)
    for name, tgt in target_blocks.items():
        src = source_blocks.get(name)
        if not name.startswith("placement:") or src is None:
            continue
        if tgt.stop - tgt.start != N_JOINT_FEATURES or src.stop - src.start != N_JOINT_FEATURES:
            continue
        Xb, Yb = np.asarray(X[:, src], float), np.asarray(Y[:, tgt], float)
        xm, ym = Xb.mean(axis=0), Yb.mean(axis=0)
        if regularization is None:
            W = W0
        else:
            Xc, Yc = Xb - xm, Yb - ym
            lam = regularization * len(Xb) * max(float(Xc.var(axis=0).mean()), 1e-12)
            W = np.linalg.solve(Xc.T @ Xc + lam * np.eye(N_JOINT_FEATURES),
                                Xc.T @ Yc + lam * W0)
        priors[name] = (src, tgt, xm, ym, W)
    return priors


def apply_limb_priors(X: np.ndarray, Y: np.ndarray, priors: dict, sign: float) -> np.ndarray:
    """Add (``sign=+1``) or remove (``-1``) the limb priors' predictions in ``Y``.

    ``sign=-1`` turns the target's joint features into residuals on the prior (what a
    regressor then learns); ``sign=+1`` turns predicted residuals back into features.

    Returns
    -------
    ndarray
        A copy of ``Y``.
    """
    Y = np.array(Y, dtype=float, copy=True)
    for src, tgt, xm, ym, W in priors.values():
        Y[:, tgt] += sign * (ym + (X[:, src] - xm) @ W)
    return Y
