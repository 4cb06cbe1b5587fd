"""What a limb placement's regressor learns: corrections of copying the source limb.

:func:`fit_limb_priors` and :func:`apply_limb_priors` turn a target's joint features into
residuals on a prior built on "copy the source limb's joint rotation relative to the
torso", and back; :func:`shrink_corrections` pulls the regressed residuals back towards
their training mean where the posterior is wide; :func:`placement_inputs` lets the
placement's regressor read the source limb's shape besides its joint features. Private
module; the names are re-exported by :mod:`sklmotion.limbs`, whose docstring says why.
"""

from __future__ import annotations

import numpy as np

from sklmotion._joint_features import N_JOINT_FEATURES, PLACEMENT_PREFIX

__all__ = ["fit_limb_priors", "apply_limb_priors", "shrink_corrections", "placement_inputs",
           "block_columns"]



def fit_limb_priors(X: np.ndarray, Y: np.ndarray, source_blocks: dict, target_blocks: dict,
                    offset_scale: float = 1.0, regularization: float | None = 0.1) -> dict:
    """Per limb, a linear map from source to target joint features, shrunk to a copy.

    For every joint placement block in both layouts (same name, 9 columns each) fits
    ``y ~ y_mean + (x - x_mean) W`` by ridge regression towards the *copy* map
    ``W0 = diag(1, 1, 1, 1, 1, 1, s, s, s)`` (the source limb's rotation as it is, its
    joint offsets scaled by ``s = offset_scale``, e.g. the target / source torso size)::

        min_W |Yc - Xc W|^2 + lam |W - W0|^2,    lam = regularization * n * mean(var(Xc))

    Directions of the source features the training frames explore get the learnt
    linear style (e.g. a target that swings its arms less); unexplored directions keep
    copying the source. ``regularization=None`` is the copy map itself (plain
    retargeting as the prior).

    Returns
    -------
    dict
        Block name -> ``(source_slice, target_slice, x_mean, y_mean, W)``, for
        :func:`apply_limb_priors`.
    """
    priors = {}
    W0 = np.diag([1.0] * 6 + [float(offset_scale)] * 3)
    for name, tgt in target_blocks.items():
        src = source_blocks.get(name)
        if not name.startswith("placement:") or src is None:
            continue
        if tgt.stop - tgt.start != N_JOINT_FEATURES or src.stop - src.start != N_JOINT_FEATURES:
            continue
        Xb, Yb = np.asarray(X[:, src], float), np.asarray(Y[:, tgt], float)
        xm, ym = Xb.mean(axis=0), Yb.mean(axis=0)
        if regularization is None:
            W = W0
        else:
            Xc, Yc = Xb - xm, Yb - ym
            lam = regularization * len(Xb) * max(float(Xc.var(axis=0).mean()), 1e-12)
            W = np.linalg.solve(Xc.T @ Xc + lam * np.eye(N_JOINT_FEATURES),
                                Xc.T @ Yc + lam * W0)
        priors[name] = (src, tgt, xm, ym, W)
    return priors


def apply_limb_priors(X: np.ndarray, Y: np.ndarray, priors: dict, sign: float) -> np.ndarray:
    """Add (``sign=+1``) or remove (``-1``) the limb priors' predictions in ``Y``.

    ``sign=-1`` turns the target's joint features into residuals on the prior (what a
    regressor then learns); ``sign=+1`` turns predicted residuals back into features.

    Returns
    -------
    ndarray
        A copy of ``Y``.
    """
    Y = np.array(Y, dtype=float, copy=True)
    for src, tgt, xm, ym, W in priors.values():
        Y[:, tgt] += sign * (ym + (X[:, src] - xm) @ W)
    return Y


