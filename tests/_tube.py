"""A closed tube mesh (cylinder with two pole caps) whose rings serve as part loops.

Vertex 0 is the bottom pole, ring ``k`` (``k = 0 .. n_rings - 1`` from bottom to top) is
vertices ``1 + k * n_around + j``, the last vertex is the top pole. Rings of latitude are
closed, simple loops along mesh edges, so parts of a chain or a root with two ends can be
cut with :func:`sklmotion.segmentation.segment_from_curves`.
"""

from __future__ import annotations

import numpy as np

from sklmotion.segmentation import segment_from_curves


def tube_mesh(n_rings: int = 12, n_around: int = 8, length: float = 3.0,
              radius: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    angle = 2 * np.pi * np.arange(n_around) / n_around
    z = np.linspace(-length / 2, length / 2, n_rings)
    ring_xyz = np.stack([np.broadcast_to(radius * np.cos(angle), (n_rings, n_around)),
                         np.broadcast_to(radius * np.sin(angle), (n_rings, n_around)),
                         np.broadcast_to(z[:, None], (n_rings, n_around))], axis=-1)
    cap = length / 2 + radius
    vertices = np.vstack([[0.0, 0.0, -cap], ring_xyz.reshape(-1, 3), [0.0, 0.0, cap]])
    top = len(vertices) - 1
    j = np.arange(n_around)
    jn = (j + 1) % n_around
    faces = [np.stack([np.zeros(n_around, int), ring(0, n_around)[jn],
                       ring(0, n_around)[j]], axis=1)]
    for k in range(n_rings - 1):
        a, b = ring(k, n_around), ring(k + 1, n_around)
        faces.append(np.stack([a[j], a[jn], b[jn]], axis=1))
        faces.append(np.stack([a[j], b[jn], b[j]], axis=1))
    last = ring(n_rings - 1, n_around)
    faces.append(np.stack([last[j], last[jn], np.full(n_around, top)], axis=1))
    return vertices, np.vstack(faces).astype(np.int64)


def ring(k: int, n_around: int = 8) -> np.ndarray:
    return 1 + k * n_around + np.arange(n_around)


THREE_PARTS = {"torso": None, "top": "torso", "bottom": "torso"}


def three_part_curves(n_rings: int = 12, n_around: int = 8) -> dict:
    """Root in the middle, one child at each end; bands two ring-steps wide."""
    return {"top": (ring(n_rings - 4, n_around), ring(n_rings - 2, n_around)),
            "bottom": (ring(3, n_around), ring(1, n_around))}


def three_part_tube(n_rings: int = 12, n_around: int = 8, length: float = 3.0):
    vertices, faces = tube_mesh(n_rings, n_around, length)
    seg = segment_from_curves(len(vertices), faces, THREE_PARTS,
                              three_part_curves(n_rings, n_around))
    return vertices, faces, seg


def bend_sequence(vertices: np.ndarray, n_frames: int, random_state: int = 0,
                  noise: float = 0.01) -> np.ndarray:
    """Frames of the tube bending at both ends plus smooth random non-rigid wobble."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(random_state)
    z = vertices[:, 2]
    zmax = np.abs(z).max()
    out = np.empty((n_frames, len(vertices), 3))
    for i in range(n_frames):
        v = vertices.copy()
        for sign in (1.0, -1.0):
            pivot = np.array([0.0, 0.0, sign * 0.45 * zmax])
            w = 1 / (1 + np.exp(-(sign * z - 0.45 * zmax) * 12))[:, None]
            R = Rotation.from_rotvec(rng.normal(scale=0.4, size=3)).as_matrix()
            v = (1 - w) * v + w * ((v - pivot) @ R.T + pivot)
        modes = rng.normal(scale=noise, size=(4, 3))
        basis = np.stack([np.sin(z), np.cos(2 * z), z, np.sin(3 * z)], axis=1)
        out[i] = v + basis @ modes
    return out


def bend_ends(vertices: np.ndarray, angle_low: float, angle_high: float,
              axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    """Bend both ends of a z-aligned tube smoothly about ``axis`` (limb-like, non-rigid).

    Beyond ``|z| = 0.2`` the rotation angle ramps up linearly to ``angle_*`` at
    ``|z| = 0.8``, about a pivot on the axis at ``z = ±0.2``.
    """
    from scipy.spatial.transform import Rotation

    out = vertices.copy()
    for sign, angle in ((1, angle_high), (-1, angle_low)):
        z = sign * vertices[:, 2]
        w = np.clip((z - 0.2) / 0.6, 0, 1) * angle
        pivot = np.array([0, 0, sign * 0.2])
        R = Rotation.from_rotvec(np.outer(w, axis)).as_matrix()
        sel = z > 0.2
        out[sel] = np.einsum("nab,nb->na", R[sel], vertices[sel] - pivot) + pivot
    return out
