"""Checks of what users give :class:`~sklmotion.transfer.MotionTransfer`.

Private module: what ``fit`` is given (:func:`check_training_input`: the training motions
of each subject, MeshSequences of at least two finite frames each on one mesh topology,
in pairs with their keyposes, or the motion pairs of ``X``; the segmentations), the
motions to transfer (:func:`check_source_motion`) and the frame maps ``score`` compares
with (:func:`check_frame_map`); each error names the argument, the sequence and the
frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sklmotion._units import check_source_size
from sklmotion.fingerprint import mesh_fingerprint
from sklmotion.segmentation import Segmentation
from sklmotion.sequence import MeshSequence

__all__ = ["check_finite_sequence", "check_subject_sequences", "unpack_pairs",
           "check_segmentation", "check_training_input", "check_source_motion",
           "check_frame_map"]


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


def check_training_input(source_sequences, target_sequences, keyposes, source_segmentation,
                         target_segmentation) -> tuple:
    """``(source motions, target motions, keyposes, source segmentation, target
    segmentation)`` of ``MotionTransfer.fit``'s arguments, checked: the motions as given
    (in the captures' units), a segmentation None for both the whole body. With
    ``target_sequences`` and ``keyposes`` None, ``source_sequences`` holds motion pairs."""
    if target_sequences is None and keyposes is None:
        pairs = unpack_pairs(source_sequences)
        source_sequences, target_sequences, keyposes = ([p[i] for p in pairs]
                                                        for i in range(3))
    elif target_sequences is None or keyposes is None:
        raise TypeError("give target_sequences and keyposes, or neither (source_sequences "
                        "then holds motion pairs)")
    src = check_subject_sequences(source_sequences, "source")
    tgt = check_subject_sequences(target_sequences, "target")
    if len(src) != len(tgt):
        raise ValueError(f"{len(src)} source and {len(tgt)} target training motions: "
                         "give them in matching pairs")
    keys = list(keyposes)
    if len(keys) != len(src):
        raise ValueError(f"keyposes has {len(keys)} entries for {len(src)} training pairs")
    if (source_segmentation is None) != (target_segmentation is None):
        raise ValueError("give a segmentation for both subjects or for neither "
                         "(whole-body mode)")
    seg_s = check_segmentation(source_segmentation, src[0], "source")
    seg_t = check_segmentation(target_segmentation, tgt[0], "target")
    if set(seg_s.names) != set(seg_t.names):
        raise ValueError(f"the subjects' parts differ: {seg_s.names} vs {seg_t.names}; "
                         "parts are matched by name")
    return src, tgt, keys, seg_s, seg_t


def check_source_motion(model, sequence) -> None:
    """Refuse a motion the fitted MotionTransfer ``model`` cannot transfer: not a
    MeshSequence, not on the source mesh it was trained on, not finite, or in other units
    than its training source's."""
    if not isinstance(sequence, MeshSequence):
        raise TypeError(f"sequence must be a MeshSequence; got {type(sequence).__name__}")
    if sequence.n_vertices != model.n_source_vertices_:
        raise ValueError(
            f"sequence {sequence.name!r} has {sequence.n_vertices} vertices; the source "
            f"subject this model was trained on has {model.n_source_vertices_}")
    fingerprint = getattr(model, "source_fingerprint_", None)  # None: older model file
    if fingerprint is not None:
        diffs = fingerprint.differences(
            mesh_fingerprint(sequence.faces, sequence.n_vertices),
            this="the source mesh the model was trained on", that="this sequence")
        if diffs:
            raise ValueError(f"sequence {sequence.name!r} is not on the source mesh this "
                             f"model was trained on: {'; '.join(diffs)}")
    check_finite_sequence(sequence, "sequence")
    check_source_size(model, sequence, f"sequence {sequence.name!r}")


def check_frame_map(frame_map, source: MeshSequence, target: MeshSequence,
                    where: str) -> np.ndarray:
    """The frame map of a motion pair (``where`` names it) as an array: one frame of
    ``target`` per frame of ``source``."""
    frame_map = np.asarray(frame_map)
    if frame_map.shape != (source.n_frames,) or not np.issubdtype(frame_map.dtype,
                                                                  np.integer) \
            or frame_map.min() < 0 or frame_map.max() >= target.n_frames:
        raise ValueError(f"{where}: the frame map must hold one target frame in "
                         f"[0, {target.n_frames}) per source frame "
                         f"({source.n_frames}); got shape {frame_map.shape}")
    return frame_map
