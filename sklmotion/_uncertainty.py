"""How sure a :class:`~sklmotion.transfer.MotionTransfer` is, in units a user can read.

The regressor's posterior standard deviation ``s`` is one number per frame and block, in
the block's feature units (it is shared by the block's columns). Two conversions make it
readable, and one calibration makes it honest:

- a body part's shape coefficients with standard deviation ``s`` each, decoded by the
  part's PCA (orthonormal components), move its vertices by ``s * sqrt(k / n)`` RMS
  (``k`` coefficients, ``n`` vertices): :func:`part_shape_std`;
- a limb's rotation as two columns of its matrix (the 6-D form) with ``s`` on each entry
  turns, once Gram-Schmidt makes it a rotation again, by ``sqrt(3) * s`` radians RMS (the
  first column's error across itself turns it about two axes, the second column's error
  along the third axis about the first): :func:`limb_angle_std`;
- the calibration (:func:`fit_std_calibration`): each training motion held out in turn,
  the regression's errors on its frames against its posterior deviations there, per
  block; the factor by which the errors were larger multiplies the deviations reported
  at transfer (with one training motion there is none to hold out: no factor, and the
  output says the deviations are not calibrated).

A limb's reported rotation blends the regression with its band estimate
(:mod:`sklmotion.limbs`); the deviation reported is the regression's, calibrated on the
regression alone. :func:`vertex_deviation` spreads the two over the mesh.

Private module: :class:`~sklmotion.MotionTransfer` and the command line use it,
:mod:`sklmotion.evaluation` re-exports :func:`vertex_deviation`.
"""

from __future__ import annotations

import numpy as np

from sklmotion._joint_features import PLACEMENT_PREFIX, ROTATION_COLUMNS
from sklmotion._limb_priors import block_columns

__all__ = ["fit_std_calibration", "part_shape_std", "limb_angle_std", "readable_std",
           "uncertainty_summary", "vertex_deviation", "ANGLE_PER_6D_STD"]

#: RMS rotation angle (radians) per unit standard deviation of each 6-D entry.
ANGLE_PER_6D_STD = float(np.sqrt(3.0))


def _columns(regressor, block: str) -> np.ndarray:
    """The block's target columns that its reported deviation is about (a limb: its
    rotation's six, not its offset, which the bands decide)."""
    cols = block_columns(regressor.target_slices_[list(regressor.block_names_).index(block)])
    return cols[ROTATION_COLUMNS] if block.startswith(PLACEMENT_PREFIX) else cols


def fit_std_calibration(regressor, Y: np.ndarray, held_out) -> dict:
    """Per block, how much larger the errors on held-out training motions were than the
    posterior standard deviation there.

    ``held_out`` is ``(mean, std, blocks)``: for the rows whose regressor targets are
    ``Y``, each group (training motion) predicted by Gaussian processes conditioned on
    the others (:func:`~sklmotion.limbs.held_out_predictions`, the fitted kernels). The
    factor is ``sqrt(mean ||error||^2 / (c * mean s^2))`` over those rows, with ``c``
    columns (:func:`_columns`), so 1 means the deviations were right on average. The
    errors include what no source frame can tell (the noise the fit learned) while
    ``s`` is the latent deviation, which follows how far each pose is from the training
    poses; the factor folds the first into the second (adding the learned noise, a
    constant per block, followed the realistic pairs' per-frame errors less well).
    ``held_out`` None (one training motion, nothing to hold out): an empty dict
    (factors of 1, and transfer outputs say the deviations are not calibrated).
    """
    if held_out is None:
        return {}
    mean, std, blocks = held_out
    out = {}
    for k, b in enumerate(blocks):
        cols = _columns(regressor, b)
        err2 = ((mean[:, cols] - Y[:, cols]) ** 2).sum(axis=1).mean()
        var = (std[:, k] ** 2).mean() * len(cols)
        out[b] = float(np.sqrt(err2 / var)) if var > 0 else 1.0
    return out


def part_shape_std(parts_encoder, std: np.ndarray, block_names, calibration: dict,
                   scale: float = 1.0) -> dict:
    """Part name -> ``(n_frames,)`` RMS standard deviation of its vertex positions.

    ``std`` is the regressor's ``(n_frames, n_blocks)`` posterior deviation with
    ``block_names``; each part's is turned into vertex units by its PCA and multiplied by
    its ``calibration`` factor (1 if absent), then divided by ``scale`` (model units per
    capture unit). The part's shape in its own frame: where a limb is placed is
    :func:`limb_angle_std`'s.
    """
    names = list(block_names)
    seg = parts_encoder.segmentation_
    out = {}
    for part in seg.names:
        if part not in names:
            continue
        k = parts_encoder.n_components_[part]
        n = len(seg.parts[part])
        out[part] = (std[:, names.index(part)] * np.sqrt(k / n)
                     * calibration.get(part, 1.0) / scale)
    return out


