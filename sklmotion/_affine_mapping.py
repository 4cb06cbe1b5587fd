"""The key-pose affine mapping baseline of Baran et al. (2009).

Private module: :class:`AffineMappingRegressor` is re-exported by
:mod:`sklmotion.regression` (and named from there, so model files keep their type name).
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.linalg import lapack

from sklmotion._gp_likelihood import cholesky
from sklmotion._regression_blocks import BlockwiseRegressor
from sklmotion._validation import Interval, check_params

__all__ = ["AffineMappingRegressor"]


class AffineMappingRegressor(BlockwiseRegressor):
    """Key-pose affine mapping of semantic deformation transfer (Baran et al. 2009).

    Per block, a source pose x is expressed as an affine combination of the training
    source poses x_i, weights w with sum(w) = 1 minimising the regularised least squares

    .. math:: \\|\\textstyle\\sum_i w_i x_i - x\\|^2 + \\lambda \\|w\\|^2,
        \\qquad \\lambda = \\text{regularization} \\cdot \\tfrac{1}{n}
        \\textstyle\\sum_i \\|x_i - \\bar x\\|^2,

    and the prediction is the same combination of the training target poses,
    sum_i w_i y_i. The ridge term makes the weights unique when there are more training
    poses than input dimensions (the usual case) and spreads them over similar poses;
    it is relative to the mean squared distance of the training poses from their mean,
    so it does not depend on the units. Blocks, normalisation and decoding are as in
    :class:`MotionTransferRegressor`.

    Parameters
    ----------
    regularization : float, default=1e-3
        Relative ridge weight (above).
    source_blocks, target_blocks, target_encoder
        As in :class:`MotionTransferRegressor`.

    Attributes
    ----------
    block_names_, source_slices_, target_slices_, n_features_in_, n_targets_
        As in :class:`MotionTransferRegressor`.

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.regression import AffineMappingRegressor
    >>> rng = np.random.RandomState(0)
    >>> X = rng.normal(size=(30, 3))
    >>> A = rng.normal(size=(3, 2))
    >>> Y = X @ A + 1.0
    >>> model = AffineMappingRegressor(regularization=1e-9).fit(X, Y)
    >>> X_new = rng.normal(size=(2, 3))
    >>> bool(np.allclose(model.predict(X_new), X_new @ A + 1.0, atol=1e-3))
    True
    >>> model.affine_weights(X_new).sum(axis=1)
    array([1., 1.])
    """

    _param_rules = {"regularization": [Interval(numbers.Real, 0, None, closed="neither")]}

    def __init__(
        self,
        regularization: float = 1e-3,
        *,
        source_blocks=None,
        target_blocks=None,
        target_encoder=None,
    ):
        self.regularization = regularization
        self.source_blocks = source_blocks
        self.target_blocks = target_blocks
        self.target_encoder = target_encoder

    def fit(self, X, y):
        """Store the training poses of each block and factor the weight system.

        Parameters
        ----------
        X : array-like of shape (n_pairs, n_source_features)
        y : array-like of shape (n_pairs, n_target_features) or (n_pairs,)

        Returns
        -------
        self : AffineMappingRegressor
        """
        check_params(self)
        X, Y = self._validate_fit(X, y)
        self.block_models_ = []
        for Xb, Yb in self._normalised_blocks(X, Y):
            n = Xb.shape[0]
            gram = Xb @ Xb.T
            lam = self.regularization * max(np.trace(gram) / n, np.finfo(float).tiny)
            gram[np.diag_indices(n)] += lam
            L = cholesky(gram)
            ones_sol, _ = lapack.dpotrs(L, np.ones((n, 1)), lower=1)
            self.block_models_.append((Xb, Yb, L, ones_sol[:, 0]))
        return self

    def affine_weights(self, X, block: int = 0) -> np.ndarray:
        """Affine weights of each row of X over the training poses of one block.

        Returns
        -------
        weights : ndarray of shape (n_samples, n_training_pairs)
            Each row sums to one.
        """
        X = self._validate_predict(X)
        return self._weights(self._input_block(X, block), block)

    def _weights(self, Xb, b):
        X_train, _, L, ones_sol = self.block_models_[b]
        v, _ = lapack.dpotrs(L, X_train @ Xb.T, lower=1)  # (n_train, n_samples)
        mu = (1.0 - v.sum(axis=0)) / ones_sol.sum()
        return (v + ones_sol[:, None] * mu[None, :]).T

    def predict(self, X):
        """Apply the affine weights of each block to its training target poses.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_source_features)

        Returns
        -------
        y_pred : ndarray of shape (n_samples, n_target_features) or (n_samples,)
        """
        X = self._validate_predict(X)
        parts = [
            self._weights(self._input_block(X, b), b) @ Yb
            for b, (_, Yb, _, _) in enumerate(self.block_models_)
        ]
        return self._assemble(parts)
