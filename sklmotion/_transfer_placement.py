"""Where a :class:`~sklmotion.transfer.MotionTransfer` puts the target subject in the world.

:func:`world_placement` is the placement ``MotionTransfer.fit`` fits
(:func:`fit_world_placement`: a :class:`~sklmotion.placement.GroundedPlacement` with the
model's ``up_axis`` and ``floor``, the floor brought from the captures' units to the
model's, or None for the paper's integrated displacements); :func:`limb_joints` gives it
the limbs' joint centres (its ``"hips"`` root point), and :func:`target_leg_weights`
the legs the foot lock bends (``target_leg_weights_``). At transfer,
:func:`placed_target` puts the predicted parts together and places them
(:func:`grounded_placed` places any target shapes the same way), and
:func:`lock_target_feet` holds the target's standing feet by bending the legs that carry
them (``MotionTransfer(foot_lock=True)``). Private module, used by :mod:`sklmotion.transfer`
and the error budget.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import clone

from sklmotion._ground import holding_limb
from sklmotion.placement import GroundedPlacement, leg_weights, lock_feet
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.sequence import MeshSequence

__all__ = ["world_placement", "fit_world_placement", "placed_target", "grounded_placed",
           "target_leg_weights", "lock_target_feet", "limb_joints"]


def world_placement(model) -> GroundedPlacement | None:
    """The unfitted placement of ``model`` (a MotionTransfer whose unit scales are set),
    lengths in model units; None with ``placement="integrated"``."""
    if model.placement == "integrated":
        return None
    placer = GroundedPlacement() if model.placement == "grounded" else \
        clone(model.placement)
    placer.set_params(**{k: v for k, v in (("up_axis", model.up_axis),
                                           ("floor", model.floor)) if v is not None})
    if placer.floor is not None:  # given in the captures' units
        floors = placer.floor if isinstance(placer.floor, tuple | list) \
            else (placer.floor,) * 2
        if len(floors) == 2:
            placer.set_params(floor=(floors[0] * model.source_unit_scale_,
                                     floors[1] * model.target_unit_scale_))
    return placer


def fit_world_placement(model, Xs, Xt, src, tgt, seg_s, seg_t, source_rows, target_rows,
                        groups) -> GroundedPlacement | None:
    """``model.placement_``: :func:`world_placement` fitted on the training frames
    ``Xs``, ``Xt`` (the stacked motions ``src``, ``tgt`` of each subject, segmented by
    ``seg_s``, ``seg_t``; model units), the dense pairs' rows of each subject in them and
    their training pair; None with ``placement="integrated"``.

    ``model`` is a MotionTransfer being fitted (its unit scales, rigid and part encoders
    set).
    """
    placer = world_placement(model)
    if placer is None:
        return None
    return placer.fit(
        Xs.reshape(len(Xs), -1, 3), Xt.reshape(len(Xt), -1, 3),
        source_faces=src[0].faces, target_faces=tgt[0].faces,
        source_reference=model.source_rigid_.reference_,
        target_reference=model.target_rigid_.reference_,
        source_rows=source_rows, target_rows=target_rows,
        groups=groups, fps=[s.fps for s in src],
        source_root=seg_s.parts[seg_s.root], target_root=seg_t.parts[seg_t.root],
        source_attachments=[seg_s.bands[c] for c in seg_s.children(seg_s.root)],
        target_attachments=[seg_t.bands[c] for c in seg_t.children(seg_t.root)],
        source_joints=limb_joints(model.source_parts_, model.source_rigid_.reference_),
        target_joints=limb_joints(model.target_parts_, model.target_rigid_.reference_))


def placed_target(model, sequence, reconstructor, parts, Y, initial_rotation,
                  initial_translation) -> MeshSequence:
    """The target's predicted ``parts`` (features ``Y``) of the source motion ``sequence``
    put together by ``reconstructor`` and placed in the world, in model units: by the
    fitted grounded placement (its contact flags in ``metadata["contacts"]``, the feet
    locked with ``foot_lock``), or with ``placement="integrated"`` by integrating the
    regressed rigid displacements from the initial placement (default: the source's
    first, shifted by ``start_offset_``).

    ``model`` is a fitted MotionTransfer, ``sequence`` in model units.
    """
    if model.placement_ is None:
        if initial_rotation is None or initial_translation is None:
            R0, T0 = model.source_rigid_.initial_placements(sequence.to_X())
            initial_rotation = R0[0] if initial_rotation is None else initial_rotation
            if initial_translation is None:
                initial_translation = T0[0] + R0[0] @ model.start_offset_
        return reconstructor.reconstruct(
            parts, rigid=Y[:, model.target_parts_.blocks_["rigid"]],
            initial_rotation=initial_rotation, initial_translation=initial_translation,
            as_sequence=True, fps=sequence.fps)
    placed, contacts = grounded_placed(model, sequence, reconstructor.reconstruct(parts),
                                       initial_rotation, initial_translation)
    out = MeshSequence(placed, model.target_faces_, fps=sequence.fps)
    out.metadata["contacts"] = contacts
    return out


def grounded_placed(model, sequence, aligned, initial_rotation=None,
                    initial_translation=None) -> tuple[np.ndarray, np.ndarray]:
    """The target shapes ``aligned`` (one per frame of the source motion ``sequence``,
    in the target's reference frame) placed in the world by the fitted grounded
    placement, feet locked with ``foot_lock``, and the source contacts they were
    planted on.

    ``model`` is a fitted MotionTransfer with ``placement_`` set; everything in model
    units.
    """
    R, T, contacts = model.placement_.place(
        sequence.vertices, aligned, sequence.fps, initial_rotation, initial_translation)
    placed = apply_rigid(aligned, R, T)
    if getattr(model, "foot_lock", False):
        placed = lock_target_feet(model, placed, contacts)
    return placed, contacts


def target_leg_weights(model) -> list:
    """``model.target_leg_weights_``: per target foot the foot lock holds, its index in
    ``placement_.target_feet_``, the vertices of the limb that holds most of its
    vertices and how much each follows the foot
    (:func:`~sklmotion.placement.leg_weights`, from that limb's joint band down). A foot
    not mostly on one limb (e.g. without a segmentation) is left out.

    ``model`` is a MotionTransfer whose target encoders and grounded placement are fitted.
    """
    gp, seg = model.placement_, model.target_parts_.segmentation_
    ref = model.target_rigid_.reference_
    limbs = [c for c in seg.names if seg.parents[c] is not None]
    legs = []
    for k, foot in enumerate(gp.target_feet_):
        held = holding_limb(foot, [seg.parts[c] for c in limbs])
        if held is None:
            continue
        limb = limbs[held]
        hip = ref[seg.bands[limb]].mean(axis=0)
        legs.append((k, seg.parts[limb], leg_weights(ref, seg.parts[limb], foot, hip)))
    return legs


def lock_target_feet(model, placed: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """:func:`~sklmotion.placement.lock_feet` on the target's legs: each foot of
    ``model.target_leg_weights_`` moves its limb with those weights.

    ``model`` is a fitted MotionTransfer with a grounded placement; ``placed`` its
    placed target frames in model units, ``contacts`` the placement's contact flags.
    """
    gp = model.placement_
    legs = getattr(model, "target_leg_weights_", None)
    if legs is None:  # a model saved before target_leg_weights_: the same, computed now
        legs = target_leg_weights(model)
    if not legs:
        return placed
    kept = [k for k, _, _ in legs]
    return lock_feet(placed, [gp.target_feet_[k] for k in kept],
                     [(leg, w) for _, leg, w in legs], contacts[:, kept], gp.target_up_,
                     gp.contact_fraction * gp.target_height_)


def limb_joints(parts, reference: np.ndarray) -> list:
    """Each limb attached to the root part of a fitted
    :class:`~sklmotion.parts.BodyPartPCA` with its joint centre as the root part carries it
    (``parts.joint_centres_``, in the root part's own reference coordinates), moved into
    the subject's ``reference`` coordinates; empty without joint-centred placements.

    A limb's vertices are those of its part and of every part below it (a thigh with its
    shin and foot), so that the hips are found (the joints of the limbs that hold the
    feet) however finely the legs are segmented."""
    seg = parts.segmentation_
    centres = getattr(parts, "joint_centres_", None) or {}
    if not centres:
        return []

    def below(name):  # the part and every part under it
        return [seg.parts[name], *(v for c in seg.children(name) for v in below(c))]

    R, t = rigid_align(parts.references_[seg.root], reference[seg.parts[seg.root]])
    return [(np.unique(np.concatenate(below(c))), R @ centres[c][1] + t)
            for c in seg.children(seg.root) if c in centres]
