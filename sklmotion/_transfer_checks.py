"""Checks of what users give :class:`~sklmotion.transfer.MotionTransfer`.

Private module: the training motions of a subject (MeshSequences, at least two finite
frames each, one mesh topology), the motion pairs of ``X`` for ``fit_pairs`` and
``score``, and the segmentations; each error names the argument, the sequence and the
frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sklmotion.fingerprint import mesh_fingerprint
from sklmotion.segmentation import Segmentation
from sklmotion.sequence import MeshSequence

__all__ = ["check_finite_sequence", "check_subject_sequences", "unpack_pairs",
           "check_segmentation"]


def check_finite_sequence(seq: MeshSequence, where: str) -> None:
    bad = ~np.isfinite(seq.vertices)
    if bad.any():
        frame, vertex = (int(k) for k in np.argwhere(bad.any(axis=-1))[0])
        raise ValueError(f"{where} ({seq.name!r}), frame {frame}: vertex {vertex} is not "
                         "finite (NaN or inf)")


def check_subject_sequences(sequences, role: str) -> list[MeshSequence]:
    if isinstance(sequences, MeshSequence) or not isinstance(sequences, Sequence):
        raise TypeError(f"{role}_sequences must be a list of MeshSequence objects")
    if len(sequences) < 1:
        raise ValueError(f"{role}_sequences is empty: give at least one training motion")
    seqs = list(sequences)
    for k, s in enumerate(seqs):
        if not isinstance(s, MeshSequence):
            raise TypeError(f"{role}_sequences[{k}] is a {type(s).__name__}, not a MeshSequence")
        if s.n_frames < 2:
            raise ValueError(f"{role}_sequences[{k}] ({s.name!r}) has {s.n_frames} frame; "
                             "a training motion needs at least 2")
        check_finite_sequence(s, f"{role}_sequences[{k}]")
    first = seqs[0]
    first_fp = mesh_fingerprint(first.faces, first.n_vertices)
    for k, s in enumerate(seqs[1:], start=1):
        if s.n_vertices == first.n_vertices and np.array_equal(s.faces, first.faces):
            continue
        # the same triangles listed in another order, rotated or flipped are the same mesh
        diffs = first_fp.differences(mesh_fingerprint(s.faces, s.n_vertices),
                                     this=f"{role}_sequences[0]", that="this one")
        if diffs:
            raise ValueError(
                f"{role}_sequences[{k}] ({s.name!r}) does not share the mesh topology of "
                f"{role}_sequences[0] ({first.name!r}): {'; '.join(diffs)}. All motions of "
                "one subject must use one temporally consistent mesh.")
    return seqs


def _pair_fields(item, k: int, need_truth: bool):
    """(source, target, keyposes, frame_map) of one motion-pair item of X."""
    if all(hasattr(item, a) for a in ("source", "target", "keyposes")):
        fields = (item.source, item.target, item.keyposes, getattr(item, "correspondence", None))
    elif isinstance(item, tuple | list) and len(item) in (3, 4):
        fields = (*item, None)[:4]
    else:
        raise TypeError(f"X[{k}] must be a motion pair: an object with source, target, "
                        "keyposes (and correspondence) attributes such as "
                        "sklmotion.datasets.MotionPair, or a (source, target, keyposes[, "
                        f"frame_map]) tuple; got {type(item).__name__}")
    if need_truth and fields[3] is None:
        raise ValueError(f"X[{k}] has no frame map (correspondence): score needs, for each "
                         "source frame, the target frame that performs it")
    return fields


def unpack_pairs(X, need_truth: bool = False) -> list[tuple]:
    if isinstance(X, MeshSequence) or not isinstance(X, Sequence | np.ndarray):
        raise TypeError("X must be a list of motion pairs (see MotionTransfer)")
    return [_pair_fields(item, k, need_truth) for k, item in enumerate(X)]


def check_segmentation(seg, seq: MeshSequence, role: str) -> Segmentation:
    if seg is None:
        return Segmentation.whole_body(seq.n_vertices, seq.faces)
    if not isinstance(seg, Segmentation):
        raise TypeError(f"{role}_segmentation must be a Segmentation or None")
    if seg.n_vertices != seq.n_vertices:
        raise ValueError(f"{role}_segmentation is for {seg.n_vertices} vertices but the "
                         f"{role} meshes have {seq.n_vertices}")
    return seg
