"""Per-body-part PCA of aligned meshes (paper sec. 4).

:class:`BodyPartPCA` cuts every (already globally aligned) frame into the parts of a
:class:`~sklmotion.segmentation.Segmentation`, overlap bands included, optionally aligns
each part rigidly to its own reference shape, and reduces each part to a few PCA
coefficients. Its output is a row of named column blocks::

    [ rigid (pass-through) | part 1 | ... | part N | placement:<child> ... ]

``blocks_`` maps each block name to its slice of the output columns; the regressor fits
one model per block and source and target blocks are matched by name.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from scipy.spatial.transform import Rotation
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.decomposition import PCA
from sklearn.utils.validation import (
    _check_feature_names_in,
    check_array,
    check_is_fitted,
    validate_data,
)

from sklmotion._validation import Bool, InstanceOf, Interval, Options, check_params
from sklmotion.limbs import (
    N_JOINT_FEATURES,
    fit_joint_centre,
    joint_features,
    placement_from_joint_features,
)
from sklmotion.procrustes import apply_rigid, generalized_procrustes, rigid_align
from sklmotion.segmentation import Segmentation

__all__ = ["BodyPartPCA"]

_PLACEMENT = "placement:"


class BodyPartPCA(TransformerMixin, BaseEstimator):
    """PCA coefficients per body part, with an optional pass-through rigid block.

    Parameters
    ----------
    segmentation : Segmentation or None, default=None
        The subject's parts (vertex indices including overlap bands). ``None`` uses one
        part named ``"body"`` covering every vertex (whole-body mode).
    n_components : int or dict, default=20
        PCA coefficients per part: one int for every part, or a dict giving an int for
        each part name. Capped (with a warning naming the part) at ``n_frames - 1`` and at
        the part's dimension ``3 * n_part_vertices``.
    part_alignment : {"rigid", "none"}, default="rigid"
        ``"rigid"``: every frame's part sub-mesh is rigidly aligned (rotation and
        translation) to the part's reference shape, the generalized Procrustes mean of that
        part over the training frames, before PCA (the paper). ``"none"``: parts are
        kept in the body frame given by ``X``.
    child_placement : {False, True, "joint"}, default=False
        Only with ``part_alignment="rigid"``. When not False, the rigid placement of each
        non-root part relative to the root part becomes its own output block
        ``"placement:<child>"``, describing the map from the child's reference
        coordinates to the root's reference coordinates (so it does not change when the
        whole input moves rigidly). :meth:`inverse_transform_parts` then puts each child
        back relative to the root instead of leaving it in its reference placement. This
        is the alternative to recovering the placement from the overlap bands at
        stitching time (the paper's choice). ``True``: 6 columns, translation then
        rotation vector of that map. ``"joint"``: 9 columns about the limb's joint centre
        (:func:`sklmotion.limbs.joint_features`): the rotation's continuous 6-D form and
        the joint's offset, the joint centre being the pivot of the training frames
        (:func:`sklmotion.limbs.fit_joint_centre`, started from the band's centre).
    child_alignment_radius : float or None, default=None
        Only with ``part_alignment="rigid"``: how each non-root part (a limb) is aligned.
        ``None``: every vertex counts the same (the paper), so a bent limb's rotation lies
        between its upper and its lower segment. A number ``r``: vertex weights
        ``exp(-(d / (r * L))**2)``, ``d`` a vertex's distance from the centre of the
        part's overlap band with its parent on the reference, ``L`` the largest such
        distance; the alignment (and the ``"placement:<child>"`` block) then follows the
        segment next to the joint more than the far end, and how the limb is bent goes
        into its shape coefficients. ``1.0`` weighs the far end about a third of the
        joint.
    rigid_columns : int, default=6
        Number of leading columns of ``X`` passed through unchanged as the ``"rigid"``
        block: 6 for the output of ``RigidDisplacementEncoder``, 0 when ``X`` holds only
        flattened vertices.
    svd_solver : {"auto", "full", "covariance_eigh", "arpack", "randomized"}, default="auto"
        Passed to :class:`sklearn.decomposition.PCA`.
    random_state : int, RandomState instance or None, default=None
        Passed to :class:`sklearn.decomposition.PCA` (randomized and arpack solvers).

    Attributes
    ----------
    segmentation_ : Segmentation
        The segmentation used (the whole-body one when ``segmentation=None``).
    n_vertices_ : int
        Vertices per frame.
    n_components_ : dict
        Part name -> number of PCA coefficients kept after capping.
    pcas_ : dict
        Part name -> fitted :class:`~sklearn.decomposition.PCA`.
    references_ : dict
        Part name -> reference shape ``(n_part_vertices, 3)`` the part is aligned to
        (``part_alignment="rigid"`` only; empty otherwise).
    alignment_weights_ : dict
        Part name -> vertex weights of its alignment, or ``None`` for equal weights (see
        ``child_alignment_radius``; ``part_alignment="rigid"`` only).
    blocks_ : dict
        Block name -> ``slice`` of the output columns, in output order: ``"rigid"``
        (when ``rigid_columns > 0``), then each part name in segmentation order, then
        ``"placement:<child>"`` for each non-root part when ``child_placement`` is set.
    joint_centres_ : dict
        ``child_placement="joint"`` only: child name -> ``(c_child, c_root)``, its joint
        centre in the child's and in the root's reference coordinates.
    n_features_in_ : int
    feature_names_in_ : ndarray of str
        Only when ``X`` has string column names.

    Notes
    -----
    Where parts come back (:meth:`inverse_transform_parts`, :meth:`inverse_transform`):

    - ``part_alignment="none"``: in the body frame of ``X`` (the encoder's aligned frame).
    - ``"rigid"``: each part's reference is the generalized Procrustes mean of its
      sub-meshes, placed where the part is in the first training frame, so each part
      comes back in that placement whatever the pose; the children must then be
      re-attached, e.g. aligned to the root on their bands at stitching time
      (``MeshReconstructor(align_children=True)``, the paper).
    - ``"rigid"`` with ``child_placement=True``: the root in its reference placement and
      each child placed relative to it by its ``"placement:<child>"`` block
      (``MeshReconstructor(align_children=False)``).

    ``asv_bench/compare_child_placement.py`` compares the three on unseen motion kinds.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(30, 6 + 3 * 40))   # 6 rigid numbers + 40 vertices
    >>> pca = BodyPartPCA(n_components=5).fit(X)
    >>> pca.blocks_
    {'rigid': slice(0, 6, None), 'body': slice(6, 11, None)}
    >>> Z = pca.transform(X)
    >>> Z.shape, pca.inverse_transform(Z).shape
    ((30, 11), (30, 126))
    >>> pca.inverse_transform_parts(Z)["body"].shape
    (30, 40, 3)
    """

    def __init__(
        self,
        segmentation: Segmentation | None = None,
        n_components: int | dict = 20,
        part_alignment: str = "rigid",
        child_placement: bool | str = False,
        child_alignment_radius: float | None = None,
        rigid_columns: int = 6,
        svd_solver: str = "auto",
        random_state=None,
    ):
        self.segmentation = segmentation
        self.n_components = n_components
        self.part_alignment = part_alignment
        self.child_placement = child_placement
        self.child_alignment_radius = child_alignment_radius
        self.rigid_columns = rigid_columns
        self.svd_solver = svd_solver
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting
    def fit(self, X, y=None):
        """Fit one PCA per part on the (aligned) part sub-meshes of all frames.

        Parameters
        ----------
        X : array-like of shape (n_frames, rigid_columns + 3 * n_vertices)
            Rows are frames: ``rigid_columns`` pass-through numbers, then the frame's
            vertices flattened in C order (x0, y0, z0, x1, ...).
        y : None
            Ignored.

        Returns
        -------
        self
        """
        self._check_params()
        X = validate_data(self, X, dtype=np.float64, ensure_min_samples=2)
        n_frames = X.shape[0]
        n_vertices = self._vertex_count(X.shape[1])
        seg = self._resolve_segmentation(n_vertices)
        k_requested = self._requested_components(seg)
        vertices = X[:, self.rigid_columns:].reshape(n_frames, n_vertices, 3)

        self.segmentation_ = seg
        self.n_vertices_ = n_vertices
        self.references_, self.pcas_, self.n_components_ = {}, {}, {}
        self.alignment_weights_ = {}
        alignments = {}
        for name in seg.names:
            part = vertices[:, seg.parts[name]]
            if self.part_alignment == "rigid":
                self.references_[name] = generalized_procrustes(part)
                weights = self._alignment_weights(seg, name)
                self.alignment_weights_[name] = weights
                alignments[name] = rigid_align(part, self.references_[name], weights=weights)
                part = apply_rigid(part, *alignments[name])
            k = _capped_components(k_requested[name], n_frames, part[0].size, name)
            pca = PCA(n_components=k, svd_solver=self.svd_solver,
                      random_state=self.random_state)
            self.pcas_[name] = pca.fit(part.reshape(n_frames, -1))
            # a strided view of the SVD's factor; a saved and loaded model holds it
            # contiguous, and the products (rounding) must be the same in both
            pca.components_ = np.ascontiguousarray(pca.components_)
            self.n_components_[name] = k
        if self.child_placement == "joint":
            self.joint_centres_ = self._fit_joint_centres(seg, alignments)
        self.blocks_ = self._make_blocks(seg)
        self._n_features_out = next(reversed(self.blocks_.values())).stop
        return self

    def _alignment_weights(self, seg: Segmentation, name: str) -> np.ndarray | None:
        """Vertex weights of a part's alignment (``child_alignment_radius``)."""
        if self.child_alignment_radius is None or name == seg.root or not len(
                seg.bands.get(name, ())):
            return None
        ref = self.references_[name]
        band = np.searchsorted(seg.parts[name], seg.bands[name])
        distance = np.linalg.norm(ref - ref[band].mean(axis=0), axis=1)
        scale = self.child_alignment_radius * max(float(distance.max()), 1e-12)
        return np.exp(-((distance / scale) ** 2))

    def _weights_of(self, name: str) -> np.ndarray | None:
        # absent in a model saved before the weighted alignment: equal weights, as then
        return getattr(self, "alignment_weights_", {}).get(name)

    def _fit_joint_centres(self, seg: Segmentation, alignments: dict) -> dict:
        centres = {}
        R_root, t_root = alignments[seg.root]
        for name in seg.names:
            if name == seg.root:
                continue
            R, t = _relative_transform(R_root, t_root, *alignments[name])
            band = np.searchsorted(seg.parts[name], seg.bands[name])
            start = self.references_[name][band].mean(axis=0)
            centres[name] = fit_joint_centre(R, t, start)
        return centres

    def _placement_numbers(self, name: str, R_root, t_root, R_child, t_child) -> np.ndarray:
        if self.child_placement == "joint":
            R, t = _relative_transform(R_root, t_root, R_child, t_child)
            return joint_features(R, t, *self.joint_centres_[name])
        return _relative_placement(R_root, t_root, R_child, t_child)

    def _placement(self, name: str, numbers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.child_placement == "joint":
            return placement_from_joint_features(numbers, *self.joint_centres_[name])
        return _placement_from_numbers(numbers)

    _param_rules = {
        "part_alignment": [Options("rigid", "none")],
        "child_placement": [Bool(), Options("joint")],
        "child_alignment_radius": [None, Interval(numbers.Real, 0, None, closed="neither")],
        "rigid_columns": [Interval(numbers.Integral, 0)],
        "segmentation": [None, InstanceOf(Segmentation, "a sklmotion Segmentation")],
    }

    def _check_params(self) -> None:
        check_params(self)
        if self.child_placement and self.part_alignment != "rigid":
            raise ValueError(
                "child_placement=True needs part_alignment='rigid' (with 'none' the parts "
                "already keep their placement in the body frame)"
            )

    def _vertex_count(self, n_features: int) -> int:
        rc = self.rigid_columns
        n_coords = n_features - rc
        if n_coords <= 0 or n_coords % 3:
            raise ValueError(
                f"X has {n_features} feature(s): after the {rc} rigid column(s) "
                f"(rigid_columns={rc}) the remaining {n_coords} must be x, y, z per vertex, "
                "a positive multiple of 3"
            )
        return n_coords // 3

    def _resolve_segmentation(self, n_vertices: int) -> Segmentation:
        seg = self.segmentation
        if seg is None:
            return Segmentation.whole_body(n_vertices)
        if seg.n_vertices != n_vertices:
            raise ValueError(
                f"X has {n_vertices} vertices per frame (after {self.rigid_columns} rigid "
                f"columns) but the segmentation is for a mesh of {seg.n_vertices} vertices"
            )
        covered = np.zeros(n_vertices, dtype=bool)
        for name, idx in seg.parts.items():
            if len(idx) == 0:
                raise ValueError(f"part {name!r} of the segmentation has no vertices")
            covered[idx] = True
        if not covered.all():
            raise ValueError(
                f"{int((~covered).sum())} vertices (e.g. vertex {int(np.argmin(covered))}) "
                "belong to no part of the segmentation; the merged mesh needs every vertex"
            )
        return seg

    def _requested_components(self, seg: Segmentation) -> dict:
        nc = self.n_components
        if isinstance(nc, dict):
            missing = [n for n in seg.names if n not in nc]
            unknown = [n for n in nc if n not in seg.parts]
            if missing or unknown:
                raise ValueError(
                    f"n_components dict must give every part: missing {missing}, "
                    f"unknown {unknown} (parts: {seg.names})"
                )
            requested = {n: nc[n] for n in seg.names}
        else:
            requested = dict.fromkeys(seg.names, nc)
        for name, k in requested.items():
            if not isinstance(k, numbers.Integral) or isinstance(k, bool) or k < 1:
                raise ValueError(
                    f"n_components for part {name!r} must be a positive int; got {k!r}"
                )
        return requested

    def _make_blocks(self, seg: Segmentation) -> dict:
        blocks, start = {}, 0
        sizes = [("rigid", self.rigid_columns)] if self.rigid_columns else []
        sizes += [(name, self.n_components_[name]) for name in seg.names]
        if self.child_placement:
            size = N_JOINT_FEATURES if self.child_placement == "joint" else 6
            sizes += [(_PLACEMENT + name, size) for name in seg.names if name != seg.root]
        for name, size in sizes:
            blocks[name] = slice(start, start + size)
            start += size
        return blocks

    # ---------------------------------------------------------------- transform
    def transform(self, X):
        """Rigid pass-through, part PCA coefficients, then child placements.

        Parameters
        ----------
        X : array-like of shape (n_frames, rigid_columns + 3 * n_vertices)

        Returns
        -------
        Z : ndarray of shape (n_frames, n_output_columns)
            Columns as given by ``blocks_``.
        """
        check_is_fitted(self)
        X = self._validate_X(X)
        n_frames = X.shape[0]
        vertices = X[:, self.rigid_columns:].reshape(n_frames, self.n_vertices_, 3)
        Z = np.empty((n_frames, self._n_features_out))
        if self.rigid_columns:
            Z[:, self.blocks_["rigid"]] = X[:, :self.rigid_columns]
        seg = self.segmentation_
        alignments = {}
        for name in seg.names:
            part = vertices[:, seg.parts[name]]
            pca = self.pcas_[name]
            if self.part_alignment == "rigid":
                alignments[name] = rigid_align(part, self.references_[name],
                                               weights=self._weights_of(name))
                Z[:, self.blocks_[name]] = _project_moved(pca, part, *alignments[name])
            else:
                Z[:, self.blocks_[name]] = (part.reshape(n_frames, -1) - pca.mean_) @ \
                    pca.components_.T
        if self.child_placement:
            R_root, t_root = alignments[seg.root]
            for name in seg.names:
                if name != seg.root:
                    Z[:, self.blocks_[_PLACEMENT + name]] = self._placement_numbers(
                        name, R_root, t_root, *alignments[name])
        return Z

    def _validate_X(self, X) -> np.ndarray:
        shape = getattr(X, "shape", None)
        n_cols = shape[1] if shape is not None and len(shape) == 2 else None
        if n_cols is not None and n_cols != self.n_features_in_:
            got = (f"{(n_cols - self.rigid_columns) / 3:g} vertices"
                   if n_cols > self.rigid_columns else "no vertex columns")
            raise ValueError(
                f"X has {n_cols} features, but {type(self).__name__} is expecting "
                f"{self.n_features_in_} features as input: {got} after "
                f"{self.rigid_columns} rigid columns, while the fitted subject has "
                f"{self.n_vertices_} vertices"
            )
        return validate_data(self, X, dtype=np.float64, reset=False)

    # ---------------------------------------------------------------- inverse
    def inverse_transform_parts(self, Z) -> dict:
        """Each part's vertices from the coefficients, in the subject's aligned frame.

        Parameters
        ----------
        Z : array-like of shape (n_frames, n_output_columns)

        Returns
        -------
        parts : dict
            Part name -> ndarray of shape ``(n_frames, n_part_vertices, 3)``, vertices in
            the order of ``segmentation_.parts[name]``. With ``part_alignment="rigid"`` a
            part comes back in its reference placement, except that with
            ``child_placement=True`` the non-root parts are placed relative to the root
            (the root stays in its reference placement). With ``"none"`` parts are in the
            body frame of ``X``.
        """
        check_is_fitted(self)
        Z = self._validate_Z(Z)
        n_frames = Z.shape[0]
        seg = self.segmentation_
        parts = {}
        for name in seg.names:
            pca = self.pcas_[name]
            flat = Z[:, self.blocks_[name]] @ pca.components_ + pca.mean_
            parts[name] = flat.reshape(n_frames, -1, 3)
        if self.child_placement:
            for name in seg.names:
                if name != seg.root:
                    R, t = self._placement(name, Z[:, self.blocks_[_PLACEMENT + name]])
                    parts[name] = apply_rigid(parts[name], R, t)
        return parts

    def inverse_transform(self, Z):
        """Merged whole mesh (overlap vertices averaged) with the rigid block passed back.

        This is the paper's "raw output" before part correction and stitching: the parts
        of :meth:`inverse_transform_parts`, each vertex averaged over the parts holding it.

        Parameters
        ----------
        Z : array-like of shape (n_frames, n_output_columns)

        Returns
        -------
        X : ndarray of shape (n_frames, rigid_columns + 3 * n_vertices)
        """
        check_is_fitted(self)
        Z = self._validate_Z(Z)
        n_frames = Z.shape[0]
        seg = self.segmentation_
        # Accumulate vertex-major, (n_vertices, 3, n_frames): adding a part is then a
        # gather/scatter of whole contiguous rows, far cheaper than on the middle axis.
        merged = np.zeros((self.n_vertices_, 3, n_frames))
        counts = np.zeros(self.n_vertices_)
        for name in seg.names:
            pca, idx = self.pcas_[name], seg.parts[name]
            part = (pca.components_.T @ Z[:, self.blocks_[name]].T
                    + pca.mean_[:, None]).reshape(len(idx), 3, n_frames)
            if self.child_placement and name != seg.root:
                R, t = self._placement(name, Z[:, self.blocks_[_PLACEMENT + name]])
                part = _apply_rigid_vertex_major(part, R, t)
            merged[idx] += part  # indices are unique within a part
            counts[idx] += 1.0
        merged /= counts[:, None, None]
        out = np.empty((n_frames, self.n_features_in_))
        if self.rigid_columns:
            out[:, :self.rigid_columns] = Z[:, self.blocks_["rigid"]]
        out[:, self.rigid_columns:].reshape(n_frames, self.n_vertices_, 3)[...] = \
            merged.transpose(2, 0, 1)
        return out

    def _validate_Z(self, Z) -> np.ndarray:
        Z = check_array(Z, dtype=np.float64, input_name="Z")
        if Z.shape[1] != self._n_features_out:
            layout = ", ".join(f"{n} {s.stop - s.start}" for n, s in self.blocks_.items())
            raise ValueError(
                f"Z has {Z.shape[1]} columns; {type(self).__name__} produces "
                f"{self._n_features_out} ({layout})"
            )
        return Z

    # ------------------------------------------------------------ sklearn glue
    def get_feature_names_out(self, input_features=None):
        """Output column names: ``"<block>_<k>"`` (rigid names pass through if known).

        Parameters
        ----------
        input_features : array-like of str or None
            Input column names; only the first ``rigid_columns`` are used.

        Returns
        -------
        ndarray of str objects
        """
        check_is_fitted(self)
        names_in = _check_feature_names_in(self, input_features, generate_names=False)
        names = []
        for block, sl in self.blocks_.items():
            if block == "rigid" and names_in is not None:
                names += list(names_in[:self.rigid_columns])
            else:
                names += [f"{block}_{k}" for k in range(sl.stop - sl.start)]
        return np.asarray(names, dtype=object)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.transformer_tags.preserves_dtype = ["float64"]
        return tags


def _capped_components(requested: int, n_frames: int, dimension: int, name: str) -> int:
    limit = min(n_frames - 1, dimension)
    if requested <= limit:
        return requested
    why = (f"n_frames - 1 = {n_frames - 1}" if limit == n_frames - 1
           else f"the part's dimension 3 * n_vertices = {dimension}")
    warnings.warn(
        f"BodyPartPCA: part {name!r}: n_components={requested} capped to {limit} ({why})",
        UserWarning, stacklevel=3,
    )
    return limit


def _project_moved(pca: PCA, part: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """PCA coefficients of ``apply_rigid(part, R, t)`` without forming the moved part.

    With the components as ``C[k, p, a]``, coefficient k of frame f is
    ``sum_{a,b} G[k, a, f, b] R[f, a, b] + t[f] . C[k].sum(p) - C[k] . mean`` where
    ``G = sum_p C[k, p, a] part[f, p, b]`` is one matrix product over all frames.
    """
    n_frames, n_points, _ = part.shape
    k = pca.components_.shape[0]
    C = pca.components_.reshape(k, n_points, 3)
    Ct = C.transpose(0, 2, 1).reshape(3 * k, n_points)
    P = np.ascontiguousarray(part.transpose(1, 0, 2)).reshape(n_points, 3 * n_frames)
    G = (Ct @ P).reshape(k, 3, n_frames, 3)
    return (np.einsum("kafb,fab->fk", G, R) + t @ C.sum(axis=1).T
            - pca.components_ @ pca.mean_)


def _apply_rigid_vertex_major(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``apply_rigid`` for points laid out ``(n_points, 3, n_frames)``."""
    out = points[:, 0:1, :] * R[:, :, 0].T + t.T
    out += points[:, 1:2, :] * R[:, :, 1].T
    out += points[:, 2:3, :] * R[:, :, 2].T
    return out


def _relative_transform(R_root, t_root, R_child, t_child):
    """The map ``x -> R x + t`` from child reference to root reference coordinates.

    ``rigid_align`` gives ``x_ref = R x_body + t`` for each part, so the child's
    reference coordinates map to the root's by ``R_root R_child^T`` and
    ``t_root - R_root R_child^T t_child``.
    """
    R = np.einsum("fab,fcb->fac", R_root, R_child)
    t = t_root - np.einsum("fab,fb->fa", R, t_child)
    return R, t


def _relative_placement(R_root, t_root, R_child, t_child) -> np.ndarray:
    """6 numbers per frame: translation and rotation vector of :func:`_relative_transform`."""
    R, t = _relative_transform(R_root, t_root, R_child, t_child)
    return np.hstack([t, Rotation.from_matrix(R).as_rotvec()])


def _placement_from_numbers(numbers_6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return Rotation.from_rotvec(numbers_6[:, 3:]).as_matrix(), numbers_6[:, :3]
