"""Where a transfer's error comes from: swap each predicted block for its true value.

Public through :mod:`sklmotion.evaluation` (:func:`error_budget`, :class:`ErrorBudget`,
:func:`placement_metrics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sklmotion._joint_features import PLACEMENT_PREFIX, ROTATION_COLUMNS, rotation_from_6d
from sklmotion._transfer_limbs import with_band_offsets
from sklmotion._transfer_placement import grounded_placed
from sklmotion.metrics import floor_error, foot_skating, shape_rmse, vertex_rmse
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.sequence import MeshSequence

__all__ = ["ErrorBudget", "error_budget", "placement_metrics", "deviation_check"]


@dataclass(eq=False)
class ErrorBudget:
    """Errors of one transferred motion with blocks of the prediction replaced by truth.

    Attributes
    ----------
    rows : list of dict
        One per variant, in display order, each with ``name``, ``what`` (a short
        explanation), ``shape`` (vertex RMSE after rigidly aligning each frame onto its
        true frame) and ``placed`` (vertex RMSE in the world; NaN where the variant
        does not define a placement), in the data's units.
    parts, children : list of str
        The target subject's parts and its non-root parts (the limbs).
    placement : dict
        The corrected output's placement in the world (``MotionTransfer(placement=
        "grounded")``; empty otherwise): ``foot_skating``
        (:func:`~sklmotion.metrics.foot_skating` over the source's contact frames, mesh
        units per second), ``floor_error`` (:func:`~sklmotion.metrics.floor_error`
        against the ground under the true target, its lowest vertex, in those frames)
        and ``contact_share`` (fraction of frames with a foot in contact).
    deviations : dict
        Was the model's own uncertainty right? ``"shape"``: part name -> ``(actual,
        reported)``, the RMS over frames of the predicted shape coefficients' RMS vertex
        error against the true ones and of the transfer's ``metadata["shape_std"]``;
        ``"angle"``: limb name -> the same for its rotation relative to the torso, in
        degrees (``metadata["limb_angle_std"]``).

    Notes
    -----
    The *share* of a block is the fraction of the corrected output's mean squared shape
    error that goes away when that block takes its true value,
    ``1 - shape(block true)**2 / shape(corrected)**2``. Squared errors of independent
    sources add, so the shares of independent blocks add up too (they need not sum to 1:
    blocks interact).
    """

    rows: list = field(default_factory=list)
    parts: list = field(default_factory=list)
    children: list = field(default_factory=list)
    placement: dict = field(default_factory=dict)
    deviations: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> dict:
        for row in self.rows:
            if row["name"] == name:
                return row
        raise KeyError(f"no row {name!r}; rows: {[r['name'] for r in self.rows]}")

    def share(self, name: str) -> float:
        """Fraction of the corrected output's squared shape error removed by row ``name``;
        NaN when there is none to remove (the corrected output is the truth, to
        rounding: below 1e-9 of the raw output's error)."""
        total = self["corrected"]["shape"]
        if not total > 1e-9 * self["raw"]["shape"]:
            return float("nan")
        return float(1.0 - (self[name]["shape"] / total) ** 2)

    @property
    def placement_share(self) -> float:
        """Share of the limb placements relative to the torso (all limbs true at once)."""
        return self.share("placements") if self.children else 0.0

    def to_table(self, scale: float = 1.0, unit: str = "") -> str:
        """The budget as an aligned text table (errors multiplied by ``scale``)."""
        u = f" ({unit})" if unit else ""
        lines = [f"{'variant':<24}{'shape' + u:>14}{'placed' + u:>14}{'share':>8}  what"]
        for row in self.rows:
            placed = "-" if np.isnan(row["placed"]) else f"{scale * row['placed']:.4g}"
            share = "" if row["name"] in ("raw", "corrected", "floor", "world placement",
                                          "rigid") else _percent(self.share(row["name"]))
            lines.append(f"{row['name']:<24}{scale * row['shape']:>14.4g}{placed:>14}"
                         f"{share:>8}  {row['what']}")
        if self.placement:
            p = self.placement
            sep = " " if unit else ""  # "0.0065 m/s", or bare numbers without a unit
            lines.append(f"placement: feet skating {scale * p['foot_skating']:.3g}{sep}"
                         f"{unit}{'/s' if unit else ' per second'}, floor error "
                         f"{scale * p['floor_error']:.3g}{sep}{unit} "
                         f"({100 * p['contact_share']:.0f}% contact frames)")
        if self.deviations.get("shape"):
            lines.append("actual error against the model's expected deviation (RMS over "
                         "frames): part shapes" + u + " " + ", ".join(
                             f"{k} {scale * a:.3g} vs {scale * r:.3g}"
                             for k, (a, r) in self.deviations["shape"].items()))
        if self.deviations.get("angle"):
            lines.append("limb rotations relative to the torso (degrees) " + ", ".join(
                f"{k} {a:.2g} vs {r:.2g}" for k, (a, r) in self.deviations["angle"].items()))
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_table()


def _truth_frames(target_truth: MeshSequence, frame_map, n_source: int) -> np.ndarray:
    m = np.asarray(frame_map, dtype=float)
    if m.shape != (n_source,):
        raise ValueError(f"frame_map must give one target frame per source frame: shape "
                         f"({n_source},); got {m.shape}")
    last = target_truth.n_frames - 1
    if not np.all(np.isfinite(m)) or m.min() < 0 or m.max() > last:
        raise ValueError(f"frame_map values must lie in [0, {last}] (the frames of "
                         f"target_truth {target_truth.name!r}); got [{m.min()}, {m.max()}]")
    f0 = np.floor(m).astype(np.int64)
    f1 = np.minimum(f0 + 1, last)
    w = (m - f0)[:, None, None]
    V = target_truth.vertices
    return (1 - w) * V[f0] + w * V[f1]


def _limbs_placed_as_truth(placed: dict, truth_aligned: np.ndarray, seg, limbs) -> dict:
    """Each limb in ``limbs`` moved rigidly to where the true limb sits relative to the torso.

    The true mesh is brought onto the predicted torso (Procrustes on the torso vertices),
    then each listed limb is moved onto its true counterpart; its shape is unchanged.
    """
    out = dict(placed)
    root = seg.root
    Rr, tr = rigid_align(truth_aligned[:, seg.parts[root]], placed[root])
    truth_on_torso = apply_rigid(truth_aligned, Rr, tr)
    for limb in limbs:
        R, t = rigid_align(placed[limb], truth_on_torso[:, seg.parts[limb]])
        out[limb] = apply_rigid(placed[limb], R, t)
    return out


def _percent(fraction: float) -> str:
    return "-" if np.isnan(fraction) else f"{100 * fraction:.0f}%"


def error_budget(model, source_sequence: MeshSequence, target_truth: MeshSequence,
                 frame_map) -> ErrorBudget:
    """Where the error of one transferred motion comes from.

    Transfers ``source_sequence`` with the fitted ``model``, then recomputes the result
    with pieces of the prediction replaced by their true values, measured on
    ``target_truth`` (the same motion performed by the target subject):

    - ``raw``: the prediction without part correction and stitching;
    - ``corrected``: the prediction as :meth:`MotionTransfer.transfer` returns it;
    - ``floor``: every block true (the true target features of each frame decoded and
      reconstructed by the model's own reconstruction, true world placement): what the
      representation can reach at best;
    - ``world placement``: every block true, placed in the world by the model's own
      world placement (``placement="grounded"`` only): the placement's own error, with
      a perfect shape to place;
    - ``rigid``: the true global displacement (changes the placed error only);
    - ``part <name>``: that part's true shape coefficients (with
      ``limb_offset="band"`` the limbs' offsets then follow the true shape, as the
      transfer would place them);
    - ``parts``: every part's true shape coefficients;
    - ``placement <limb>``: the limb moved rigidly to where the true limb sits relative
      to the torso (its predicted shape kept); ``placements``: all limbs at once.

    The placed error of the ``part`` and ``placement`` rows is that of the variant as
    the transfer would place it: with ``placement="grounded"`` the world placement
    depends on the shape (the lowest vertex stands on the floor, the contact feet are
    planted, the torso's orientation turns the body), so each variant is placed anew;
    with ``placement="integrated"`` each takes the output's own placement.

    Parameters
    ----------
    model : MotionTransfer
        Fitted.
    source_sequence : MeshSequence
        A motion of the source subject.
    target_truth : MeshSequence
        The same motion captured on the target subject (the target's topology).
    frame_map : array-like of shape (source_sequence.n_frames,)
        For each source frame, the target frame it corresponds to; fractional values
        interpolate ``target_truth`` linearly between frames.

    Returns
    -------
    ErrorBudget
        ``print(budget.to_table(1000, "mm"))`` for a table, ``budget.placement_share``
        for the limb placements' share of the error.

    Examples
    --------
    >>> from sklmotion.datasets import make_transfer_dataset  # doctest: +SKIP
    >>> data = make_transfer_dataset(random_state=0)  # doctest: +SKIP
    >>> model = MotionTransfer(random_state=0).fit(...)  # doctest: +SKIP
    >>> pair = data.test[0]  # doctest: +SKIP
    >>> budget = error_budget(model, pair.source, pair.target,  # doctest: +SKIP
    ...                       pair.correspondence)
    >>> print(budget.to_table())  # doctest: +SKIP
    """
    from sklearn.utils.validation import check_is_fitted

    check_is_fitted(model, "regressor_")
    for name, seq in (("source_sequence", source_sequence), ("target_truth", target_truth)):
        if not isinstance(seq, MeshSequence):
            raise TypeError(f"{name} must be a MeshSequence; got {type(seq).__name__}")
    if target_truth.n_vertices != model.target_parts_.n_vertices_ or \
            not np.array_equal(target_truth.faces, model.target_faces_):
        raise ValueError(f"target_truth {target_truth.name!r} does not have the target "
                         f"subject's mesh ({target_truth.n_vertices} vertices)")
    # the fitted stages work in model units (MotionTransfer unit_scale); the errors are
    # reported in the captures' own
    scale = getattr(model, "target_unit_scale_", 1.0)
    truth = _truth_frames(target_truth, frame_map, source_sequence.n_frames) * scale
    n = len(truth)
    enc, rec = model.target_parts_, model.reconstructor_
    seg = enc.segmentation_
    blocks = enc.blocks_
    children = [c for c in seg.names if seg.parents[c] is not None]

    # predictions and the truth in feature space
    Y_pred = model.predict_features(source_sequence)
    Z_true = model.target_rigid_.transform(truth.reshape(n, -1))
    Y_true = enc.transform(Z_true)
    out_sequence = model.transfer(source_sequence)
    out = out_sequence.vertices * scale
    raw_out = model.transfer(source_sequence, raw=True).vertices * scale

    def aligned(Y, limbs=()):
        parts = enc.inverse_transform_parts(Y)
        if not limbs:
            return rec.reconstruct(parts)
        placed = _limbs_placed_as_truth(rec.stitcher_.place(parts), truth, seg, limbs)
        return rec.reconstruct(placed, align_children=False)

    # each variant placed in the world as the transfer would place it: anew by a
    # grounded placement (it depends on the shape), else by the output's own placement
    pred_aligned = aligned(Y_pred)
    if model.placement_ is None:
        R_out, t_out = rigid_align(pred_aligned, out)

        def world(mesh):
            return apply_rigid(mesh, R_out, t_out)
    else:
        source_model_units = model.in_model_units(source_sequence, "source")

        def world(mesh):
            return grounded_placed(model, source_model_units, mesh)[0]

    rows = []

    def add(name, what, mesh, placed=None):
        rows.append({"name": name, "what": what, "shape": shape_rmse(truth, mesh) / scale,
                     "placed": np.nan if placed is None else vertex_rmse(truth, placed) / scale})

    add("raw", "prediction, no correction or stitching", raw_out, raw_out)
    add("corrected", "prediction, as transfer() returns it", out, out)
    floor = aligned(Y_true)
    # the true world placement of a frame in the reconstruction's aligned coordinates:
    # where the truth's own aligned reconstruction has to go to lie on the truth
    R_true, T_true = rigid_align(floor, truth)
    add("floor", "every block true: the representation's best",
        floor, apply_rigid(floor, R_true, T_true))
    if model.placement_ is not None:
        add("world placement", "every block true, placed by the model: the placement's own",
            floor, world(floor))
    add("rigid", "true global displacement", out, apply_rigid(pred_aligned, R_true, T_true))
    shape_blocks = [p for p in seg.names if p in blocks]

    def with_true(names):  # limbs placed on bands follow the swapped-in true shapes
        Y = Y_pred.copy()
        for p in names:
            Y[:, blocks[p]] = Y_true[:, blocks[p]]
        return with_band_offsets(model, Y)

    for p in shape_blocks:
        mesh = aligned(with_true([p]))
        add(f"part {p}", f"true shape coefficients of {p}", mesh, world(mesh))
    if len(shape_blocks) > 1:
        mesh = aligned(with_true(shape_blocks))
        add("parts", "true shape coefficients of every part", mesh, world(mesh))
    for c in children:
        mesh = aligned(Y_pred, [c])
        add(f"placement {c}", f"{c} placed as the true one relative to {seg.root}", mesh,
            world(mesh))
    if len(children) > 1:
        mesh = aligned(Y_pred, children)
        add("placements", f"every limb placed as the true one relative to {seg.root}", mesh,
            world(mesh))
    elif children:
        rows.append({**rows[-1], "name": "placements"})
    return ErrorBudget(rows, list(seg.names), children,
                       placement_metrics(model, out_sequence, truth / scale),
                       deviation_check(model, out_sequence, Y_pred, Y_true))


def deviation_check(model, transferred: MeshSequence, Y_pred, Y_true) -> dict:
    """:attr:`ErrorBudget.deviations`: the actual errors of the predicted features
    ``Y_pred`` against the true ``Y_true`` beside the deviations ``transferred`` reports,
    each the RMS over frames, shapes in the captures' units."""
    enc = model.target_parts_
    seg, blocks = enc.segmentation_, enc.blocks_
    scale = getattr(model, "target_unit_scale_", 1.0)

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x))))

    shape = {}
    for part, reported in transferred.metadata.get("shape_std", {}).items():
        d = Y_pred[:, blocks[part]] - Y_true[:, blocks[part]]
        shape[part] = (rms(np.sqrt(np.sum(d ** 2, axis=1) / len(seg.parts[part]))) / scale,
                       rms(reported))
    angle = {}
    for limb, reported in transferred.metadata.get("limb_angle_std", {}).items():
        cols = blocks[PLACEMENT_PREFIX + limb]
        R = np.einsum("fba,fbc->fac", rotation_from_6d(Y_pred[:, cols][:, ROTATION_COLUMNS]),
                      rotation_from_6d(Y_true[:, cols][:, ROTATION_COLUMNS]))
        cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
        angle[limb] = (rms(np.degrees(np.arccos(cos))), rms(reported))
    return {"shape": shape, "angle": angle}