def shrink_corrections(Y: np.ndarray, std: np.ndarray, regressor, blocks,
                       scale: float | None) -> np.ndarray:
    """Shrink the regressed corrections of ``blocks`` towards their training mean where
    the posterior is wide.

    A block's correction (the regressor's prediction in its columns, e.g. a limb
    placement's residual on the copy-the-source prior, :func:`apply_limb_priors`) is
    treated as a Gaussian of the regressor's posterior std ``s`` and combined with a
    prior belief that it lies within ``scale`` training spreads of its training mean::

        Y_b <- y_mean + (Y_b - y_mean) / (1 + (s / (scale * y_scale))**2)

    (``y_mean``, ``y_scale``: the block's training mean and spread, the regressor's
    normalisation). Near the training poses ``s`` is a small part of the spread and
    nothing changes; far from them the arc-sine kernel's prior variance is hundreds of
    times the spread, the posterior mean may run far beyond any training correction,
    and the shrinkage brings it back towards "copy the source limb plus the mean
    correction".

    Parameters
    ----------
    Y : ndarray of shape (n_rows, n_targets)
        Predictions in the regressor's target layout.
    std : ndarray of shape (n_rows, len(blocks))
        Their posterior standard deviations in target units, one column per block of
        ``blocks`` (as :meth:`MotionTransferRegressor.predict` with ``return_std`` and
        :func:`held_out_predictions` give them).
    regressor : MotionTransferRegressor
        Fitted; gives the blocks' columns and normalisation.
    blocks : list of str
        Names of the blocks to shrink.
    scale : float or None
        The prior's width in training spreads; ``None``: no shrinkage.

    Returns
    -------
    ndarray
        A copy of ``Y``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.regression import MotionTransferRegressor
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(30, 2)); Y = np.sin(X) + 0.01 * rng.normal(size=(30, 2))
    >>> gp = MotionTransferRegressor(random_state=0).fit(X, Y)  # one block, "body"
    >>> mean, std = gp.predict([[0.1, 0.2], [40.0, -40.0]], return_std=True)
    >>> (std / gp.y_scale_[0]).round(2).ravel().tolist()  # near, far from the data
    [0.02, 2.16]
    >>> shrunk = shrink_corrections(mean, std, gp, ["body"], scale=3.0)
    >>> ((shrunk - gp.y_mean_[0]) / (mean - gp.y_mean_[0])).round(3)
    array([[1.   , 1.   ],
           [0.659, 0.659]])
    """
    Y = np.array(Y, dtype=float, copy=True)
    if scale is None:
        return Y
    std = np.asarray(std, dtype=float)
    names = list(regressor.block_names_)
    for k, name in enumerate(blocks):
        b = names.index(name)
        cols = block_columns(regressor.target_slices_[b])
        keep = 1.0 / (1.0 + (std[:, k] / (float(scale) * regressor.y_scale_[b])) ** 2)
        Y[:, cols] = regressor.y_mean_[b] + (Y[:, cols] - regressor.y_mean_[b]) * keep[:, None]
    return Y


def placement_inputs(source_blocks: dict) -> dict:
    """Source blocks with each limb placement block reading the limb's shape too.

    A limb's placement is the rigid fit of the whole limb, so it depends on how the
    limb is bent (a crouching leg's best-fit rotation lies between thigh and shin), and
    the source's bend differs from the target's by the style being learnt. The GP of
    ``"placement:<limb>"`` therefore reads the source limb's shape coefficients (block
    ``<limb>``) besides its joint features.

    Parameters
    ----------
    source_blocks : dict
        Block name -> slice (``BodyPartPCA.blocks_``).

    Returns
    -------
    dict
        The same blocks; ``"placement:<limb>"`` as column indices, its own then the limb's.

    Examples
    --------
    >>> blocks = {"arm": slice(0, 3), "placement:arm": slice(3, 12)}
    >>> placement_inputs(blocks)["placement:arm"].tolist()
    [3, 4, 5, 6, 7, 8, 9, 10, 11, 0, 1, 2]
    """
    out = dict(source_blocks)
    for name, block in source_blocks.items():
        limb = name[len(PLACEMENT_PREFIX):]
        if name.startswith(PLACEMENT_PREFIX) and limb in source_blocks:
            out[name] = np.concatenate([block_columns(block), block_columns(source_blocks[limb])])
    return out


def block_columns(sl) -> np.ndarray:
    """The column indices of a block given as a slice or as indices."""
    return np.arange(sl.start, sl.stop) if isinstance(sl, slice) else np.asarray(sl)
