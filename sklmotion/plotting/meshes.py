"""Headless pictures of mesh sequences: flat-shaded triangles, painter's algorithm.

Each frame is projected orthographically onto a camera plane (given by an azimuth and an
elevation), back faces are culled, the visible triangles are sorted far to near and drawn
as one matplotlib ``PolyCollection`` with a per-face Lambert shade. A floor grid and a
soft shadow (the convex hull of the body's footprint) give the ground. matplotlib (the
``plot`` extra) is imported only when a picture is drawn.
"""

from __future__ import annotations

import numbers
import os
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from sklmotion._ground import check_up_axis, up_axis_and_floor
from sklmotion.io import atomic_write
from sklmotion.sequence import MeshSequence

__all__ = ["render_frames", "save_figure", "select_frames", "default_value_range",
           "DEFAULT_COLORS"]

#: Body colours used for successive sequences (RGB in [0, 1]).
DEFAULT_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.30, 0.52, 0.80),  # blue
    (0.88, 0.50, 0.22),  # orange
    (0.35, 0.68, 0.40),  # green
    (0.70, 0.40, 0.68),  # purple
)
_AMBIENT = 0.28
_FLOOR_COLOR = (0.55, 0.55, 0.55)
_SHADOW_COLOR = (0.78, 0.78, 0.80)


def require_matplotlib():
    try:
        import matplotlib  # noqa: F401
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "drawing pictures needs matplotlib, the optional 'plot' extra: "
            "pip install 'sklmotion[plot]' (or pip install matplotlib)") from exc
    return Figure


# ------------------------------------------------------------------------- geometry


