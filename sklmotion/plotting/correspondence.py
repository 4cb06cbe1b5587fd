"""The association cost matrix with the warping path and the keyposes (the paper's Figure 3).

matplotlib (the optional ``plot`` extra) is imported only when a picture is drawn.
"""

from __future__ import annotations

import numpy as np

from sklmotion.plotting.meshes import require_matplotlib

__all__ = ["plot_correspondence"]


def _new_axes():
    Figure = require_matplotlib()
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    return fig.add_subplot()


def _frames(values, name: str, shape: tuple[int, int]) -> np.ndarray:
    P = np.asarray(values)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) == 0:
        raise ValueError(f"{name} must be a non-empty (n, 2) array of (source frame, target "
                         f"frame) pairs; got shape {P.shape}")
    bad = (P[:, 0] < 0) | (P[:, 0] >= shape[0]) | (P[:, 1] < 0) | (P[:, 1] >= shape[1])
    if bad.any():
        raise ValueError(f"{name} {P[bad][:3].tolist()} lie outside the {shape[0]} x "
                         f"{shape[1]} cost matrix")
    return P


def plot_correspondence(cost, path, keyposes=None, truth=None, ax=None, log_scale: bool = True,
                        colorbar: bool = True, title: str | None = None):
    """Draw a cost matrix, its warping path, the keyposes and optionally the true path.

    Source frames run along the vertical axis (bottom to top), target frames along the
    horizontal one, as in the paper's Figure 3.

    Parameters
    ----------
    cost : array-like of shape (f_s, f_t)
        Association cost (:func:`sklmotion.densify.association_cost`).
    path : array-like of shape (n_steps, 2)
        ``(source frame, target frame)`` cells of the warping path.
    keyposes : array-like of shape (n_keyposes, 2), optional
        Marked with circles.
    truth : array-like of shape (f_s,) or (n, 2), optional
        Ground-truth correspondence: the target frame of every source frame, or cells.
        Drawn dashed.
    ax : matplotlib Axes, optional
        Where to draw; default a new ``matplotlib.figure.Figure`` (no pyplot state).
    log_scale : bool, default=True
        Show ``log10(1 + cost)`` (costs span many orders of magnitude).
    colorbar : bool, default=True
    title : str, optional

    Returns
    -------
    ax : matplotlib Axes
        ``ax.figure`` is the figure to save.

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.densify import constrained_dtw
    >>> cost = np.random.default_rng(0).random((6, 8))
    >>> path, _ = constrained_dtw(cost, anchors=[(3, 4)])
    >>> ax = plot_correspondence(cost, path, keyposes=[(3, 4)], truth=[0, 1, 3, 4, 6, 7])
    >>> ax.get_xlabel()
    'target frame'
    """
    C = np.asarray(cost, dtype=float)
    if C.ndim != 2 or C.size == 0:
        raise ValueError(f"cost must be a non-empty 2-D matrix; got shape {C.shape}")
    P = _frames(path, "path", C.shape)
    if ax is None:
        ax = _new_axes()
    shown = np.log10(1.0 + np.maximum(C, 0.0)) if log_scale else C
    image = ax.imshow(shown, origin="lower", aspect="auto", cmap="viridis",
                      interpolation="nearest")
    if colorbar:
        ax.figure.colorbar(image, ax=ax, label="log10(1 + cost)" if log_scale else "cost")
    ax.plot(P[:, 1], P[:, 0], "-", color="white", lw=2.5, label="warping path")
    if truth is not None:
        T = np.asarray(truth)
        if T.ndim == 1:
            if len(T) != C.shape[0]:
                raise ValueError(f"truth has {len(T)} entries; expected one target frame per "
                                 f"source frame ({C.shape[0]})")
            T = np.column_stack([np.arange(len(T)), T])
        T = _frames(T, "truth", C.shape)
        ax.plot(T[:, 1], T[:, 0], "--", color="tab:orange", lw=1.5, label="ground truth")
    if keyposes is not None:
        K = _frames(keyposes, "keyposes", C.shape)
        ax.plot(K[:, 1], K[:, 0], "o", mfc="none", mec="tab:red", mew=2, ms=9,
                label="keyposes")
    ax.set_xlim(-0.5, C.shape[1] - 0.5)
    ax.set_ylim(-0.5, C.shape[0] - 0.5)
    ax.set_xlabel("target frame")
    ax.set_ylabel("source frame")
    if title:
        ax.set_title(title)
    ax.legend(loc="upper left", fontsize="small", framealpha=0.8)
    return ax
