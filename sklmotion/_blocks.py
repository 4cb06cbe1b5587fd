"""One reading of a "blocks" dict (named column groups of a feature array).

Every estimator that takes ``source_blocks`` / ``target_blocks`` (the densifier's
association cost, the regressors) reads them here, so one dict selects the same
columns everywhere. A block is what ``X[:, block]`` would select in numpy:

* a ``slice`` (what the encoders' ``blocks_`` hold), e.g. ``slice(0, 2)`` = columns 0, 1;
* a ``range``;
* a sequence or 1-D array of integer column indices, e.g. ``(0, 2)`` or ``[0, 2]`` =
  columns 0 and 2 (negative indices count from the end, as in numpy).

Contiguous selections come back as slices (views, no copy), others as sorted index
arrays.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping

import numpy as np

__all__ = ["block_columns", "n_block_columns", "parse_blocks"]


def block_columns(name: str, block, n_columns: int, what: str = "blocks"):
    """The columns one block selects, as a step-1 ``slice`` or a sorted index array.

    Parameters
    ----------
    name : str
        Block name (for messages).
    block : slice, range, or sequence of int
        The block, read as numpy reads ``X[:, block]``.
    n_columns : int
        Number of columns of the feature array.
    what : str
        Which argument the block comes from (for messages), e.g. ``"source_blocks"``.

    Returns
    -------
    columns : slice or ndarray of int
        A ``slice(start, stop)`` when the columns are contiguous, else their indices in
        increasing order.
    """
    where = f"{what}[{name!r}]"
    if isinstance(block, slice):
        return _checked_slice(block, n_columns, where)
    if isinstance(block, str | bytes | Mapping) or np.ndim(block) != 1:
        raise TypeError(f"{where} = {block!r}: a block must be a slice, a range or a 1-D "
                        "sequence of integer column indices")
    items = list(block)
    if not all(isinstance(v, numbers.Integral) and not isinstance(v, bool | np.bool_)
               for v in items):
        raise TypeError(f"{where} = {block!r}: column indices must be integers (not booleans or "
                        "floats); use a slice for a range of columns")
    idx = np.asarray(items, dtype=np.int64)
    if idx.size and (idx.min() < -n_columns or idx.max() >= n_columns):
        raise ValueError(f"{where} = {block!r} selects columns outside the {n_columns} "
                         "columns of the data; do the features match the fitted encoder?")
    idx = idx % max(n_columns, 1)
    if idx.size == 0:
        raise ValueError(f"{where} = {block!r} selects no column of the {n_columns}-column "
                         "data")
    if np.unique(idx).size != idx.size:
        raise ValueError(f"{where} = {block!r} names a column twice")
    idx = np.sort(idx)
    if idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _checked_slice(block: slice, n_columns: int, where: str) -> slice:
    """A step-1 slice with explicit, in-range bounds (numpy would silently clip it)."""
    if block.step not in (None, 1):
        raise ValueError(f"{where}: slices must have step 1")
    bounds = [0 if block.start is None else block.start,
              n_columns if block.stop is None else block.stop]
    if not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in bounds):
        raise TypeError(f"{where}: slice bounds must be integers")
    start, stop = (int(v) for v in bounds)
    if not 0 <= start < stop:
        raise ValueError(f"{where} is empty or negative: columns {start}:{stop}")
    if stop > n_columns:
        raise ValueError(f"{where} spans columns {start}:{stop} but the data has only "
                         f"{n_columns} columns; do the features match the fitted encoder?")
    return slice(start, stop)


def parse_blocks(blocks, n_columns: int, what: str = "blocks",
                 default: str | None = "body") -> dict | None:
    """Validated ``{name: columns}`` of a blocks dict (see :func:`block_columns`).

    Parameters
    ----------
    blocks : mapping of str to block, or None
        The named blocks.
    n_columns : int
        Number of columns of the feature array.
    what : str
        Argument name for messages.
    default : str or None, default="body"
        With ``blocks=None``: one block of every column under this name, or None to
        return None.

    Returns
    -------
    dict of str to slice or ndarray, or None
    """
    if blocks is None:
        return None if default is None else {default: slice(0, n_columns)}
    if not isinstance(blocks, Mapping) or not blocks:
        raise ValueError(f"{what} must be a non-empty mapping of block name -> slice (or "
                         f"column indices); got {blocks!r}")
    return {name: block_columns(name, cols, n_columns, what) for name, cols in blocks.items()}


def n_block_columns(columns) -> int:
    """Number of columns of a parsed block (a step-1 slice or an index array)."""
    return columns.stop - columns.start if isinstance(columns, slice) else len(columns)