def _camera(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors (right, up, towards-camera) of an orthographic camera.

    ``azimuth`` 0 looks at the front of a body facing +y; positive azimuth moves the
    camera towards the body's left (-x). ``elevation`` is the angle above the horizon.
    """
    a, e = np.deg2rad(azimuth), np.deg2rad(elevation)
    toward = np.array([-np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)])
    right = np.cross([0.0, 0.0, 1.0], toward)
    right /= np.linalg.norm(right)
    up = np.cross(toward, right)
    return right, up, toward


def _shaded_triangles(vertices, faces, color, camera, light):
    """Visible triangles in screen space, sorted far to near, with their colours."""
    right, up, toward = camera
    tri = vertices[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1)
    ok = length > 0
    normals[ok] /= length[ok, None]
    visible = ok & (normals @ toward > 0)
    tri, normals = tri[visible], normals[visible]
    depth = tri.mean(axis=1) @ toward
    order = np.argsort(depth)
    tri, normals, depth = tri[order], normals[order], depth[order]
    screen = np.stack([tri @ right, tri @ up], axis=-1)
    shade = _AMBIENT + (1.0 - _AMBIENT) * np.clip(normals @ light, 0.0, None)
    color = np.asarray(color, dtype=float)
    color = color[visible][order] if color.ndim == 2 else color[None, :]  # per face
    colors = np.clip(color * shade[:, None] * 1.1, 0.0, 1.0)
    return screen, colors, depth


def _orientation_sign(vertices, faces) -> float:
    """+1 if the triangles wind outwards (positive signed volume), else -1."""
    tri = vertices[faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()
    return 1.0 if vol >= 0 else -1.0


def _footprint(vertices, floor: float, camera):
    right, up, _ = camera
    xy = vertices[:, :2]
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return None
    pts = np.column_stack([hull, np.full(len(hull), floor)])
    return np.stack([pts @ right, pts @ up], axis=1)


def _floor_lines(center, half: float, floor: float, camera, spacing: float = 0.25):
    right, up, _ = camera
    ticks = np.arange(-np.floor(half / spacing), np.floor(half / spacing) + 1) * spacing
    lines = []
    for t in ticks:
        for a, b in (((t, -half), (t, half)), ((-half, t), (half, t))):
            seg = np.array([[center[0] + a[0], center[1] + a[1], floor],
                            [center[0] + b[0], center[1] + b[1], floor]])
            lines.append(np.stack([seg @ right, seg @ up], axis=1))
    return lines


# -------------------------------------------------------------------------- choosing


def select_frames(sequence: MeshSequence, frames=None, phases=None) -> np.ndarray:
    """Frame indices to draw: ``frames`` (int count or indices) or nearest to ``phases``.

    Examples
    --------
    >>> import numpy as np
    >>> seq = MeshSequence(np.zeros((11, 3, 3)), np.array([[0, 1, 2]]))
    >>> select_frames(seq, 3).tolist()
    [0, 5, 10]
    """
    n = sequence.n_frames
    if phases is not None:
        if frames is not None:
            raise ValueError("give either frames or phases, not both")
        phase = sequence.metadata.get("phase")
        if phase is None:
            raise ValueError(f"sequence {sequence.name!r} has no metadata['phase'] to pick "
                             "frames by phase; pass frames instead")
        phase = np.asarray(phase, dtype=float)
        return np.array([int(np.argmin(np.abs(phase - p))) for p in np.atleast_1d(phases)])
    if frames is None:
        frames = 5
    if isinstance(frames, numbers.Integral) and not isinstance(frames, bool):
        if frames < 1:
            raise ValueError(f"frames must be a positive count or a list of indices; got {frames}")
        return np.unique(np.round(np.linspace(0, n - 1, min(int(frames), n))).astype(int))
    idx = np.asarray(frames)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"frames must be an int or a 1-D list of frame indices; got {frames!r}")
    if idx.min() < -n or idx.max() >= n:
        raise IndexError(f"frame index out of range for sequence {sequence.name!r} "
                         f"with {n} frames: {idx.tolist()}")
    return idx % n


def _per_sequence(value, n_seq: int, what: str) -> list:
    """Broadcast a frames/phases argument to one entry per sequence."""
    if value is None or isinstance(value, numbers.Integral):
        return [value] * n_seq
    items = list(value)
    if items and all(np.ndim(v) == 1 for v in items):
        if len(items) != n_seq:
            raise ValueError(f"{what}: {len(items)} lists given for {n_seq} sequences")
        return items
    return [items] * n_seq


def _up_axes(up_axis, n_seq: int) -> list:
    """One up axis (or None) per sequence, validated."""
    one_vector = isinstance(up_axis, np.ndarray | list | tuple) and all(
        isinstance(v, numbers.Real) for v in up_axis)
    if up_axis is None or isinstance(up_axis, str | numbers.Integral) or one_vector:
        items = [up_axis] * n_seq
    else:
        items = list(up_axis)
        if len(items) != n_seq:
            raise ValueError(f"up_axis: {len(items)} given for {n_seq} sequences")
    return [check_up_axis(v) for v in items]


def _upright(sequence: MeshSequence, up) -> tuple[np.ndarray, np.ndarray]:
    """The rotation turning ``sequence`` z-up, and its floor height in every frame.

    The floor is ``metadata["floor_height"]`` if the sequence has it (heights along the
    up axis, e.g. the steps of a staircase), else one height: a low percentile of the
    frames' lowest vertices (a few frames through the floor do not move it).
    """
    V = sequence.vertices
    if up is None:
        up = up_axis_and_floor(V[:: max(1, len(V) // 25)])[0]
    if np.allclose(up, [0.0, 0.0, 1.0]):
        view = np.eye(3)
    elif np.allclose(up, [0.0, 1.0, 0.0]):  # y-up, facing +z -> z-up, facing +y
        view = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    else:
        view = Rotation.align_vectors([[0.0, 0.0, 1.0]], [up])[0].as_matrix()
    if "floor_height" in sequence.metadata:
        floor = np.asarray(sequence.metadata["floor_height"], dtype=float)
    else:
        floor = np.full(len(V), np.percentile((V @ up).min(axis=1), 5))
    return view, floor


def default_value_range(values) -> tuple[float, float]:
    """The colour scale :func:`render_frames` gives ``values`` by default: from 0 to their
    99th percentile (so a few extreme vertices do not wash the rest out), or to 1 when
    that is not positive.

    ``values`` is one array or a list of arrays (None entries are skipped).

    Examples
    --------
    >>> import numpy as np
    >>> default_value_range([np.arange(101.0), None])
    (0.0, 99.0)
    >>> default_value_range(np.zeros(3))
    (0.0, 1.0)
    """
    if isinstance(values, np.ndarray):
        values = [values]
    given = [np.asarray(v, dtype=float).ravel() for v in values if v is not None]
    top = float(np.percentile(np.concatenate(given), 99)) if given else 1.0
    return 0.0, (top if top > 0 else 1.0)


def _face_colors(seqs, values, value_range, colormap: str) -> list:
    """Per sequence None or a function of the frame index giving its faces' RGB colours."""
    if values is None:
        return [None] * len(seqs)
    values = list(values)
    if len(values) != len(seqs):
        raise ValueError(f"values: {len(values)} given for {len(seqs)} sequences (None "
                         "for a sequence drawn in its body colour)")
    arrays = []
    for k, (seq, v) in enumerate(zip(seqs, values, strict=True)):
        if v is not None:
            v = np.asarray(v, dtype=float)
            if v.shape != (seq.n_frames, seq.n_vertices) or not np.all(np.isfinite(v)):
                raise ValueError(f"values[{k}] must be finite numbers of shape (n_frames, "
                                 f"n_vertices) = ({seq.n_frames}, {seq.n_vertices}); got "
                                 f"{v.shape}")
        arrays.append(v)
    if value_range is None:
        value_range = default_value_range(arrays)
    lo, hi = (float(x) for x in value_range)
    if not hi > lo:
        raise ValueError(f"value_range must be (low, high) with high > low; got {value_range}")
    from matplotlib import colormaps

    cmap = colormaps[colormap]
    out = []
    for seq, v in zip(seqs, arrays, strict=True):
        if v is None:
            out.append(None)
            continue
        per_face = np.clip((v[:, seq.faces].mean(axis=2) - lo) / (hi - lo), 0.0, 1.0)
        out.append(lambda i, f=per_face: cmap(f[i])[:, :3])
    return out


# -------------------------------------------------------------------------- drawing


def render_frames(
    sequences,
    frames=None,
    path: str | os.PathLike | None = None,
    *,
    phases=None,
    layout: str = "grid",
    azimuth: float = 35.0,
    elevation: float = 12.0,
    up_axis=None,
    values=None,
    value_range=None,
    colormap: str = "viridis",
    colors=None,
    titles=None,
    panel_size: float = 2.0,
    dpi: int = 100,
    overwrite: bool = False,
):
    """Draw frames of one or more mesh sequences side by side.

    Parameters
    ----------
    sequences : MeshSequence or list of MeshSequence
    frames : int, list of int, or list of lists, optional
        A count of evenly spaced frames (default 5), the frame indices for every
        sequence, or one index list per sequence.
    path : path-like, optional
        Write the figure as PNG there (atomically; see :func:`save_figure`).
    phases : list of float, or list of lists, optional
        Instead of ``frames``: draw the frames nearest to these motion phases
        (``metadata["phase"]``), e.g. to compare two subjects at the same moments.
    layout : {"grid", "path"}, default="grid"
        ``"grid"``: one row per sequence, one column per frame, each panel centred on the
        body at the same scale. ``"path"``: one panel per sequence with the chosen frames
        overlaid where they are in space (earlier frames lighter).
    azimuth, elevation : float, default=35, 12
        Camera direction in degrees (azimuth 0 looks at the front of a body facing +y
        in a z-up capture, or +z in a y-up one).
    up_axis : str, int or array-like of shape (3,), or a list of them, optional
        Up direction of the captures (``"z"``, ``"y"``, ``"-y"``, an axis index or a
        vector), one for all sequences or one per sequence. Default: each sequence's
        own, the axis its body is tallest along (as
        :class:`~sklmotion.placement.GroundedPlacement` finds it); give it for motions
        that lie or crawl.
    values : list of array-like or None, optional
        One entry per sequence: None (its body colour) or ``(n_frames, n_vertices)``
        numbers to colour its surface by (e.g.
        :func:`sklmotion.evaluation.vertex_deviation`), each triangle by the mean of its
        vertices through ``colormap``.
    value_range : (float, float), optional
        The values at the colormap's two ends; default :func:`default_value_range` of
        all values given (0 and their 99th percentile).
    colormap : str, default="viridis"
        A matplotlib colormap name.
    colors : list of RGB tuples, optional
        One body colour per sequence; default :data:`DEFAULT_COLORS`.
    titles : list of str, optional
        Row labels; default the sequence names.
    panel_size : float, default=2.0
        Height in inches of one panel.
    dpi : int, default=100
    overwrite : bool, default=False
        Replace an existing ``path``.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> box = trimesh.creation.box()
    >>> seq = MeshSequence(np.stack([box.vertices, box.vertices + 0.5]), box.faces)
    >>> fig = render_frames(seq, frames=2)
    >>> len(fig.axes)
    2
    """
    Figure = require_matplotlib()
    from matplotlib.collections import LineCollection, PolyCollection

    seqs = [sequences] if isinstance(sequences, MeshSequence) else list(sequences)
    if not seqs or not all(isinstance(s, MeshSequence) for s in seqs):
        raise TypeError("sequences must be a MeshSequence or a non-empty list of them")
    if layout not in ("grid", "path"):
        raise ValueError(f"layout must be 'grid' or 'path'; got {layout!r}")
    colors = list(colors) if colors is not None else [
        DEFAULT_COLORS[i % len(DEFAULT_COLORS)] for i in range(len(seqs))]
    if len(colors) < len(seqs):
        raise ValueError(f"{len(colors)} colours for {len(seqs)} sequences")
    titles = list(titles) if titles is not None else [s.name for s in seqs]
    chosen = [select_frames(s, f, p) for s, f, p in zip(
        seqs, _per_sequence(frames, len(seqs), "frames"),
        _per_sequence(phases, len(seqs), "phases"), strict=True)]

    camera = _camera(azimuth, elevation)
    right, up, toward = camera
    light = toward + 0.9 * up - 0.5 * right
    light /= np.linalg.norm(light)

    # panels: (row, col, [(vertices, faces, colour, floor)...], centre)
    panels = []
    ups = _up_axes(up_axis, len(seqs))
    painted = _face_colors(seqs, values, value_range, colormap)
    for r, (seq, idx, seq_up) in enumerate(zip(seqs, chosen, ups, strict=True)):
        sign = _orientation_sign(seq.vertices[0], seq.faces)
        faces = seq.faces if sign > 0 else seq.faces[:, ::-1]
        view, floor = _upright(seq, seq_up)
        items = [(seq.vertices[i] @ view.T, faces,
                  colors[r] if painted[r] is None else painted[r](i), float(floor[i]))
                 for i in idx]
        if layout == "grid":
            for c, item in enumerate(items):
                panels.append((r, c, [item]))
        else:
            k = len(items)
            faded = [(v, f, tuple(np.asarray(col) + (1 - np.asarray(col)) * 0.55
                                  * (1 - j / max(k - 1, 1))), fl)
                     for j, (v, f, col, fl) in enumerate(items)]
            panels.append((r, 0, faded))
    n_rows = len(seqs)
    n_cols = max(p[1] for p in panels) + 1

    # One scale for every panel; the floor under the body sits at the same height in all.
    extents = []
    for _, _, items in panels:
        pts = np.vstack([v for v, *_ in items])
        floor = min(fl for *_, fl in items)
        base = np.append(pts[:, :2].mean(axis=0), floor)
        sx, sy = pts @ right, pts @ up
        extents.append((sx.min(), sx.max(), min(sy.min(), base @ up) - base @ up,
                        sy.max() - base @ up, base @ right, base @ up))
    ext = np.array(extents)
    half_w = 0.5 * np.max(ext[:, 1] - ext[:, 0]) + 0.15
    below = max(0.15, -ext[:, 2].min() + 0.08)
    above = ext[:, 3].max() + 0.2
    half_h = 0.5 * (below + above)
    fig = Figure(figsize=(panel_size * half_w / half_h * n_cols + 0.4, panel_size * n_rows),
                 dpi=dpi)
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()

    for (r, c, items), (x0, x1, _, _, _, base_y) in zip(panels, ext, strict=True):
        ax = axes[r, c]
        cx, cy = (x0 + x1) / 2, base_y - below + half_h
        pts = np.vstack([v for v, *_ in items])
        center = pts[:, :2].mean(axis=0)
        floor = min(fl for *_, fl in items)
        reach = max(0.6, 0.6 * np.ptp(pts[:, :2], axis=0).max())
        ax.add_collection(LineCollection(_floor_lines(center, reach, floor, camera),
                                         colors=[_FLOOR_COLOR], linewidths=0.4, zorder=0))
        polys, cols, depths = [], [], []
        for v, f, col, fl in items:
            shadow = _footprint(v, fl, camera)
            if shadow is not None:
                ax.add_collection(PolyCollection([shadow], facecolors=[_SHADOW_COLOR],
                                                 edgecolors="none", zorder=1))
            s, k, d = _shaded_triangles(v, f, col, camera, light)
            polys.append(s)
            cols.append(k)
            depths.append(d)
        polys, cols = np.concatenate(polys), np.concatenate(cols)
        order = np.argsort(np.concatenate(depths), kind="stable")
        ax.add_collection(PolyCollection(polys[order], facecolors=cols[order],
                                         edgecolors=cols[order], linewidths=0.3,
                                         antialiased=False, zorder=2))
        ax.set_xlim(cx - half_w, cx + half_w)
        ax.set_ylim(cy - half_h, cy + half_h)
        ax.set_aspect("equal")
        if c == 0:
            ax.text(0.0, 0.5, titles[r], transform=ax.transAxes, fontsize=8,
                    va="center", ha="left", rotation=90)
        if layout == "grid":
            seq = seqs[r]
            i = chosen[r][c]
            label = f"frame {i}  t={i / seq.fps:.2f}s"
            if "phase" in seq.metadata:
                label += f"\nphase {float(seq.metadata['phase'][i]):.2f}"
            ax.text(0.5, 1.0, label, transform=ax.transAxes, fontsize=6, va="top",
                    ha="center", color="0.3")
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.99, wspace=0.02,
                        hspace=0.02)
    if path is not None:
        save_figure(fig, path, overwrite=overwrite, dpi=dpi)
    return fig


def save_figure(fig, path: str | os.PathLike, overwrite: bool = False,
                dpi: int | None = None) -> Path:
    """Write a figure as PNG atomically: a temporary file beside ``path``, then a rename.

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    FileNotFoundError
        The folder of ``path`` does not exist.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder; give a .png file path")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"folder {path.parent} does not exist (writing {path})")
    return atomic_write(
        path, lambda fh: fig.savefig(fh, format="png", dpi=dpi if dpi is not None else fig.dpi),
        overwrite=overwrite)
