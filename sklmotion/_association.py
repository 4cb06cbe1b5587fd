"""Association cost of paired motions: per-part Bayesian linear maps fitted on keyposes.

Private module; the public names are re-exported by :mod:`sklmotion.densify`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from sklmotion._blocks import parse_blocks

# check_features and check_keyposes are also the input checks of DTWDensifier and
# refine_keyposes (densify.py, _keyposes.py)
__all__ = ["bayesian_linear_map", "predictive_distribution", "association_cost",
           "check_features", "check_keyposes"]


def check_features(X, name: str) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (n_frames, n_features) array; got shape "
                         f"{X.shape}")
    if X.shape[0] == 0 or X.shape[1] == 0:
        raise ValueError(f"{name} is empty (shape {X.shape})")
    if not np.isfinite(X).all():
        i = int(np.argwhere(~np.isfinite(X))[0, 0])
        raise ValueError(f"{name} has NaN or infinite values (first in frame {i})")
    return X


def check_keyposes(keyposes, f_s: int, f_t: int, where: str = "") -> np.ndarray:
    K = np.asarray(keyposes)
    if K.ndim != 2 or K.shape[1] != 2 or K.shape[0] == 0:
        raise ValueError(f"keyposes{where} must be a non-empty (n_keyposes, 2) array of "
                         f"(source frame, target frame) pairs; got shape {K.shape}")
    if not np.issubdtype(K.dtype, np.integer):
        if not np.issubdtype(K.dtype, np.number) or not np.array_equal(K, np.round(K)):
            raise ValueError(f"keyposes{where} must be integer frame indices; got {K.tolist()}")
    K = K.astype(np.int64)
    bad = (K[:, 0] < 0) | (K[:, 0] >= f_s) | (K[:, 1] < 0) | (K[:, 1] >= f_t)
    if bad.any():
        raise ValueError(f"keyposes{where} {[tuple(k) for k in K[bad].tolist()]} are out of "
                         f"range for {f_s} source and {f_t} target frames")
    return K


def bayesian_linear_map(source_keys, target_keys, noise_variance: float = 0.01
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Posterior of the linear map ``y = M x + e`` fitted on keypose pairs.

    ``e ~ N(0, s2 I)`` with ``s2 = noise_variance`` and a zero-mean unit Gaussian prior on
    the rows of ``M``. With ``X`` the ``(m_s, L)`` stacked source keyposes,
    ``A = X X^T / s2 + I`` and the posterior mean of ``M`` is ``Y X^T A^{-1} / s2``: the
    ridge-regression solution with ``alpha = s2``.

    Parameters
    ----------
    source_keys : array-like of shape (n_keyposes, m_s)
    target_keys : array-like of shape (n_keyposes, m_t)
    noise_variance : float, default=0.01

    Returns
    -------
    coef : ndarray of shape (m_s, m_t)
        ``mu(x) = x @ coef`` is the predictive mean at a source pose (row) ``x``;
        ``coef = A^{-1} X Y^T / s2``.
    A_inv : ndarray of shape (m_s, m_s)
        Posterior covariance of each row of ``M``; ``x^T A_inv x`` is the predictive
        variance of ``M x`` per output.

    Examples
    --------
    >>> import numpy as np
    >>> coef, A_inv = bayesian_linear_map(np.eye(2), 2 * np.eye(2), noise_variance=1.0)
    >>> coef
    array([[1., 0.],
           [0., 1.]])
    """
    Xk = np.asarray(source_keys, dtype=np.float64)
    Yk = np.asarray(target_keys, dtype=np.float64)
    if Xk.ndim != 2 or Yk.ndim != 2 or len(Xk) != len(Yk) or len(Xk) == 0:
        raise ValueError("source_keys and target_keys must be 2-D with one row per keypose "
                         f"(the same number of rows); got shapes {Xk.shape} and {Yk.shape}")
    s2 = float(noise_variance)
    if not s2 > 0:
        raise ValueError(f"noise_variance must be > 0; got {noise_variance!r}")
    A = Xk.T @ Xk / s2 + np.eye(Xk.shape[1])
    factor = cho_factor(A, lower=True)
    A_inv = cho_solve(factor, np.eye(Xk.shape[1]))
    coef = cho_solve(factor, Xk.T @ Yk) / s2
    return coef, A_inv


