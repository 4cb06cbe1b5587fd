"""The training data of a :class:`~sklmotion.transfer.MotionTransfer`: each subject's
features and the dense pairs' targets.

:func:`fit_subject_encoders` fits one subject's rigid encoder and part PCA on its
training frames, :func:`fit_densifier` the DTW densification of the training pairs.
:func:`training_targets` turns the dense pairs of ``DTWDensifier`` into what the
regressor learns: the target's rigid displacement re-expressed per source frame (the
class's Notes say why), and with ``child_placement="joint"`` each limb placement as a
correction of copying the source limb. Private module, used by :mod:`sklmotion.transfer`.
"""

from __future__ import annotations

import warnings

import numpy as np

from sklmotion._mesh import mesh_edges
from sklmotion._warnings import user_stacklevel
from sklmotion.densify import DTWDensifier
from sklmotion.limbs import apply_limb_priors, fit_limb_priors
from sklmotion.mirror import SYMMETRY_TOLERANCE, mirror_map, symmetric_frame
from sklmotion.parts import BodyPartPCA
from sklmotion.rigid import RigidDisplacementEncoder, rigid_displacements
from sklmotion.sequence import stack_sequences

__all__ = ["fit_subject_encoders", "fit_densifier", "training_mirrors", "training_targets"]

# a rest pose of the captures' mesh: its edge lengths over a captured frame's spread
# 1.2-1.3-fold (10-90%) on synthetic and realistic subjects, 10-50-fold in another order
_REST_EDGE_SPREAD = 2.0


def fit_subject_encoders(sequences, segmentation, **parts_params) -> tuple:
    """``(X, lengths, rigid, Z, parts)`` of one subject's training ``sequences``: their
    stacked vertices, frames per motion, the fitted
    :class:`~sklmotion.rigid.RigidDisplacementEncoder`, its output and the
    :class:`~sklmotion.parts.BodyPartPCA` (``parts_params``) fitted on it. What
    :class:`~sklmotion.transfer.MotionTransfer` and
    :func:`sklmotion.evaluation.encode_subject` fit for each subject."""
    X, lengths = stack_sequences(sequences)
    rigid = RigidDisplacementEncoder().fit(X, sequence_lengths=lengths)
    Z = rigid.transform(X, sequence_lengths=lengths)
    parts = BodyPartPCA(segmentation=segmentation, **parts_params).fit(Z)
    return X, lengths, rigid, Z, parts


def fit_densifier(model, Zs, Zt, source_lengths, target_lengths, keyposes) -> DTWDensifier:
    """The :class:`~sklmotion.densify.DTWDensifier` of a MotionTransfer being fitted (its
    part PCAs fitted; ``Zs``, ``Zt`` the rigid encoders' outputs of the two subjects'
    stacked training frames, ``*_lengths`` their frames per motion), fitted on the
    training pairs and their ``keyposes``."""
    Fs = np.split(model.source_parts_.transform(Zs), np.cumsum(source_lengths)[:-1])
    Ft = np.split(model.target_parts_.transform(Zt), np.cumsum(target_lengths)[:-1])
    return DTWDensifier(
        max_run=model.max_run, source_blocks=model.source_parts_.blocks_,
        target_blocks=model.target_parts_.blocks_,
        keypose_tolerance=model.keypose_tolerance,
    ).fit(list(zip(Fs, Ft, keyposes, strict=True)))


def training_mirrors(model, src, tgt, seg_s, seg_t, source_rest, target_rest):
    """``(maps, poses)`` for a MotionTransfer being fitted (its unit scales set; ``src``,
    ``tgt`` its training motions in model units, ``seg_s``, ``seg_t`` their
    segmentations): ``maps`` the (source, target) MirrorMaps it mirrors its training
    pairs with, or None; ``poses`` (its ``mirror_poses_``) what each map was found on.

    The maps are found on the rest poses given, or, without them, on each subject's
    training frame nearest its mirror image (:func:`~sklmotion.mirror.symmetric_frame`).
    ``maps`` is None with ``mirror=False``, and with ``"auto"`` in the whole-body mode,
    or when a pose is too far from symmetric (a warning for a rest pose given; an error
    with ``mirror=True``)."""
    if model.mirror is False:
        return None, {}
    if (source_rest is None) != (target_rest is None):
        raise ValueError("give source_rest and target_rest both, or neither")
    if model.mirror == "auto" and len(seg_s.names) == 1:
        return None, {}  # whole-body mode: one PCA of every pose and its mirror image lost more
    maps, poses = [], {}
    for who, rest, seqs, seg in (("source", source_rest, src, seg_s),
                                 ("target", target_rest, tgt, seg_t)):
        if rest is None:
            k, f, _ = symmetric_frame(seqs, seg)
            V = seqs[k].vertices[f]
            poses[who] = {"sequence": k, "frame": f}
        else:
            V = np.asarray(rest, dtype=float)
            if V.shape != (seqs[0].n_vertices, 3) or not np.isfinite(V).all():
                raise ValueError(f"{who}_rest must be the {who} mesh's {seqs[0].n_vertices} "
                                 f"finite vertices, shape ({seqs[0].n_vertices}, 3); got "
                                 f"shape {V.shape}")
            _check_same_mesh(V, seqs[0], who)
            V = V * getattr(model, f"{who}_unit_scale_")
            poses[who] = {"sequence": None, "frame": None}
        size = float(np.ptp(V, axis=0).max())
        try:
            found = mirror_map(V, seqs[0].faces, seg, random_state=0)
            poses[who]["asymmetry"] = found.residual / size
            problem = None if found.residual <= SYMMETRY_TOLERANCE * size else (
                f"its mirror image is {found.residual / size:.1%} of its size away from "
                f"it (RMS; at most {SYMMETRY_TOLERANCE:.0%})")
        except ValueError as exc:
            poses[who]["asymmetry"] = float("inf")
            problem = str(exc)
        if problem is not None:
            if rest is None:
                if model.mirror is True:
                    raise ValueError(
                        f"mirror=True: no training frame of the {who} is a symmetric pose "
                        f"(the nearest, frame {poses[who]['frame']} of training motion "
                        f"{poses[who]['sequence']}: {problem}); pass source_rest and "
                        "target_rest to fit, each subject's mesh in a rest pose")
                return None, poses  # captures without a symmetric moment: nothing to say
            message = f"{who}_rest is not a symmetric pose: {problem}"
            if model.mirror is True:
                raise ValueError(message)
            warnings.warn(f"{message}; the training pairs are not mirrored", UserWarning,
                          stacklevel=user_stacklevel())
            return None, poses
        maps.append(found)
    return tuple(maps), poses


