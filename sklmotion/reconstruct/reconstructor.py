"""MeshReconstructor: predicted part meshes -> one placed mesh per frame (paper sec. 6).

Stages, each switchable so the paper's "raw output" and every improvement can be compared:

1. **Part correction** (``correction=True``, paper 6.1): each predicted part is corrected
   against the subject's training meshes of that part
   (:class:`sklmotion.reconstruct.correction.PartCorrector`, which measures neighbour
   distances after rigid alignment and puts the corrected mesh back onto the
   prediction, so the stage never changes where a part sits). The children are aligned
   to their parents on the *predicted* (uncorrected) bands before the correction: the
   band-to-band Procrustes turns any change of a band's shape into a tilt of the whole
   limb, and the corrected bands carry the training neighbours' band shape. With
   ``keep_bands=True`` the band vertices keep their predicted positions in the
   correction too (Dirichlet vertices of the part's Poisson solve).
2. **Stitching** (``stitching=True``, paper 6.2): children aligned to their parents on
   the overlap bands, a seam curve per band, one Poisson merge for the whole body
   (:class:`sklmotion.reconstruct.stitching.PartStitcher`). With ``stitching=False`` the
   placed parts are merged by averaging the overlap vertices (the raw output).
3. **Placement** (``placement=True``): the predicted rigid displacements integrated from
   an initial placement (:meth:`sklmotion.rigid.RigidDisplacementEncoder.integrate`),
   applied to the merged aligned mesh.

Frames are independent until placement, so correction and stitching run on chunks of
frames, in parallel with ``n_jobs`` (joblib).
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted, validate_data

from sklmotion._validation import Bool, Interval, check_params
from sklmotion._warnings import user_stacklevel
from sklmotion.procrustes import apply_rigid
from sklmotion.reconstruct.correction import (
    DegenerateTriangleWarning,
    PartCorrector,
    degenerate_triangles_message,
)
from sklmotion.reconstruct.stitching import PartStitcher, raw_merge
from sklmotion.segmentation import Segmentation
from sklmotion.sequence import MeshSequence

__all__ = ["MeshReconstructor"]


def _progress(iterable, enabled, total: int, desc: str):
    """Wrap in a tqdm bar if asked (``None``: only on a terminal); tqdm is optional."""
    if enabled is False:
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is an optional dependency
        return iterable
    return tqdm(iterable, total=total, desc=desc, disable=None if enabled is None else False)


def _band_vertices(seg: Segmentation, name: str) -> np.ndarray:
    """Local indices, in ``seg.parts[name]``, of every overlap band the part holds."""
    bands = [seg.bands[c] for c in seg.names
             if seg.parents[c] is not None and name in (c, seg.parents[c])]
    if not bands:
        return np.zeros(0, np.int64)
    return np.searchsorted(seg.parts[name], np.unique(np.concatenate(bands)))


class MeshReconstructor(BaseEstimator):
    """Turn predicted body-part meshes into one clean, placed target mesh per frame.

    Parameters
    ----------
    correction : bool, default=True
        Example-based part correction (paper 6.1).
    stitching : bool, default=True
        Seamless Poisson stitching (paper 6.2); ``False`` averages the overlap vertices.
    placement : bool, default=True
        Apply the global rigid placement integrated from ``rigid`` displacements.
    align_children : bool, default=True
        Rigidly align each child part to its parent on their overlap band before
        merging (the paper). ``False`` when the part model already returns the children
        placed relative to the root (``BodyPartPCA(child_placement=True)``).
    n_neighbors : int, default=3
        Training meshes blended by the part correction.
    keep_bands : bool, default=False
        Keep the overlap-band vertices of every part at their predicted positions in the
        correction (only the rest of each part is rebuilt) instead of taking the
        training neighbours' band shapes; compared in ``examples/correction_study.py``.
    prediction_weight : float, default=0.0
        Share in [0, 1) of the prediction's own triangle edges in the correction's blend
        (:class:`~sklmotion.reconstruct.correction.PartCorrector`); 0 is the paper's
        correction. For poses far from the training meshes, whose local shape the
        regression predicts better than the nearest training meshes.
    max_training_meshes : int or None, default=1000
        Training meshes each part's correction keeps as neighbours, at most: a spread
        subset of longer captures (see
        :class:`~sklmotion.reconstruct.correction.PartCorrector`); None: all.
    epsilon : float, default=1e-3
        Seam-search cost offset, in band mean edge lengths (see :class:`PartStitcher`).
    chunk_size : int, default=32
        Frames per work unit (one joblib task, one progress-bar step).
    n_jobs : int or None, default=None
        Parallel workers over chunks of frames (joblib, threads by default: the heavy
        steps are NumPy/BLAS/SuperLU calls that release the GIL, and threads share the
        factorisations; the correction's libigl back substitutions, a few percent of its
        time, hold it; ``joblib.parallel_config(backend="loky")`` switches to
        processes). ``None`` = 1.
    progress : bool or None, default=None
        Progress bar over chunks (tqdm, optional dependency): ``None`` shows it only when
        the output is a terminal and there is more than one chunk, ``False`` never.

    Attributes
    ----------
    segmentation_ : Segmentation
    faces_ : ndarray of shape (n_faces, 3)
    n_vertices_ : int
    n_features_in_ : int
        ``3 * n_vertices_``.
    correctors_ : dict
        Part name -> fitted ``PartCorrector`` (empty when ``correction=False``).
    stitcher_ : PartStitcher
        Fitted on the mean training frame.

    Notes
    -----
    The signatures are not scikit-learn's ``fit(X, y)`` / ``predict(X)``, on purpose:
    ``fit(X, faces, segmentation)`` needs the target's topology and parts besides its
    training frames ``X``, and :meth:`reconstruct` takes a dict of part meshes (the output
    of ``BodyPartPCA.inverse_transform_parts``) and optional rigid displacements, not one
    feature array. Parameters follow the estimator conventions all the same:
    ``get_params`` / ``set_params``, ``clone`` and pickling (factorisations are dropped and
    rebuilt on use) work as usual.

    Examples
    --------
    >>> import numpy as np
    >>> from sklmotion.reconstruct.stitching import tube_mesh
    >>> from sklmotion.segmentation import segment_from_curves
    >>> V, F, rings = tube_mesh()
    >>> seg = segment_from_curves(len(V), F, {"torso": None, "low": "torso", "high": "torso"},
    ...                           {"low": (rings[5], rings[2]), "high": (rings[9], rings[12])})
    >>> rng = np.random.default_rng(0)
    >>> X = V[None] * (1 + 0.05 * rng.normal(size=(6, 1, 1)))
    >>> rec = MeshReconstructor(correction=False).fit(X, F, seg)
    >>> parts = {n: X[:2, seg.parts[n]] for n in seg.names}
    >>> out = rec.reconstruct(parts)
    >>> out.shape, bool(np.allclose(out, X[:2]))
    ((2, 182, 3), True)
    """

    def __init__(
        self,
        correction: bool = True,
        stitching: bool = True,
        placement: bool = True,
        align_children: bool = True,
        n_neighbors: int = 3,
        keep_bands: bool = False,
        prediction_weight: float = 0.0,
        max_training_meshes: int | None = 1000,
        epsilon: float = 1e-3,
        chunk_size: int = 32,
        n_jobs: int | None = None,
        progress: bool | None = None,
    ):
        self.correction = correction
        self.stitching = stitching
        self.placement = placement
        self.align_children = align_children
        self.n_neighbors = n_neighbors
        self.keep_bands = keep_bands
        self.prediction_weight = prediction_weight
        self.max_training_meshes = max_training_meshes
        self.epsilon = epsilon
        self.chunk_size = chunk_size
        self.n_jobs = n_jobs
        self.progress = progress

    # ------------------------------------------------------------------ fit
    def fit(self, X, faces, segmentation: Segmentation) -> MeshReconstructor:
        """Learn from the target subject's aligned training frames.

        Factorises every template-only system once (the stitching merge) and fits one
        part corrector per part.

        Parameters
        ----------
        X : array-like of shape (n_frames, 3 * n_vertices) or (n_frames, n_vertices, 3)
            Aligned training frames of the target subject (rigid placement removed).
        faces : array-like of shape (n_faces, 3)
            The subject's triangles (must equal ``segmentation.faces``).
        segmentation : Segmentation
            Parts with cylindrical overlap bands (``ValueError`` naming the part if not).

        Returns
        -------
        self
        """
        self._check_params()
        if not isinstance(segmentation, Segmentation):
            raise TypeError(
                f"segmentation must be a sklmotion Segmentation; got {type(segmentation).__name__}"
            )
        F = np.asarray(faces)
        if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer):
            raise ValueError(f"faces must be an integer array (n_faces, 3); got shape {F.shape}")
        if F.shape != segmentation.faces.shape or not np.array_equal(F, segmentation.faces):
            raise ValueError("faces differ from segmentation.faces: give the subject's faces")
        X = np.asarray(X, dtype=float) if np.ndim(X) == 3 else X
        if np.ndim(X) == 3:
            X = X.reshape(len(X), -1)
        X = validate_data(self, X, dtype=np.float64, ensure_min_samples=1)
        if X.shape[1] != 3 * segmentation.n_vertices:
            raise ValueError(
                f"X has {X.shape[1]} columns; the segmentation has {segmentation.n_vertices} "
                f"vertices ({3 * segmentation.n_vertices} columns)"
            )
        frames = X.reshape(len(X), -1, 3)
        self.segmentation_ = segmentation
        self.faces_ = F.astype(np.int64)
        self.n_vertices_ = segmentation.n_vertices
        self.stitcher_ = PartStitcher(align_children=self.align_children,
                                      epsilon=self.epsilon).fit(frames.mean(axis=0), segmentation)
        self.correctors_ = {}
        if self.correction:
            if self.n_neighbors > len(frames):
                raise ValueError(f"n_neighbors={self.n_neighbors} exceeds the {len(frames)} "
                                 "training frames")
            for name in segmentation.names:
                idx, local_faces = segmentation.submesh(name)
                fixed = _band_vertices(segmentation, name) if self.keep_bands else None
                self.correctors_[name] = PartCorrector(
                    n_neighbors=self.n_neighbors, prediction_weight=self.prediction_weight,
                    max_training_meshes=self.max_training_meshes,
                    name=name).fit(frames[:, idx], local_faces, fixed=fixed)
        return self

    _param_rules = {
        **{p: [Bool()] for p in ("correction", "stitching", "placement", "align_children",
                                 "keep_bands")},
        "n_neighbors": [Interval(numbers.Integral, 1)],
        "prediction_weight": [Interval(numbers.Real, 0, 1, closed="left")],
        "max_training_meshes": [None, Interval(numbers.Integral, 1)],
        "epsilon": [Interval(numbers.Real, 0, None, closed="neither")],
        "chunk_size": [Interval(numbers.Integral, 1)],
        "n_jobs": [None, Interval(numbers.Integral)],
        "progress": [None, Bool()],
    }

    def _check_params(self) -> None:
        check_params(self)

    # ------------------------------------------------------------------ reconstruct
    def reconstruct(
        self,
        parts: dict,
        rigid=None,
        initial_rotation=None,
        initial_translation=None,
        sequence_lengths=None,
        as_sequence: bool = False,
        fps: float = 25.0,
        align_children: bool | None = None,
    ):
        """One mesh per frame from predicted part meshes (and rigid displacements).

        Parameters
        ----------
        parts : dict
            Part name -> array ``(n_frames, n_part_vertices, 3)`` in
            ``segmentation.parts[name]`` order (``BodyPartPCA.inverse_transform_parts``).
        rigid : array-like of shape (n_frames, 6), optional
            Predicted rigid displacements ``(dT, rotation vector)``. Without it (or with
            ``placement=False``) the meshes stay in the aligned frame.
        initial_rotation, initial_translation : array-like, optional
            Placement of the first frame of each sequence (``(3, 3)`` / ``(3,)`` or one per
            sequence); default identity and zero.
        sequence_lengths : array-like of int, optional
            Lengths of stacked sequences (placement restarts at each).
        as_sequence : bool, default=False
            Return a :class:`~sklmotion.sequence.MeshSequence` with the template's faces.
        fps : float, default=25.0
            Frame rate of the returned sequence (``as_sequence=True``).
        align_children : bool or None, default=None
            Override the fitted ``align_children`` for this call: ``False`` when the
            children of ``parts`` are already placed (e.g. by
            :func:`sklmotion.evaluation.error_budget`, which places a limb where the true
            limb sits). ``None`` keeps the estimator's setting.

        Returns
        -------
        ndarray of shape (n_frames, n_vertices, 3), or MeshSequence
        """
        check_is_fitted(self, "stitcher_")
        if align_children not in (None, True, False):
            raise ValueError(f"align_children must be None or a bool; got {align_children!r}")
        align = self.stitcher_.align_children if align_children is None else align_children
        if align and not self.stitcher_.align_children:
            raise ValueError("align_children=True: this reconstructor was fitted with "
                             "align_children=False (its parts come placed)")
        parts = self.stitcher_.check_parts(parts)
        n_frames = next(iter(parts.values())).shape[0]
        starts = list(range(0, n_frames, self.chunk_size))
        chunks = ({n: p[s:s + self.chunk_size] for n, p in parts.items()} for s in starts)
        show = self.progress if self.progress is not None or len(starts) > 1 else False
        chunks = _progress(chunks, show, len(starts), "reconstruct")
        if self.n_jobs in (None, 1) or len(starts) == 1:
            pieces = [self._reconstruct_chunk(c, align) for c in chunks]
        else:
            self.stitcher_.factorize()  # once, not in every thread
            pieces = Parallel(n_jobs=self.n_jobs, prefer="threads")(
                delayed(self._reconstruct_chunk)(c, align) for c in chunks)
        out = np.concatenate([mesh for mesh, _ in pieces], axis=0)
        counts = {}  # one warning per motion, not per chunk or part
        for name, corrector in getattr(self, "correctors_", {}).items():
            n_bad = sum(bad.get(name, 0) for _, bad in pieces)
            if n_bad and corrector.warn_degenerate:
                counts[f"part {name!r}"] = (n_bad, len(corrector.faces_))
        if counts:
            warnings.warn(degenerate_triangles_message(counts, n_frames),
                          DegenerateTriangleWarning, stacklevel=user_stacklevel())
        if self.placement and rigid is not None:
            out = self._place(out, rigid, initial_rotation, initial_translation,
                              sequence_lengths)
        if not np.all(np.isfinite(out)):
            raise FloatingPointError("reconstruction produced non-finite vertices")
        if as_sequence:
            return MeshSequence(out, self.faces_, fps=fps)
        return out

    def _reconstruct_chunk(self, parts: dict, align: bool = True) -> tuple[np.ndarray, dict]:
        """The chunk's meshes and, per corrected part, its count of regularised
        triangles (warned about once for all chunks by :meth:`reconstruct`)."""
        stitcher = self.stitcher_ if align == self.stitcher_.align_children else \
            self.stitcher_.without_alignment()
        if not self.correction:
            if self.stitching:
                return stitcher.stitch(parts), {}
            return raw_merge(stitcher.place(parts), self.segmentation_), {}
        # children placed on the predicted bands, then corrected (the correction keeps a
        # part where it is), then merged without aligning again
        placed = stitcher.place(parts)
        bad = {}
        for n, p in placed.items():
            placed[n], bad[n] = self.correctors_[n].correct(p, return_n_degenerate=True,
                                                            warn=False)
        if self.stitching:
            return self.stitcher_.without_alignment().stitch(placed), bad
        return raw_merge(placed, self.segmentation_), bad

    def _place(self, out, rigid, initial_rotation, initial_translation, sequence_lengths):
        from sklmotion.rigid import RigidDisplacementEncoder

        D = np.asarray(rigid, dtype=float)
        if D.shape != (len(out), 6):
            raise ValueError(f"rigid must have shape (n_frames, 6) = ({len(out)}, 6); got "
                             f"{D.shape}")
        R, T = RigidDisplacementEncoder().integrate(D, sequence_lengths, initial_rotation,
                                                   initial_translation)
        return apply_rigid(out, R, T)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        tags.target_tags.required = False
        return tags