def placement_metrics(model, transferred: MeshSequence, truth, frames=None) -> dict:
    """Where a grounded transfer stands, against the true target motion.

    Parameters
    ----------
    model : MotionTransfer
        Fitted with ``placement="grounded"`` (its placement knows the target's feet,
        up axis and floor).
    transferred : MeshSequence
        Its :meth:`~sklmotion.MotionTransfer.transfer` output, whose
        ``metadata["contacts"]`` holds the source's contacts.
    truth : array-like of shape (n_compared, n_vertices, 3)
        The true target frames compared with ``transferred.vertices[frames]``.
    frames : array-like of int, optional
        Which transferred frame each truth frame is compared with; default: all, in order.

    Returns
    -------
    dict
        ``foot_skating`` (:func:`~sklmotion.metrics.foot_skating` of the whole output over
        the source's contact frames, mesh units per second), ``floor_error``
        (:func:`~sklmotion.metrics.floor_error` of the compared frames that are contact
        frames, against the lowest true vertex of each) and ``contact_share`` (fraction
        of output frames with a foot in contact); empty for another placement.
    """
    gp = getattr(model, "placement_", None)
    if gp is None or "contacts" not in transferred.metadata:
        return {}
    contacts = transferred.metadata["contacts"]
    rows = np.arange(transferred.n_frames) if frames is None else np.asarray(frames)
    up = gp.target_up_
    floor = gp.target_floor_ / getattr(model, "target_unit_scale_", 1.0)  # captures' units
    return {"foot_skating": foot_skating(transferred.vertices, gp.target_feet_,
                                         transferred.fps, contacts=contacts, up_axis=up,
                                         floor=floor),
            "floor_error": floor_error(transferred.vertices[rows], contacts[rows].any(axis=1),
                                       up_axis=up,
                                       floor=(np.asarray(truth, dtype=float) @ up).min(axis=1)),
            "contact_share": float(contacts.any(axis=1).mean())}
