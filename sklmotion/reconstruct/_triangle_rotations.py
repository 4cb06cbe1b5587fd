"""Closed-form rotation of each triangle map from a training mesh to a prediction.

The correction (:mod:`sklmotion.reconstruct.correction`, paper sec. 6.1, step 3) turns
each neighbour triangle by the rotation factor of the polar decomposition of its
deformation gradient onto the predicted triangle. In the two triangles' own orthonormal
frames (:func:`local_frames`) that gradient is block diagonal, so the rotation is the
frames' change times a 2-D polar rotation (:func:`in_plane_rotation`); no 3 x 3
decomposition is needed. Arrays are kept as structures of arrays (``(..., 3, n_faces)``,
:func:`edges_soa`), each coordinate contiguous. Private module, used by
:mod:`sklmotion.reconstruct.correction`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["edges_soa", "local_frames", "in_plane_rotation"]


def edges_soa(V: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edge vectors ``v_1 - v_0`` and ``v_2 - v_0`` from (..., 3, n_vertices) vertices."""
    v0 = V[..., faces[:, 0]]
    return V[..., faces[:, 1]] - v0, V[..., faces[:, 2]] - v0


def local_frames(e1: np.ndarray, e2: np.ndarray, with_frame: bool = False) -> dict:
    """Each triangle in its own orthonormal frame (t1 along edge 1, t2 in-plane, normal).

    ``e1, e2``: (..., 3, n_faces). In the frame the edges are ``(l1, 0)`` and
    ``(a2, b2)`` with ``b2 >= 0``; ``double_area = l1 * b2``. Degenerate triangles give
    zeros, never NaN. ``with_frame`` adds ``cross`` (``e1 x e2``), ``t1``, ``t2`` and the
    unit ``normal``, each (..., 3, n_faces).
    """
    x1, y1, z1 = e1[..., 0, :], e1[..., 1, :], e1[..., 2, :]
    x2, y2, z2 = e2[..., 0, :], e2[..., 1, :], e2[..., 2, :]
    cx, cy, cz = y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2
    l1 = np.sqrt(x1 * x1 + y1 * y1 + z1 * z1)
    dbl = np.sqrt(cx * cx + cy * cy + cz * cz)
    inv_l1 = _safe_inverse(l1)
    out = {"l1": l1, "a2": (x1 * x2 + y1 * y2 + z1 * z2) * inv_l1, "b2": dbl * inv_l1,
           "double_area": dbl}
    if with_frame:
        out["cross"] = np.stack([cx, cy, cz], axis=-2)
        inv_dbl = _safe_inverse(dbl)
        t1 = e1 * inv_l1[..., None, :]
        normal = out["cross"] * inv_dbl[..., None, :]
        s = (inv_l1 * inv_dbl)[..., None, :]  # t2 = (c x e1) / (|c| |e1|)
        t2 = np.stack([cy * z1 - cz * y1, cz * x1 - cx * z1, cx * y1 - cy * x1], axis=-2) * s
        out.update(t1=t1, t2=t2, normal=normal)
    return out


def in_plane_rotation(lp: dict, ln: dict) -> tuple[np.ndarray, np.ndarray]:
    """Cosine and sine of the polar rotation of each neighbour -> prediction triangle map.

    With the fourth vertex along the normal, the deformation gradient is
    ``D = Q_P diag(A, s) Q_N^T`` (``Q`` the local frames, ``s > 0``, ``A`` the 2 x 2 map of
    the local edge coordinates, upper triangular ``[[p, q], [0, r]]``). So its polar
    rotation is ``Q_P diag(rot(theta), 1) Q_N^T`` with ``theta`` the 2-D polar angle
    ``atan2(-q, p + r)``: no 3 x 3 decomposition is needed. Shapes: ``lp`` (b, f),
    ``ln`` (b, k, f); result (b, k, f). Degenerate triangles give the identity.
    """
    inv_l1, inv_b2 = _safe_inverse(ln["l1"]), _safe_inverse(ln["b2"])
    p = lp["l1"][:, None] * inv_l1
    q = (lp["a2"][:, None] - ln["a2"] * p) * inv_b2
    r = lp["b2"][:, None] * inv_b2
    s = p + r
    inv_h = _safe_inverse(np.sqrt(s * s + q * q))
    cos = np.where(inv_h > 0, s * inv_h, 1.0)
    return cos, -q * inv_h


def _safe_inverse(a: np.ndarray) -> np.ndarray:
    return np.divide(1.0, a, out=np.zeros(a.shape), where=a > 0)