def limb_angle_std(std: np.ndarray, block_names, calibration: dict) -> dict:
    """Limb name -> ``(n_frames,)`` RMS standard deviation of its rotation relative to the
    torso, in degrees (:data:`ANGLE_PER_6D_STD`, times its ``calibration`` factor)."""
    out = {}
    for k, b in enumerate(block_names):
        if b.startswith(PLACEMENT_PREFIX):
            out[b[len(PLACEMENT_PREFIX):]] = np.degrees(
                std[:, k] * ANGLE_PER_6D_STD * calibration.get(b, 1.0))
    return out


def vertex_deviation(model, transferred) -> np.ndarray:
    """Expected deviation of every vertex of a transfer, relative to the torso.

    Parameters
    ----------
    model : MotionTransfer
        The fitted model that made ``transferred``.
    transferred : MeshSequence
        Its :meth:`~sklmotion.MotionTransfer.transfer` output (the deviations in its
        ``metadata``).

    Returns
    -------
    ndarray of shape (n_frames, n_vertices)
        In the output's units. A part's shape deviation (``metadata["shape_std"]``, RMS
        over its vertices) is spread over them as its PCA components move each (vertex
        ``v`` by ``sqrt(sum_k |c_kv|^2)``, relative to their RMS); a limb's rotation
        deviation (``metadata["limb_angle_std"]``, about its joint centre, any axis)
        adds ``sqrt(2/3) * angle * r_v`` at ``r_v`` from the joint (the RMS of
        ``omega x r`` over rotation axes), in quadrature. A vertex two parts share (a
        band) takes the mean of their variances. Not included: the part correction, the
        stitching and where the body stands in the world.
    """
    enc = model.target_parts_
    seg = enc.segmentation_
    scale = getattr(model, "target_unit_scale_", 1.0)
    shape_std = transferred.metadata["shape_std"]
    angle_std = transferred.metadata.get("limb_angle_std", {})
    centres = getattr(enc, "joint_centres_", {})
    total = np.zeros((transferred.n_frames, enc.n_vertices_))
    count = np.zeros(enc.n_vertices_)
    for part, s in shape_std.items():
        components = enc.pcas_[part].components_
        energy = np.sum(components.reshape(len(components), -1, 3) ** 2, axis=(0, 2))
        spread = np.sqrt(energy / energy.mean())  # RMS over the part's vertices: 1
        var = (np.asarray(s)[:, None] * spread) ** 2
        if part in angle_std and part in centres:
            r = np.linalg.norm(enc.references_[part] - centres[part][0], axis=1) / scale
            var = var + (2.0 / 3.0) * (np.radians(angle_std[part])[:, None] * r) ** 2
        total[:, seg.parts[part]] += var
        count[seg.parts[part]] += 1
    return np.sqrt(total / np.maximum(count, 1))


def readable_std(model, std: np.ndarray) -> dict:
    """The ``shape_std``, ``limb_angle_std`` and ``std_calibration`` entries of a fitted
    MotionTransfer's transfer output, from its posterior ``std`` (n_frames, n_blocks).
    ``std_calibration`` says how the deviations were calibrated: ``"held out"``, or not
    (factors of 1) with ``"one training motion"`` or ``"earlier version"`` (a model
    fitted before the calibration existed)."""
    calibration = getattr(model, "std_calibration_", None)
    how = "earlier version" if calibration is None else \
        "held out" if calibration else "one training motion"
    calibration = calibration or {}
    names = model.regressor_.block_names_
    scale = getattr(model, "target_unit_scale_", 1.0)
    return {"shape_std": part_shape_std(model.target_parts_, std, names, calibration, scale),
            "limb_angle_std": limb_angle_std(std, names, calibration),
            "std_calibration": how}


def uncertainty_summary(transferred, unit: str = "") -> str:
    """One line on how sure a :meth:`~sklmotion.MotionTransfer.transfer` output is: the
    mean and largest, over its frames, of ``metadata["shape_std"]`` per part (in the
    output's units, ``unit`` naming them) and ``metadata["limb_angle_std"]`` per limb."""
    meta = transferred.metadata

    def spread(values: dict, fmt: str) -> str:
        return ", ".join(f"{k} {fmt.format(v.mean())} / {fmt.format(v.max())}"
                         for k, v in values.items())

    units = f", {unit}" if unit else ""
    how = {"held out": "calibrated on training motions held out",
           "one training motion": "not calibrated: one training motion, none to hold out",
           "earlier version": "not calibrated: the model was fitted by an earlier version, "
                              "refit it"}[meta.get("std_calibration", "held out")]
    text = (f"expected deviation (posterior std, {how}; mean / max over frames): part "
            f"shapes (RMS over their vertices{units}) " + spread(meta["shape_std"], "{:.3g}"))
    if meta.get("limb_angle_std"):
        text += "; limb rotations relative to the torso (degrees) " + spread(
            meta["limb_angle_std"], "{:.2g}")
    return text