def _check_same_mesh(rest: np.ndarray, first, who: str) -> None:
    """Refuse a rest pose whose edges are not, up to one scale, about as long as the
    first training frame's (another vertex order gives lengths of every size)."""
    edges = mesh_edges(first.faces)[0]
    a, b = edges[:, 0], edges[:, 1]
    captured = np.linalg.norm(first.vertices[0][a] - first.vertices[0][b], axis=1)
    ratio = np.linalg.norm(rest[a] - rest[b], axis=1) / np.maximum(captured, 1e-300)
    low, high = np.quantile(ratio, [0.1, 0.9])
    if not high <= _REST_EDGE_SPREAD * low:
        raise ValueError(
            f"{who}_rest does not look like the {who} mesh in another pose: the lengths of "
            f"its edges over those of the first training frame {first.name!r} spread "
            f"{high / max(low, 1e-300):.3g}-fold (10-90%; a pose of the same mesh: about "
            f"1.3-fold); is its vertex order the captures'?")


def training_targets(model, dense, Xs, Xt, source_lengths, target_lengths,
                     n_motions: int | None = None) -> dict:
    """What a MotionTransfer being fitted learns from its dense training pairs.

    ``model`` has its rigid encoders and part PCAs fitted; ``dense`` is its densifier's
    ``dense_``; ``Xs``, ``Xt`` the two subjects' stacked training frames and
    ``source_lengths``, ``target_lengths`` their frames per motion.

    Returns a dict:

    - ``"Y"``: the regressor's targets, ``dense.Y`` with the rigid block replaced by the
      target's displacement between the target frames mapped to consecutive source
      frames, and (``child_placement="joint"``) the limb placements as corrections of
      ``"limb_priors"``;
    - ``"limb_priors"``: :func:`sklmotion.limbs.fit_limb_priors`, or None;
    - ``"start_offset"``: the target's mean offset from the source at the start of the
      training motions (the first ``n_motions``: the captured ones, not their mirror
      images), in the source's body frame;
    - ``"source_rows"``, ``"target_rows"``: the stacked frame of each dense pair.
    """
    R_t, T_t = model.target_rigid_.placements(Xt)
    R_s, T_s = model.source_rigid_.placements(Xs)
    first_s = np.cumsum(source_lengths) - source_lengths
    first_t = np.cumsum(target_lengths) - target_lengths
    starts_s, starts_t = first_s[:n_motions], first_t[:n_motions]
    start_offset = np.einsum("kba,kb->ka", R_s[starts_s],
                             T_t[starts_t] - T_s[starts_s]).mean(axis=0)
    target_rows = first_t[dense.pair] + dense.target_frame
    rows_per_pair = np.bincount(dense.pair, minlength=len(source_lengths))
    Y = dense.Y.copy()
    Y[:, model.target_parts_.blocks_["rigid"]] = rigid_displacements(
        R_t[target_rows], T_t[target_rows], rows_per_pair[rows_per_pair > 0])
    priors = None
    if model.target_parts_.child_placement == "joint":
        # the copy itself: rotations copied, joint offsets from their mean (a linear map
        # or copied, size-scaled offsets measured worse on the synthetic set)
        priors = fit_limb_priors(dense.X, Y, model.source_parts_.blocks_,
                                 model.target_parts_.blocks_, offset_scale=0.0,
                                 regularization=None)
        Y = apply_limb_priors(dense.X, Y, priors, -1.0)
    return {"Y": Y, "limb_priors": priors, "start_offset": start_offset,
            "source_rows": first_s[dense.pair] + dense.source_frame,
            "target_rows": target_rows}
