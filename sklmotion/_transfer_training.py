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

import numpy as np

from sklmotion.densify import DTWDensifier
from sklmotion.limbs import apply_limb_priors, fit_limb_priors
from sklmotion.parts import BodyPartPCA
from sklmotion.rigid import RigidDisplacementEncoder, rigid_displacements
from sklmotion.sequence import stack_sequences

__all__ = ["fit_subject_encoders", "fit_densifier", "training_targets"]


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


def training_targets(model, dense, Xs, Xt, source_lengths, target_lengths) -> dict:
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
      training motions, in the source's body frame;
    - ``"source_rows"``, ``"target_rows"``: the stacked frame of each dense pair.
    """
    R_t, T_t = model.target_rigid_.placements(Xt)
    R_s, T_s = model.source_rigid_.placements(Xs)
    first_s = np.cumsum(source_lengths) - source_lengths
    first_t = np.cumsum(target_lengths) - target_lengths
    start_offset = np.einsum("kba,kb->ka", R_s[first_s],
                             T_t[first_t] - T_s[first_s]).mean(axis=0)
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
