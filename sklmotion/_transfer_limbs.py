"""The limb placements of a :class:`~sklmotion.transfer.MotionTransfer` with
``child_placement="joint"``.

``MotionTransfer.fit`` learns each limb's placement block as a correction of copying the
source limb (:func:`sklmotion.limbs.fit_limb_priors`); :func:`fit_transfer_band_weights`
then chooses, on training motions held out one at a time, how far each limb is pulled
toward the placement its predicted band implies (``limb_band_weights_``). At transfer,
:func:`limb_placements` turns the regressed corrections back into placements: shrunk
where the posterior is wide, the copy added back, pulled toward the band estimate (less
where the regression is surer than on the held-out motions), and (``limb_offset="band"``)
each limb's offset set where its predicted band lies on its parent's.
Private module, used by :mod:`sklmotion.transfer`.
"""

from __future__ import annotations

import numpy as np

from sklmotion._joint_features import PLACEMENT_PREFIX
from sklmotion.limbs import (
    apply_band_weights,
    apply_limb_priors,
    band_offsets,
    fit_limb_band_weights,
    held_out_predictions,
    shrink_corrections,
)
from sklmotion.subsampling import subsample_by_time

__all__ = ["fit_transfer_band_weights", "held_out_fit", "held_out_rows", "limb_placements",
           "with_band_offsets"]

# Training rows the held-out fits (the limb band weights, the calibration of the posterior
# deviations) condition on, at most.
_HELD_OUT_ROWS = 1500


def held_out_rows(model, dense) -> np.ndarray:
    """The training rows that held-out fits of ``model`` (a MotionTransfer being fitted)
    condition on: its training rows, spread in time down to ``_HELD_OUT_ROWS`` (held-out
    GPs are exact: cubic in the rows)."""
    rows = model.training_rows_
    if len(rows) > _HELD_OUT_ROWS:
        rows = rows[subsample_by_time(dense.pair[rows], dense.is_keypose[rows],
                                      _HELD_OUT_ROWS)]
    return rows


def held_out_fit(model, dense, Y, rows: np.ndarray, motion: np.ndarray):
    """``(mean, std, blocks)``: :func:`~sklmotion.limbs.held_out_predictions` of every
    block but the rigid one of a MotionTransfer being fitted, on its training ``rows``
    (:func:`held_out_rows`; ``Y`` the regressor's targets), each training motion
    (``motion``: per dense pair, a mirror image with its motion) predicted from the
    others; None with one training motion. The limb band weights and
    the calibration of the posterior deviations both read it."""
    if len(np.unique(motion[rows])) < 2:
        return None
    blocks = [b for b in model.regressor_.block_names_ if b != "rigid"]
    mean, std = held_out_predictions(model.regressor_, dense.X[rows], Y[rows],
                                     motion[rows], blocks)
    return mean, std, blocks


def fit_transfer_band_weights(model, dense, Y, rows: np.ndarray, held_out,
                              motion: np.ndarray) -> dict:
    """``model.limb_band_weights_``: limb name -> ``{"weight": w, "scale": s}``.

    ``model`` is a MotionTransfer being fitted (its regressor, target encoder, limb
    priors and training rows set), ``dense`` its dense training pairs and ``Y`` their
    target features with the limb placements as corrections of the priors; ``rows`` and
    ``held_out`` as :func:`held_out_rows` and :func:`held_out_fit` give them, ``motion``
    the training motion of each dense pair.
    """
    seg = model.target_parts_.segmentation_
    if model.limb_band_weight != "auto":
        return {c: {"weight": float(model.limb_band_weight), "scale": np.inf}
                for c in seg.names if seg.parents[c] is not None}
    return fit_limb_band_weights(
        model.regressor_, model.target_parts_, dense.X[rows],
        apply_limb_priors(dense.X[rows], Y[rows], model.limb_priors_, 1.0),
        motion[rows], model.limb_priors_, limb_offset=model.limb_offset,
        held_out=held_out)


def limb_placements(model, X: np.ndarray, Y: np.ndarray, std: np.ndarray) -> np.ndarray:
    """The regressed target features ``Y`` (posterior std ``std``) of the source features
    ``X`` with each limb's corrections turned back into its placement, for a fitted
    ``model``."""
    blocks = list(model.limb_priors_)
    names = list(model.regressor_.block_names_)
    # absent in a model saved before the shrinkage: the corrections as regressed
    Y = shrink_corrections(Y, std[:, [names.index(b) for b in blocks]], model.regressor_,
                           blocks, getattr(model, "limb_correction_scale", None))
    Y = apply_limb_priors(X, Y, model.limb_priors_, 1.0)
    # absent in a model saved before the band blend: the joint estimate alone
    models = getattr(model, "limb_band_weights_", {})
    placement_std = {limb: std[:, names.index(PLACEMENT_PREFIX + limb)] for limb in models
                     if PLACEMENT_PREFIX + limb in names}
    return with_band_offsets(model, apply_band_weights(model.target_parts_, Y, models,
                                                       placement_std))


def with_band_offsets(model, Y: np.ndarray) -> np.ndarray:
    """``Y`` with each limb's offset where its predicted band lies
    (:func:`~sklmotion.limbs.band_offsets`) if the fitted ``model`` places its limbs so
    (``child_placement="joint"``, ``limb_offset="band"``); else ``Y`` itself."""
    # limb_offset: absent in a model saved before the band offsets (offsets as regressed)
    if model.target_parts_.child_placement == "joint" and \
            getattr(model, "limb_offset", "regressed") == "band":
        return band_offsets(model.target_parts_, Y)
    return Y
