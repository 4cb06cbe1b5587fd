"""Where a :class:`~sklmotion.transfer.MotionTransfer` puts the target subject in the world.

:func:`world_placement` is the placement ``MotionTransfer.fit`` fits (a
:class:`~sklmotion.placement.GroundedPlacement` with the model's ``up_axis`` and
``floor``, the floor brought from the captures' units to the model's, or None for the
paper's integrated displacements); :func:`lock_target_feet` holds the target's standing
feet after the placement by bending the legs that carry them
(``MotionTransfer(foot_lock=True)``). Private module, used by :mod:`sklmotion.transfer`.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import clone

from sklmotion.placement import GroundedPlacement, leg_weights, lock_feet

__all__ = ["world_placement", "lock_target_feet"]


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


def lock_target_feet(model, placed: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """:func:`~sklmotion.placement.lock_feet` on the target's legs: each foot moves the
    limb that holds most of its vertices, from that limb's joint band down (a foot
    not mostly on one limb, e.g. without a segmentation, is left as placed).

    ``model`` is a fitted MotionTransfer with a grounded placement; ``placed`` its
    placed target frames in model units, ``contacts`` the placement's contact flags.
    """
    gp, seg = model.placement_, model.target_parts_.segmentation_
    ref = model.target_rigid_.reference_
    limbs = [c for c in seg.names if seg.parents[c] is not None]
    feet, legs, kept = [], [], []
    for k, foot in enumerate(gp.target_feet_):
        share = {c: int(np.isin(foot, seg.parts[c]).sum()) for c in limbs}
        limb = max(share, key=share.get) if share else None
        if limb is None or 2 * share[limb] < len(foot):
            continue
        hip = ref[seg.bands[limb]].mean(axis=0)
        feet.append(foot)
        legs.append((seg.parts[limb], leg_weights(ref, seg.parts[limb], foot, hip)))
        kept.append(k)
    if not feet:
        return placed
    return lock_feet(placed, feet, legs, contacts[:, kept], gp.target_up_,
                     gp.contact_fraction * gp.target_height_)
