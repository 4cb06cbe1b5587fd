"""Named feature blocks of the pose regressors and their shared base class.

Private module: :class:`BlockwiseRegressor` matches source and target blocks by name
(from dicts, fitted encoders exposing ``blocks_``, Pipelines, ``FrozenEstimator``),
normalises each block and decodes target features to vertices; the regressors of
:mod:`sklmotion.regression` build on it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.exceptions import NotFittedError
from sklearn.frozen import FrozenEstimator
from sklearn.utils.validation import check_is_fitted, validate_data

from sklmotion._blocks import block_columns

__all__ = ["BlockwiseRegressor", "WHOLE_BODY"]


WHOLE_BODY = "body"


# -------------------------------------------------------------------------------- blocks
_CLONE_HINT = (
    "clone() (used by cross_validate, GridSearchCV, learning_curve) resets estimator "
    "parameters to unfitted copies: pass the fitted encoder wrapped in "
    "sklearn.frozen.FrozenEstimator, or pass the block dict (encoder.blocks_)"
)


def _unfrozen(encoder):
    """The wrapped estimator of a ``FrozenEstimator``, else the object itself."""
    return encoder.estimator if isinstance(encoder, FrozenEstimator) else encoder


def _blocks_from(spec, what: str) -> dict | None:
    """A block dict from a dict, a fitted encoder with ``blocks_``, or a Pipeline."""
    if spec is None:
        return None
    if isinstance(spec, Mapping):
        return dict(spec)
    spec = _block_encoder(_unfrozen(spec))
    if hasattr(spec, "blocks_"):
        return dict(spec.blocks_)
    if isinstance(spec, BaseEstimator):
        raise ValueError(f"{what} is an unfitted {type(spec).__name__}: {_CLONE_HINT}")
    raise TypeError(
        f"{what} must be None, a dict name -> slice or column indices, or a fitted encoder "
        f"with a blocks_ attribute; got {type(spec).__name__}"
    )


def _resolve_blocks(source_spec, target_spec, n_source: int, n_target: int):
    """Matched (names, source slices, target slices), target order; validated."""
    source = _blocks_from(source_spec, "source_blocks")
    target = _blocks_from(target_spec, "target_blocks")
    if source is None:
        source = {WHOLE_BODY: slice(0, n_source)} if target is None or len(target) == 1 \
            else None
    if target is None:
        target = {WHOLE_BODY: slice(0, n_target)} if len(source) == 1 else None
    if source is None or target is None:
        raise ValueError(
            "give both source_blocks and target_blocks (or neither for whole-body mode): "
            "one side has several blocks and the other none"
        )
    if len(source) == 1 and len(target) == 1 and WHOLE_BODY in (*source, *target):
        # whole-body mode on one side: the single block takes the other side's name
        name = next(n for n in (*target, *source) if n != WHOLE_BODY) \
            if set(source) | set(target) != {WHOLE_BODY} else WHOLE_BODY
        source = {name: next(iter(source.values()))}
        target = {name: next(iter(target.values()))}
    missing_t = [name for name in source if name not in target]
    missing_s = [name for name in target if name not in source]
    if missing_t or missing_s:
        raise ValueError(
            "source and target blocks do not match by name: "
            f"only in source {missing_t}, only in target {missing_s}"
        )
    names = list(target)
    src = [block_columns(name, source[name], n_source, "source_blocks") for name in names]
    tgt = [block_columns(name, target[name], n_target, "target_blocks") for name in names]
    covered = np.zeros(n_target, dtype=int)
    for sl in tgt:
        covered[sl] += 1
    if np.any(covered != 1):
        bad = np.flatnonzero(covered != 1)
        raise ValueError(
            f"target blocks must cover each of the {n_target} target columns exactly once; "
            f"columns {bad[:10].tolist()}{'...' if bad.size > 10 else ''} are "
            "uncovered or overlapping"
        )
    return names, src, tgt


def _common_scale(A: np.ndarray) -> float:
    """Root of the mean column variance of a centred block (1 for a constant block)."""
    scale = float(np.sqrt(np.mean(A * A)))
    return scale if scale > 0 else 1.0


def _block_encoder(encoder):
    """The encoder itself, or the last Pipeline step exposing ``blocks_``."""
    encoder = _unfrozen(encoder)
    if hasattr(encoder, "blocks_") or not hasattr(encoder, "steps"):
        return encoder
    for _, step in reversed(encoder.steps):
        step = _unfrozen(step)
        if hasattr(step, "blocks_"):
            return step
    return encoder


def _check_decoder_fitted(decoder) -> None:
    if isinstance(decoder, BaseEstimator):
        try:
            check_is_fitted(decoder)
        except NotFittedError:
            raise ValueError(
                f"target_encoder is an unfitted {type(decoder).__name__}: {_CLONE_HINT}"
            ) from None


def _decode_vertices(encoder, Y: np.ndarray) -> np.ndarray:
    """Target features -> flattened (aligned) target vertices (n, 3V)."""
    if encoder is None:
        return Y
    decoder = _block_encoder(encoder)
    _check_decoder_fitted(decoder)
    out = np.asarray(decoder.inverse_transform(Y), dtype=float)
    if out.ndim == 3:
        return out.reshape(out.shape[0], -1)
    n_rigid = int(getattr(decoder, "rigid_columns", 0) or 0)
    return out[:, n_rigid:]


# ---------------------------------------------------------------------------- estimators
class BlockwiseRegressor(RegressorMixin, BaseEstimator):
    """Shared block handling: validation, per-block normalisation, decoding."""

    def _validate_fit(self, X, y):
        X, y = validate_data(
            self, X, y, multi_output=True, y_numeric=True, ensure_min_samples=2,
            dtype=np.float64,
        )
        self._y_1d = y.ndim == 1
        Y = y.reshape(y.shape[0], -1)
        self.n_targets_ = Y.shape[1]
        names, src, tgt = _resolve_blocks(
            self.source_blocks, self._target_block_spec(), X.shape[1], Y.shape[1]
        )
        self.block_names_ = names
        self.source_slices_ = src
        self.target_slices_ = tgt
        return X, Y

    def _target_block_spec(self):
        """target_blocks, else the target encoder's blocks_, else None (one block)."""
        if self.target_blocks is not None or self.target_encoder is None:
            return self.target_blocks
        decoder = _block_encoder(self.target_encoder)
        if hasattr(decoder, "blocks_"):
            return decoder.blocks_
        _check_decoder_fitted(decoder)
        return None

    def _normalised_blocks(self, X, Y):
        """Centre each block; divide by one common scale per block (inputs and targets)."""
        self.x_mean_, self.x_scale_, self.y_mean_, self.y_scale_ = [], [], [], []
        blocks = []
        for src, tgt in zip(self.source_slices_, self.target_slices_, strict=True):
            Xb, Yb = X[:, src], Y[:, tgt]
            xm, ym = Xb.mean(axis=0), Yb.mean(axis=0)
            xs, ys = _common_scale(Xb - xm), _common_scale(Yb - ym)
            self.x_mean_.append(xm)
            self.x_scale_.append(xs)
            self.y_mean_.append(ym)
            self.y_scale_.append(ys)
            blocks.append(((Xb - xm) / xs, (Yb - ym) / ys))
        return blocks

    def _input_block(self, X, b):
        return (X[:, self.source_slices_[b]] - self.x_mean_[b]) / self.x_scale_[b]

    def _validate_predict(self, X):
        check_is_fitted(self)
        return validate_data(self, X, reset=False, dtype=np.float64)

    def _assemble(self, parts):
        Y = np.empty((parts[0].shape[0], self.n_targets_))
        for b, part in enumerate(parts):
            Y[:, self.target_slices_[b]] = part * self.y_scale_[b] + self.y_mean_[b]
        return Y[:, 0] if self._y_1d else Y

    def decode_vertices(self, Y) -> np.ndarray:
        """Target features -> flattened target vertices ``(n_samples, 3 * n_vertices)``.

        Decodes with ``target_encoder``, or with the last step of a ``target_encoder``
        Pipeline that exposes ``blocks_`` (``BodyPartPCA``): its ``inverse_transform``
        without its ``rigid_columns`` pass-through columns, i.e. the target shape in
        the aligned (reference) frame. The global placement is not part of a single
        frame's decoding: it integrates the rigid displacements over a sequence.
        Without a target encoder the features are taken as flattened vertices.
        """
        Y = np.asarray(Y, dtype=float)
        return _decode_vertices(self.target_encoder, Y.reshape(Y.shape[0], -1))

    def predict_vertices(self, X) -> np.ndarray:
        """Predict target features and decode them to flattened target vertices.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_source_features)

        Returns
        -------
        vertices : ndarray of shape (n_samples, 3 * n_target_vertices)
        """
        return self.decode_vertices(self.predict(X))

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags
