"""Where each limb sits relative to the torso: joint-centred placement features.

A limb's placement relative to the torso (root part) is the rigid map ``x -> R x + t``
from the limb's reference coordinates to the torso's reference coordinates. Regressing
``(t, rotation vector)`` directly couples the two (turning the limb about its own centroid
moves ``t``) and the rotation vector wraps at pi, so a regressor extrapolates it badly.
:func:`joint_features` instead writes the same map about the limb's *joint centre*:

- the rotation ``R`` as its first two columns (the continuous 6-D form of Zhou et al.,
  "On the continuity of rotation representations in neural networks", 2019), which a
  Gaussian process or a linear model can interpolate and extrapolate, turned back into a
  rotation by Gram-Schmidt (:func:`rotation_from_6d`);
- the joint's offset ``d = R c_limb + t - c_torso``: how far the joint centre moved in
  the torso's coordinates (nearly constant for a rigid limb on a real joint; a bending
  limb's rigid fit moves it by centimetres, which :func:`band_offsets` corrects).

``c_limb`` / ``c_torso`` is one point seen from both parts' reference coordinates: the
pivot about which the limb turns over the training frames (:func:`fit_joint_centre`).

:func:`fit_limb_priors` and :func:`apply_limb_priors` turn a target's joint features
into corrections of a prior built on the identity retargeting "copy the source limb's
joint rotation relative to the torso". :class:`~sklmotion.MotionTransfer` uses that
plain copy (``regularization=None``; rotations copied, joint offsets from their training
mean): a regressor fitted on the residuals falls back, far from the training poses, to
the copy plus the mean correction instead of a mean limb pose. The function can also fit
a linear map shrunk towards the copy (``regularization`` > 0, the linear part of a style
such as a target swinging its arms less); on the synthetic set that extrapolated worse
(push 36 -> 77 mm, measured before the 2026-12-15 change of the synthetic motions) and is
not the default.

The placement regressor of a limb reads the source limb's shape coefficients besides its
joint features (:func:`placement_inputs`): the placement is the rigid fit of the whole
limb, which depends on how the limb is bent.

A second estimate of the same placement comes from the predicted shapes themselves: the
limb's overlap band aligned onto the torso's (the paper's re-attachment,
:func:`band_placements`). The two err differently: the band estimate follows the
predicted torso and limb shapes but turns their errors on a thin band into limb tilts;
the joint estimate is its own regression. :func:`blend_placements` mixes them per limb
and frame: :func:`fit_band_weights` chooses each limb's weight on training motions held
out one at a time (:func:`held_out_predictions`), so the data decide how far to trust
the band, and :func:`gated_band_weight` cuts that weight on frames where the predicted
child and torso bands fit each other worse than they did there: the shapes are then
predicted far from the training poses and the band estimate is the one that can be far
off, while the joint one falls back to copying the source limb.

Where the joint sits, the offset, is then taken from the shapes (:func:`band_offsets`,
``MotionTransfer(limb_offset="band")``): the offset of a rigid fit of the whole limb
moves with the limb's bend by centimetres, while a limb and its parent share their band
vertices, so the limb, turned by its estimated rotation, is laid with its band on its
parent's.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation
from sklearn.gaussian_process import GaussianProcessRegressor

from sklmotion._joint_features import (
    N_JOINT_FEATURES,
    PLACEMENT_PREFIX,
    ROTATION_COLUMNS,
    fit_joint_centre,
    joint_features,
    placement_from_joint_features,
    rotation_from_6d,
    rotation_to_6d,
)
from sklmotion._limb_priors import (
    apply_limb_priors,
    block_columns,
    fit_limb_priors,
    placement_inputs,
    shrink_corrections,
)
from sklmotion.reconstruct.stitching import band_alignments

__all__ = [
    "rotation_to_6d",
    "rotation_from_6d",
    "fit_joint_centre",
    "joint_features",
    "placement_from_joint_features",
    "fit_limb_priors",
    "apply_limb_priors",
    "shrink_corrections",
    "band_placements",
    "band_offsets",
    "placement_inputs",
    "blend_placements",
    "fit_band_weights",
    "gated_band_weight",
    "held_out_predictions",
    "fit_limb_band_weights",
    "apply_band_weights",
    "N_JOINT_FEATURES",
]

_GATE_POWER = 2
# The joint features (_joint_features) and the copy-the-source prior they are learnt as
# corrections of (_limb_priors) live in private modules; this module holds the
# placement the predicted bands imply and how far each limb is pulled toward it.


def _reference_parts(encoder, Y: np.ndarray, names) -> dict:
    """The listed parts decoded from ``Y``, each in its own reference coordinates."""
    n = len(Y)
    out = {}
    for name in names:
        pca = encoder.pcas_[name]
        out[name] = (Y[:, encoder.blocks_[name]] @ pca.components_ + pca.mean_).reshape(n, -1, 3)
    return out


def band_placements(encoder, Y: np.ndarray, return_residuals: bool = False):
    """Joint features of each limb as its predicted overlap band implies them.

    Every part is decoded from its shape coefficients in ``Y`` in its own reference
    coordinates; each child's band vertices are then aligned rigidly (Procrustes) onto
    the same vertices of its parent, parents first, the root staying in its reference
    placement (the paper's re-attachment,
    :func:`sklmotion.reconstruct.stitching.band_alignments`). The resulting maps, limb ->
    root reference coordinates, are written as :func:`joint_features` about the encoder's
    joint centres.

    Parameters
    ----------
    encoder : BodyPartPCA
        Fitted with ``child_placement="joint"``.
    Y : ndarray of shape (n_frames, n_features)
        Target features in ``encoder.blocks_`` layout (the placement blocks are not read).
    return_residuals : bool, default=False
        Also return, per child and frame, the RMS distance left between the aligned
        bands: how badly the predicted child and parent shapes agree where they meet.

    Returns
    -------
    features : dict
        Child name -> ndarray of shape (n_frames, 9).
    residuals : dict
        Only with ``return_residuals``: child name -> ndarray of shape (n_frames,).
    """
    seg = encoder.segmentation_
    parts = _reference_parts(encoder, np.asarray(Y, float), seg.names)
    features, residuals = {}, {}
    for child, (R, t, residual) in band_alignments(parts, seg).items():
        features[child] = joint_features(R, t, *encoder.joint_centres_[child])
        residuals[child] = residual
    return (features, residuals) if return_residuals else features


def band_offsets(encoder, Y: np.ndarray) -> np.ndarray:
    """Each limb's joint offset where its predicted band lies on its parent's.

    A limb's offset (the last three of its joint features) comes from a rigid fit of
    the whole limb, so it moves with the limb's bend as much as with the joint: on the
    unseen motions of realistic bodies the true offsets spread by up to 10 cm and their
    regression missed them by up to 11 cm. A limb and its parent share their band
    vertices, so consistent shapes put the limb where its band lies on the parent's.
    Keeping each limb's rotation (in ``Y``), this replaces its offset by the one of the
    least-squares translation for that: the limb's band centroid, turned by the
    rotation, laid on the parent's band centroid as the parent is placed (parents
    first, the root in its reference placement). Given the true shape coefficients
    and rotations it gives back the true offsets, up to what each part's PCA keeps.

    Parameters
    ----------
    encoder : BodyPartPCA
        Fitted with ``child_placement="joint"``.
    Y : ndarray of shape (n_frames, n_features)
        Target features in ``encoder.blocks_`` layout.

    Returns
    -------
    ndarray
        A copy of ``Y`` with each limb's offset replaced (its rotation columns
        re-orthonormalised).
    """
    Y = np.array(Y, dtype=float, copy=True)
    seg = encoder.segmentation_
    parts = _reference_parts(encoder, Y, seg.names)
    n = len(Y)

    def centroid(name, band):  # of the band's vertices on the part, (n, 3)
        return parts[name][:, np.searchsorted(seg.parts[name], band)].mean(axis=1)

    placed = {seg.root: (np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)))}
    for child in seg.names:
        parent = seg.parents[child]
        if parent is None:
            continue
        band = seg.bands[child]
        block = encoder.blocks_[PLACEMENT_PREFIX + child]
        c_limb, c_torso = encoder.joint_centres_[child]
        R = placement_from_joint_features(Y[:, block], c_limb, c_torso)[0]
        R_parent, t_parent = placed[parent]
        on_parent = np.einsum("nab,nb->na", R_parent, centroid(parent, band)) + t_parent
        t = on_parent - np.einsum("nab,nb->na", R, centroid(child, band))
        placed[child] = (R, t)
        Y[:, block] = joint_features(R, t, c_limb, c_torso)
    return Y


def blend_placements(F_joint: np.ndarray, F_band: np.ndarray, weight) -> np.ndarray:
    """Joint features between two estimates: rotation by slerp, offset linearly.

    ``weight=0`` gives ``F_joint`` (re-orthonormalised), ``1`` gives ``F_band``; the
    rotation moves along the shortest arc between the two by that fraction.

    Parameters
    ----------
    F_joint, F_band : ndarray of shape (n_frames, 9)
    weight : float or ndarray of shape (n_frames,)

    Returns
    -------
    ndarray of shape (n_frames, 9)

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> R = Rotation.from_rotvec([[0.0, 0.0, 0.8]]).as_matrix()
    >>> a = np.hstack([rotation_to_6d(np.eye(3)[None]), [[0.0, 0.0, 0.0]]])
    >>> b = np.hstack([rotation_to_6d(R), [[1.0, 0.0, 0.0]]])
    >>> half = blend_placements(a, b, 0.5)
    >>> Rotation.from_matrix(rotation_from_6d(half[:, :6])).as_rotvec().round(3), half[0, 6]
    (array([[0. , 0. , 0.4]]), np.float64(0.5))
    """
    w = np.asarray(weight, dtype=float).reshape(-1, 1)
    Rj = Rotation.from_matrix(rotation_from_6d(np.asarray(F_joint, float)[:, ROTATION_COLUMNS]))
    Rb = Rotation.from_matrix(rotation_from_6d(np.asarray(F_band, float)[:, ROTATION_COLUMNS]))
    R = (Rj * Rotation.from_rotvec(w * (Rj.inv() * Rb).as_rotvec())).as_matrix()
    if R.ndim == 2:
        R = R[None]
    d = (1.0 - w) * F_joint[:, 6:9] + w * F_band[:, 6:9]
    return np.hstack([rotation_to_6d(R), d])


def _placed(F: np.ndarray, points: np.ndarray, centres) -> np.ndarray:
    R, t = placement_from_joint_features(F, *centres)
    return np.einsum("fab,vb->fva", R, points) + t[:, None]


def _limb_points(encoder, limb: str, max_points: int = 300) -> np.ndarray:
    mean = encoder.pcas_[limb].mean_.reshape(-1, 3)
    return mean[np.linspace(0, len(mean) - 1, min(max_points, len(mean))).astype(int)]


def gated_band_weight(weight: float, scale: float, residual: np.ndarray) -> np.ndarray:
    """Per-frame band weight: ``weight``, cut by ``(scale / r)**2`` where ``r > scale``.

    ``r`` is how far apart the predicted child and parent bands stay once aligned
    (:func:`band_placements` ``return_residuals``), ``scale`` the same on held-out
    training motions (:func:`fit_band_weights`). Bands that fit each other worse than
    there come from shapes predicted far from the training poses, which can be wrong
    by any amount, and so can the band estimate; the joint estimate falls back to
    copying the source limb.

    Parameters
    ----------
    weight, scale : float
    residual : ndarray of shape (n_frames,)

    Returns
    -------
    ndarray of shape (n_frames,)

    Examples
    --------
    >>> import numpy as np
    >>> gated_band_weight(0.8, 0.01, np.array([0.005, 0.01, 0.02]))
    array([0.8, 0.8, 0.2])
    """
    r = np.asarray(residual, float)
    gate = np.where(r > scale, (scale / np.where(r > 0, r, 1.0)) ** _GATE_POWER, 1.0)
    return weight * gate


def fit_band_weights(F_joint: dict, F_band: dict, F_true: dict, residuals: dict,
                     points: dict, centres: dict, n_steps: int = 21) -> dict:
    """Per limb, the gated band weight that places its vertices best on held-out frames.

    The gate's ``scale`` is the RMS of the band residuals over the frames; the
    ``weight``, on a grid of ``n_steps`` values in [0, 1], minimises the mean squared
    distance between the limb's ``points`` placed by
    ``blend_placements(F_joint, F_band, gated_band_weight(weight, scale, r))`` and placed
    by ``F_true``.

    Parameters
    ----------
    F_joint, F_band, F_true : dict
        Limb name -> ndarray of shape (n_frames, 9): the joint estimate, the band
        estimate (:func:`band_placements`) and the true joint features, on frames the
        estimates were not fitted on.
    residuals : dict
        Limb name -> ndarray of shape (n_frames,), the band residuals of those frames
        (:func:`band_placements`).
    points : dict
        Limb name -> ndarray of shape (n_points, 3), the limb's vertices in its
        reference coordinates (e.g. its PCA mean shape).
    centres : dict
        Limb name -> ``(c_limb, c_torso)``.
    n_steps : int, default=21

    Returns
    -------
    dict
        Limb name -> ``{"weight": w, "scale": s}`` (:func:`gated_band_weight`).
    """
    grid = np.linspace(0.0, 1.0, n_steps)
    models = {}
    for limb, Fj in F_joint.items():
        P = np.asarray(points[limb], float)
        truth = _placed(F_true[limb], P, centres[limb])
        d = np.asarray(residuals[limb], float)
        scale = float(np.sqrt(np.mean(d ** 2)))
        errors = []
        for w in grid:
            F = blend_placements(Fj, F_band[limb], gated_band_weight(w, scale, d))
            errors.append(np.mean((_placed(F, P, centres[limb]) - truth) ** 2))
        models[limb] = {"weight": float(grid[int(np.argmin(errors))]), "scale": scale}
    return models


def held_out_predictions(regressor, X: np.ndarray, Y: np.ndarray, groups: np.ndarray,
                         blocks) -> tuple[np.ndarray, np.ndarray]:
    """Each group's rows predicted by GPs conditioned on the other groups' rows.

    For every block in ``blocks`` an exact Gaussian process with that block's fitted
    kernel and noise variance (``regressor.kernels_`` / ``noise_variance_``: no new
    hyperparameter search) and its normalisation is conditioned on the rows of all
    groups but one and predicts that group's rows: the leave-one-group-out posterior
    (e.g. one group per training motion). Cost: one exact GP per block and group, cubic
    in the rows given; pass a subsample for many rows.

    Parameters
    ----------
    regressor : MotionTransferRegressor
        Fitted.
    X, Y : ndarray of shape (n_rows, n_source_features), (n_rows, n_targets)
        Training rows (inputs and targets in the regressor's layouts).
    groups : ndarray of shape (n_rows,)
    blocks : list of str
        Block names to predict.

    Returns
    -------
    mean : ndarray of shape (n_rows, n_targets)
        The held-out posterior means in the blocks' columns, zero elsewhere; rows of a
        group that is the only one are zero.
    std : ndarray of shape (n_rows, len(blocks))
        Their latent posterior standard deviations in target units, as
        ``regressor.predict(X, return_std=True)`` gives them.
    """
    X, Y, groups = np.asarray(X, float), np.asarray(Y, float), np.asarray(groups)
    out = np.zeros((len(X), regressor.n_targets_))
    std = np.zeros((len(X), len(blocks)))
    names = list(regressor.block_names_)
    for k, name in enumerate(blocks):
        b = names.index(name)
        cols = block_columns(regressor.target_slices_[b])
        Xb = (X[:, regressor.source_slices_[b]] - regressor.x_mean_[b]) / regressor.x_scale_[b]
        Yb = (Y[:, cols] - regressor.y_mean_[b]) / regressor.y_scale_[b]
        for g in np.unique(groups):
            held = groups == g
            if held.all():
                continue
            gp = GaussianProcessRegressor(regressor.kernels_[b],
                                          alpha=float(regressor.noise_variance_[b]),
                                          optimizer=None, normalize_y=False)
            mean, sd = gp.fit(Xb[~held], Yb[~held]).predict(Xb[held], return_std=True)
            out[np.ix_(held, cols)] = mean.reshape(int(held.sum()), -1) * \
                regressor.y_scale_[b] + regressor.y_mean_[b]
            std[held, k] = (sd[:, 0] if sd.ndim == 2 else sd) * regressor.y_scale_[b]
    return out, std


def fit_limb_band_weights(regressor, encoder, X: np.ndarray, Y: np.ndarray,
                          groups: np.ndarray, priors: dict,
                          limb_offset: str = "regressed", held_out=None) -> dict:
    """Each limb's gated band weight, chosen on training motions held out one at a time.

    The regressor's root, limb and limb placement blocks are re-conditioned without
    each group (:func:`held_out_predictions`); on the held-out rows the joint estimate
    (prediction plus the limb prior, :func:`apply_limb_priors`) and the band estimate
    (:func:`band_placements` of the predicted shapes) are compared with the true joint
    features by :func:`fit_band_weights`, on vertices of the limb's mean shape.

    Parameters
    ----------
    regressor : MotionTransferRegressor
        Fitted on the residuals ``apply_limb_priors(X, Y, priors, -1)``.
    encoder : BodyPartPCA
        The target encoder, fitted with ``child_placement="joint"``.
    X, Y : ndarray
        Source features and true target features (not residuals) of the training rows.
    groups : ndarray of shape (n_rows,)
        Training motion of each row. With one group there is nothing to hold out and
        every weight is 0 (the joint estimate).
    priors : dict
        From :func:`fit_limb_priors`.
    limb_offset : {"regressed", "band"}, default="regressed"
        ``"band"``: both estimates are compared with each limb's offset set where its
        band lies (:func:`band_offsets`), as a transfer with that setting uses them.
    held_out : (mean, std, blocks), optional
        The held-out predictions of these rows when the caller has them:
        :func:`held_out_predictions` of the residuals for ``blocks`` (which include the
        root, the limbs and their placement blocks). Default: computed here.

    Returns
    -------
    dict
        Limb name -> ``{"weight": w, "scale": s, "std_ref": r}`` (:func:`apply_band_weights`),
        ``r`` the median held-out posterior std of the limb's placement block: how unsure
        the regression was on the motions the weight was chosen on.
    """
    seg = encoder.segmentation_
    children = [c for c in seg.names if seg.parents[c] is not None]
    groups = np.asarray(groups)
    if len(np.unique(groups)) < 2:
        return {c: {"weight": 0.0, "scale": np.inf} for c in children}
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    placement = [PLACEMENT_PREFIX + c for c in children]
    if held_out is None:
        names = [seg.root, *children, *placement]
        pred, std = held_out_predictions(regressor, X, apply_limb_priors(X, Y, priors, -1.0),
                                         groups, names)
    else:
        pred, std, names = held_out
        names = list(names)
    pred = apply_limb_priors(X, pred, priors, 1.0)
    F_band, residuals = band_placements(encoder, pred, return_residuals=True)
    blocks = encoder.blocks_
    if limb_offset == "band":  # both estimates as the transfer will use them
        by_band = pred.copy()
        for c in children:
            by_band[:, blocks[PLACEMENT_PREFIX + c]] = F_band[c]
        pred, by_band = band_offsets(encoder, pred), band_offsets(encoder, by_band)
        F_band = {c: by_band[:, blocks[PLACEMENT_PREFIX + c]] for c in children}
    F_joint = {c: pred[:, blocks[PLACEMENT_PREFIX + c]] for c in children}
    F_true = {c: Y[:, blocks[PLACEMENT_PREFIX + c]] for c in children}
    points = {c: _limb_points(encoder, c) for c in children}
    models = fit_band_weights(F_joint, F_band, F_true, residuals, points,
                              encoder.joint_centres_)
    for c in children:
        models[c]["std_ref"] = float(np.median(std[:, names.index(PLACEMENT_PREFIX + c)]))
    return models


def apply_band_weights(encoder, Y: np.ndarray, models: dict,
                       std: dict | None = None) -> np.ndarray:
    """Pull each limb's predicted joint features toward its band estimate.

    Parameters
    ----------
    encoder : BodyPartPCA
        The target encoder (``child_placement="joint"``).
    Y : ndarray of shape (n_frames, n_features)
        Predicted target features with the limb placements as joint features.
    models : dict
        Limb name -> ``{"weight": w, "scale": s}`` (:func:`fit_limb_band_weights`): per
        frame the band estimate gets ``gated_band_weight(w, s, d)``, ``d`` being how far
        the two estimates place the limb apart. ``w=0`` keeps the joint estimate;
        ``s=inf`` is a fixed weight ``w``. With a ``"std_ref"`` entry ``r`` and the
        frame's posterior std ``p`` of the limb's placement (``std``), that weight is
        further multiplied by ``min(1, (p / r)**2)``: where the regression is surer than
        on the held-out motions the weight was chosen on, its own estimate counts for
        more.
    std : dict, optional
        Limb name -> ndarray of shape (n_frames,): the posterior std of each limb's
        placement block, as the regressor predicts it. Without it, or without
        ``"std_ref"``, the weights are as above.

    Returns
    -------
    ndarray
        A copy of ``Y``.
    """
    Y = np.array(Y, dtype=float, copy=True)
    if not any(m["weight"] > 0 for m in models.values()):
        return Y
    F_band, residuals = band_placements(encoder, Y, return_residuals=True)
    for limb, model in models.items():
        if model["weight"] > 0:
            block = encoder.blocks_[PLACEMENT_PREFIX + limb]
            w = gated_band_weight(model["weight"], model["scale"], residuals[limb])
            ref = model.get("std_ref")
            if std is not None and limb in std and ref is not None and ref > 0:
                w = w * np.minimum(1.0, (np.asarray(std[limb], float) / ref) ** 2)
            Y[:, block] = blend_placements(Y[:, block], F_band[limb], w)
    return Y
