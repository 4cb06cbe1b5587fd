"""Where a :class:`~sklmotion.transfer.MotionTransfer` puts the target subject in the world.

:func:`world_placement` is the placement ``MotionTransfer.fit`` fits (a
:class:`~sklmotion.placement.GroundedPlacement` with the model's ``up_axis`` and
``floor``, the floor brought from the captures' units to the model's, or None for the
paper's integrated displacements); :func:`lock_target_feet` holds the target's standing
feet after the placement by bending the legs that carry them
(``MotionTransfer(foot_lock=True)``), with the legs' weights :func:`target_leg_weights`
computes at fit; :func:`limb_joints` gives the placement the
limbs' joint centres (its ``"hips"`` root point). Private module, used by :mod:`sklmotion.transfer`.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import clone

from sklmotion.placement import GroundedPlacement, leg_weights, lock_feet
from sklmotion.procrustes import rigid_align

__all__ = ["world_placement", "target_leg_weights", "lock_target_feet", "limb_joints"]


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
        share = {c: int(np.isin(foot, seg.parts[c]).sum()) for c in limbs}
        limb = max(share, key=share.get) if share else None
        if limb is None or 2 * share[limb] < len(foot):
            continue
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
    the subject's ``reference`` coordinates; empty without joint-centred placements."""
    seg = parts.segmentation_
    centres = getattr(parts, "joint_centres_", None) or {}
    if not centres:
        return []
    R, t = rigid_align(parts.references_[seg.root], reference[seg.parts[seg.root]])
    return [(seg.parts[c], R @ centres[c][1] + t) for c in seg.children(seg.root)
            if c in centres]
