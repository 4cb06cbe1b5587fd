"""Placing child parts on their parents by rigid Procrustes on the band they share.

Private module of the stitching (step 1 of :mod:`sklmotion.reconstruct.stitching`, which
re-exports :func:`band_alignments` and :func:`align_children`).
"""

from __future__ import annotations

import numpy as np

from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.segmentation import Segmentation

__all__ = ["band_alignments", "align_children"]


# --------------------------------------------------------------------------- part placement
def _positions_in(part_vertices: np.ndarray, global_ids: np.ndarray) -> np.ndarray:
    """Indices into a part's (sorted) vertex list of the given global vertex ids."""
    return np.searchsorted(part_vertices, global_ids)


def band_alignments(parts: dict, seg: Segmentation) -> dict:
    """Rigid maps that put every child on its parent by Procrustes on their shared band.

    Parents are placed before their children (the root stays where it is), so a chain
    of parts is placed along the tree: each child's band is aligned onto its parent's
    band as that parent is placed.

    Parameters
    ----------
    parts : dict
        Part name -> ndarray ``(n_frames, n_part_vertices, 3)`` in ``seg.parts`` order.
    seg : Segmentation

    Returns
    -------
    dict
        Child name -> ``(R, t, residual)``: the map ``x -> R x + t`` from the child's
        coordinates to the root's, ``(n_frames, 3, 3)`` and ``(n_frames, 3)``, and the
        RMS distance left between the aligned bands per frame ``(n_frames,)``.
    """
    n = next(iter(parts.values())).shape[0]
    placed = {seg.root: (np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)))}
    out = {}
    for child in seg.names:
        par = seg.parents[child]
        if par is None:
            continue
        band = seg.bands[child]
        src = parts[child][:, _positions_in(seg.parts[child], band)]
        dst = apply_rigid(parts[par][:, _positions_in(seg.parts[par], band)], *placed[par])
        R, t = rigid_align(src, dst)
        placed[child] = (R, t)
        residual = np.sqrt(np.mean(np.sum((apply_rigid(src, R, t) - dst) ** 2, axis=-1),
                                   axis=1))
        out[child] = (R, t, residual)
    return out


def align_children(parts: dict, seg: Segmentation) -> dict:
    """Place every child on its parent by rigid Procrustes on their shared band
    (:func:`band_alignments`).

    Returns
    -------
    dict
        The same parts, children moved.
    """
    placed = dict(parts)
    for child, (R, t, _) in band_alignments(parts, seg).items():
        placed[child] = apply_rigid(parts[child], R, t)
    return placed