def predictive_distribution(source_features, source_keys, target_keys,
                            noise_variance: float = 0.01, include_noise: bool = True
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Predictive mean and (isotropic) variance of the target pose at every source frame.

    ``mu_i = Y X^T A^{-1} x_i / s2`` and ``var_i = x_i^T A^{-1} x_i`` (+ ``s2`` if
    ``include_noise``), see :func:`bayesian_linear_map`. The paper omits ``s2``; adding it
    (the default) keeps ``var_i >= s2``, so the cost stays finite and not absurdly peaked for
    frames whose ``x_i^T A^{-1} x_i`` is tiny (poses near the origin, i.e. near the mean pose
    of centred PCA coefficients, or along well-determined directions).

    Returns
    -------
    mean : ndarray of shape (n_frames, m_t)
    variance : ndarray of shape (n_frames,)

    Examples
    --------
    >>> import numpy as np
    >>> mean, var = predictive_distribution(np.array([[1.0], [0.0]]), [[1.0]], [[3.0]],
    ...                                     noise_variance=1.0)
    >>> mean.ravel(), var
    (array([1.5, 0. ]), array([1.5, 1. ]))
    """
    Xs = np.asarray(source_features, dtype=np.float64)
    coef, A_inv = bayesian_linear_map(source_keys, target_keys, noise_variance)
    if Xs.ndim != 2 or Xs.shape[1] != coef.shape[0]:
        raise ValueError(f"source_features must have {coef.shape[0]} columns like the "
                         f"keyposes; got shape {Xs.shape}")
    mean = Xs @ coef
    variance = np.einsum("ij,jk,ik->i", Xs, A_inv, Xs)
    if include_noise:
        variance = variance + float(noise_variance)
    return mean, variance


def _select_parts(src: dict, tgt: dict, parts) -> list:
    if parts is None:
        parts = [p for p in src if p != "rigid"]
        if not parts:
            raise ValueError("the blocks hold only 'rigid'; pass parts=['rigid'] to use it")
    else:
        parts = [parts] if isinstance(parts, str) else list(parts)
        if not parts:
            raise ValueError("parts must name at least one block")
    for p in parts:
        missing = [n for n, b in (("source_blocks", src), ("target_blocks", tgt)) if p not in b]
        if missing:
            raise ValueError(f"part {p!r} is not a block of {' and '.join(missing)} "
                             f"(source blocks: {list(src)}, target blocks: {list(tgt)})")
    return parts


def association_cost(source_features, target_features, keyposes, source_blocks=None,
                     target_blocks=None, parts=None, noise_variance: float = 0.01,
                     include_noise: bool = True) -> np.ndarray:
    """Cost of associating every source frame with every target frame (paper eq. 5-7).

    Per part ``k``, a Bayesian linear map fitted on the keypose pairs predicts
    ``N(mu_i^k, var_i^k I)`` at source frame ``i`` (:func:`predictive_distribution`); the cost
    is ``C_ij = sum_k |y_j^k - mu_i^k|^2 / (2 var_i^k)``, the negative log of the paper's
    unnormalised probability ``P_ij = prod_k P_ij^k``.

    Parameters
    ----------
    source_features : array-like of shape (f_s, n_source_features)
        One row per source frame, e.g. the output of ``BodyPartPCA.transform``.
    target_features : array-like of shape (f_t, n_target_features)
    keyposes : array-like of shape (n_keyposes, 2)
        ``(source frame, target frame)`` pairs the maps are fitted on.
    source_blocks, target_blocks : mapping of str to slice or column indices, optional
        The named column blocks of each subject (an encoder's ``blocks_``). Both or neither;
        ``None`` treats all columns as one whole-body block named ``"body"``.
    parts : str or list of str, optional
        Blocks to use, matched by name between the subjects. Default: every source block
        except ``"rigid"`` (the 6 rigid displacement numbers carry the global motion, not the
        pose); include ``"rigid"`` explicitly to use it.
    noise_variance : float, default=0.01
        ``s2``, the noise variance of the linear map.
    include_noise : bool, default=True
        Add ``s2`` to the predictive variance (standard Bayesian regression). The paper uses
        ``x^T A^{-1} x`` alone; ``False`` reproduces it.

    Returns
    -------
    cost : ndarray of shape (f_s, f_t)

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 1, 5)[:, None]
    >>> cost = association_cost(t, 2 * t, keyposes=[(1, 1), (4, 4)])
    >>> cost.shape, [int(j) for j in cost.argmin(axis=1)]
    ((5, 5), [0, 1, 2, 3, 4])
    """
    Xs = check_features(source_features, "source_features")
    Xt = check_features(target_features, "target_features")
    K = check_keyposes(keyposes, len(Xs), len(Xt))
    if (source_blocks is None) != (target_blocks is None):
        raise ValueError("pass both source_blocks and target_blocks, or neither")
    src = parse_blocks(source_blocks, Xs.shape[1], "source_blocks")
    tgt = parse_blocks(target_blocks, Xt.shape[1], "target_blocks")
    cost = np.zeros((len(Xs), len(Xt)))
    for part in _select_parts(src, tgt, parts):
        x, y = Xs[:, src[part]], Xt[:, tgt[part]]
        mean, var = predictive_distribution(x, x[K[:, 0]], y[K[:, 1]], noise_variance,
                                            include_noise)
        if not np.all(var > 0):
            i = int(np.flatnonzero(~(var > 0))[0])
            raise ValueError(f"part {part!r}: the predictive variance of source frame {i} is "
                             f"{var[i]:g}; use include_noise=True to keep it positive")
        d2 = (mean ** 2).sum(1)[:, None] + (y ** 2).sum(1)[None, :] - 2.0 * mean @ y.T
        np.maximum(d2, 0.0, out=d2)
        cost += d2 / (2.0 * var[:, None])
    return cost
