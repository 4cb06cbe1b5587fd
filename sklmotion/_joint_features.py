"""A limb's placement relative to the torso as joint-centred features.

The rigid map ``x -> R x + t`` from the limb's reference coordinates to the torso's,
written about the limb's joint centre (:func:`fit_joint_centre`) as 9 numbers: the
rotation's continuous 6-D form (:func:`rotation_to_6d`, :func:`rotation_from_6d`) and the
joint's offset (:func:`joint_features`, :func:`placement_from_joint_features`). Private
module; the names are re-exported by :mod:`sklmotion.limbs`, whose docstring says why.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rotation_to_6d", "rotation_from_6d", "fit_joint_centre", "joint_features",
           "placement_from_joint_features", "N_JOINT_FEATURES", "ROTATION_COLUMNS",
           "PLACEMENT_PREFIX"]

#: Numbers per limb: 6 for the rotation, 3 for the joint offset.
N_JOINT_FEATURES = 9
#: The rotation's columns among a limb's joint features.
ROTATION_COLUMNS = slice(0, 6)
#: Name prefix of a limb's joint-feature block (``"placement:<limb>"``).
PLACEMENT_PREFIX = "placement:"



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
    R = rotation_from_6d(F[:, ROTATION_COLUMNS])
    t = c_torso + F[:, 6:9] - np.einsum("fab,b->fa", R, c_limb)
    return R, t
