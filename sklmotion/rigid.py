"""The rigid part of a pose: frame-to-frame rigid displacements and aligned shapes.

Paper sec. 4. Every frame ``x_i`` (``n_vertices x 3``) of a subject is
aligned by Procrustes (rotation + translation, no scale) to the subject's reference shape
``ref``, giving its *placement* ``(R_i, T_i)`` with ``x_i ~= ref @ R_i.T + T_i`` and its
*aligned shape* ``(x_i - T_i) @ R_i`` (that is, ``R_i^T (x_i - T_i)`` per vertex). The
rigid pose of frame ``i`` is its displacement since frame ``i - 1`` of the same sequence,
expressed in the previous frame's coordinates::

    dR_i = R_{i-1}^T R_i          dT_i = R_{i-1}^T (T_i - T_{i-1})

encoded as 6 numbers ``(dT_i, h_i)`` with ``h_i`` the rotation vector of ``dR_i``. The
first frame of each sequence has zero displacement. Decoding integrates
``R_i = R_{i-1} dR_i``, ``T_i = T_{i-1} + R_{i-1} dT_i`` from an initial placement.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from sklmotion._validation import Options, check_params
from sklmotion.procrustes import generalized_procrustes, rigid_align

__all__ = ["RigidDisplacementEncoder", "rigid_displacements", "integrate_displacements",
           "check_sequence_lengths", "sequence_starts"]

N_RIGID = 6
RIGID_FEATURE_NAMES = ("dtx", "dty", "dtz", "h1", "h2", "h3")
MIN_VERTICES = 1


def check_sequence_lengths(sequence_lengths, n_rows: int) -> np.ndarray:
    """Validate ``sequence_lengths`` against ``n_rows``; ``None`` means one sequence.

    Returns
    -------
    ndarray of int64
        One positive length per sequence, summing to ``n_rows``.

    Examples
    --------
    >>> check_sequence_lengths([3, 2], 5)
    array([3, 2])
    >>> check_sequence_lengths(None, 4)
    array([4])
    """
    if sequence_lengths is None:
        return np.array([n_rows], dtype=np.int64)
    lengths = np.asarray(sequence_lengths)
    if lengths.ndim == 0:
        lengths = lengths[None]
    if lengths.ndim != 1 or lengths.size == 0:
        raise ValueError(
            "sequence_lengths must be a 1-D list of ints, one per sequence; got shape "
            f"{lengths.shape}")
    if not (np.issubdtype(lengths.dtype, np.integer)
            or (np.issubdtype(lengths.dtype, np.floating)
                and np.all(np.isfinite(lengths)) and np.all(lengths == np.round(lengths)))):
        raise ValueError(f"sequence_lengths must be integers; got {lengths.tolist()}")
    lengths = lengths.astype(np.int64)
    if np.any(lengths <= 0):
        bad = int(np.argmax(lengths <= 0))
        raise ValueError(
            f"sequence_lengths must be positive; sequence {bad} has length {lengths[bad]}")
    if lengths.sum() != n_rows:
        raise ValueError(
            f"sequence_lengths sum to {int(lengths.sum())} but X has {n_rows} rows (frames); "
            "give one length per stacked sequence")
    return lengths


def sequence_starts(lengths: np.ndarray) -> np.ndarray:
    """Row index of the first frame of each sequence.

    Examples
    --------
    >>> sequence_starts(np.array([3, 2, 4]))
    array([0, 3, 5])
    """
    return np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)


def rigid_displacements(R, T, sequence_lengths=None) -> np.ndarray:
    """Frame-to-frame displacements ``(dT, h)`` from absolute placements ``(R_i, T_i)``.

    ``dR_i = R_{i-1}^T R_i``, ``dT_i = R_{i-1}^T (T_i - T_{i-1})``, ``h_i`` the rotation
    vector of ``dR_i``; zero for the first frame of each sequence.

    Parameters
    ----------
    R : array-like of shape (n_frames, 3, 3)
    T : array-like of shape (n_frames, 3)
    sequence_lengths : array-like of int, optional
        ``None`` means one sequence.

    Returns
    -------
    ndarray of shape (n_frames, 6)
        ``(dtx, dty, dtz, h1, h2, h3)`` per frame.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> R = Rotation.from_rotvec([[0, 0, 0], [0, 0, 0.5]]).as_matrix()
    >>> rigid_displacements(R, np.array([[0, 0, 0], [1.0, 0, 0]])).round(3) + 0.0
    array([[0. , 0. , 0. , 0. , 0. , 0. ],
           [1. , 0. , 0. , 0. , 0. , 0.5]])
    """
    R = np.asarray(R, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if R.ndim != 3 or R.shape[1:] != (3, 3) or T.shape != (len(R), 3):
        raise ValueError(
            f"R must have shape (n_frames, 3, 3) and T (n_frames, 3); got {R.shape} and "
            f"{T.shape}")
    lengths = check_sequence_lengths(sequence_lengths, len(R))
    R_prev = np.concatenate([R[:1], R[:-1]])
    T_prev = np.concatenate([T[:1], T[:-1]])
    dR = np.matmul(R_prev.transpose(0, 2, 1), R)  # R_{i-1}^T R_i
    dT = np.einsum("fba,fb->fa", R_prev, T - T_prev)  # R_{i-1}^T (T_i - T_{i-1})
    out = np.hstack([dT, Rotation.from_matrix(dR).as_rotvec()])
    out[sequence_starts(lengths)] = 0.0
    return out


def integrate_displacements(
    displacements, sequence_lengths=None, initial_rotation=None, initial_translation=None
) -> tuple[np.ndarray, np.ndarray]:
    """Absolute placements integrated from displacements ``(n_frames, 6)``.

    ``R_i = R_{i-1} dR_i`` and ``T_i = T_{i-1} + R_{i-1} dT_i``; the first frame of each
    sequence is placed at the initial placement (its own displacement, zero when encoded
    by :func:`rigid_displacements`, is not used). Inverse of :func:`rigid_displacements`.

    Parameters
    ----------
    displacements : array-like of shape (n_frames, 6)
        ``(dtx, dty, dtz, h1, h2, h3)`` rows.
    sequence_lengths : array-like of int, optional
        ``None`` means one sequence.
    initial_rotation : array-like of shape (3, 3) or (n_sequences, 3, 3), optional
        Rotation of each sequence's first frame. Default: identity.
    initial_translation : array-like of shape (3,) or (n_sequences, 3), optional
        Translation of each sequence's first frame. Default: zero.

    Returns
    -------
    R : ndarray of shape (n_frames, 3, 3)
    T : ndarray of shape (n_frames, 3)

    Examples
    --------
    >>> import numpy as np
    >>> D = np.array([[0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, np.pi / 2], [1.0, 0, 0, 0, 0, 0]])
    >>> R, T = integrate_displacements(D)  # one step along x, turn left, one step ahead
    >>> np.round(T, 6) + 0.0
    array([[0., 0., 0.],
           [1., 0., 0.],
           [1., 1., 0.]])
    """
    D = np.asarray(displacements, dtype=np.float64)
    if D.ndim != 2 or D.shape[1] != N_RIGID:
        raise ValueError(f"displacements must have shape (n_frames, 6); got {D.shape}")
    if not np.all(np.isfinite(D)):
        row = int(np.argmax(~np.isfinite(D).all(axis=1)))
        raise ValueError(f"displacements contain NaN or inf (row {row})")
    lengths = check_sequence_lengths(sequence_lengths, len(D))
    R0, T0 = _initial_placement(initial_rotation, initial_translation, len(lengths))
    dR = Rotation.from_rotvec(D[:, 3:]).as_matrix()
    dT = D[:, :3]
    R = np.empty((len(D), 3, 3))
    T = np.empty((len(D), 3))
    for s, (start, n) in enumerate(zip(sequence_starts(lengths), lengths, strict=True)):
        R[start], T[start] = R0[s], T0[s]
        for i in range(start + 1, start + n):
            R[i] = R[i - 1] @ dR[i]
            T[i] = T[i - 1] + R[i - 1] @ dT[i]
    return R, T


class RigidDisplacementEncoder(TransformerMixin, BaseEstimator):
    """Encode a mesh sequence as frame-to-frame rigid displacements plus aligned shapes.

    Input ``X`` follows the package convention: one row per frame, the frame's vertices
    flattened in C order (``x0, y0, z0, x1, ...``), shape ``(n_frames, 3 * n_vertices)``.
    Several sequences of one subject may be stacked row-wise; ``sequence_lengths`` (one
    int per sequence, summing to the number of rows) marks their boundaries, ``None``
    meaning one sequence.

    The output of :meth:`transform` has ``6 + 3 * n_vertices`` columns: the displacement
    ``(dtx, dty, dtz, h1, h2, h3)`` of the frame since the previous frame of its sequence
    (translation and rotation vector, in the previous frame's coordinates; zero for the
    first frame of each sequence), then the frame's vertices aligned to the reference
    (``x0, y0, z0, ...``), see :meth:`get_feature_names_out`.

    Read more in the user guide (data and features) and ``docs/architecture.md``.

    Parameters
    ----------
    reference : {"first", "procrustes_mean"}, default="first"
        The subject's reference shape: the first frame of ``X`` passed to :meth:`fit`, or
        the generalized-Procrustes mean of all its frames (rigid, no scale; see
        :func:`sklmotion.procrustes.generalized_procrustes`). Either way the reference is
        placed deterministically: translated so that its vertex centroid is the origin,
        keeping the orientation of the first frame of ``X`` (so the capture's axes, z up,
        carry over to the aligned shapes). The placement ``(R_i, T_i)`` of a frame is
        thus its rotation relative to the first frame's orientation and ``T_i`` is its
        vertex centroid.

    Attributes
    ----------
    reference_ : ndarray of shape (n_vertices, 3)
        The centred reference shape every frame is aligned to.
    n_vertices_ : int
        Vertex count of the subject.
    n_features_in_ : int
        ``3 * n_vertices_``.
    feature_names_in_ : ndarray of str
        Column names of ``X`` when it was a DataFrame with string column names.

    Notes
    -----
    Metadata routing: ``fit``, ``transform`` (and ``fit_transform``) accept
    ``sequence_lengths``; ``inverse_transform`` accepts ``sequence_lengths``,
    ``initial_rotation`` and ``initial_translation``. These are *requested by default*
    (class-level ``__metadata_request__*``, like ``GroupKFold`` requests ``groups``), so
    with ``sklearn.set_config(enable_metadata_routing=True)`` a
    ``Pipeline.fit(X, sequence_lengths=...)`` / ``Pipeline.transform(X,
    sequence_lengths=...)`` routes them here without further calls;
    ``set_fit_request`` / ``set_transform_request`` / ``set_inverse_transform_request``
    change that as usual. Routing of ``transform`` and ``inverse_transform`` parameters
    through a ``Pipeline`` needs scikit-learn >= 1.4 (tested with 1.9.1). Without
    routing enabled, a ``Pipeline`` passes ``rigid__sequence_lengths=...`` to ``fit`` only,
    and its ``transform`` cannot pass it at all: call the encoder directly then.

    With fewer than 3 vertices, or all vertices collinear, the rotation is not unique
    (Procrustes returns one of the equivalent ones; the round trip stays exact). Meshes
    always have enough vertices; any multiple of 3 columns is accepted.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> rng = np.random.default_rng(0)
    >>> shape = rng.normal(size=(20, 3))
    >>> shape -= shape.mean(axis=0)
    >>> turns = Rotation.from_euler("z", np.linspace(0, 1, 5)[:, None]).as_matrix()
    >>> X = np.stack([shape @ R.T + [0.1 * i, 0, 0] for i, R in enumerate(turns)])
    >>> X = X.reshape(5, -1)
    >>> enc = RigidDisplacementEncoder().fit(X)
    >>> Z = enc.transform(X)
    >>> Z.shape
    (5, 66)
    >>> np.round(Z[1, :6], 3) + 0.0  # moved 0.1 along x and turned 0.25 rad about z
    array([0.1 , 0.  , 0.  , 0.  , 0.  , 0.25])
    >>> R, T = enc.placements(X)
    >>> back = enc.inverse_transform(Z, initial_rotation=R[0], initial_translation=T[0])
    >>> bool(np.allclose(back, X))
    True
    """

    __metadata_request__fit = {"sequence_lengths": True}
    __metadata_request__transform = {"sequence_lengths": True}
    __metadata_request__inverse_transform = {
        "sequence_lengths": True, "initial_rotation": True, "initial_translation": True,
    }

    def __init__(self, reference: str = "first"):
        self.reference = reference

    # ------------------------------------------------------------------ validation
    _param_rules = {"reference": [Options("first", "procrustes_mean")]}

    def _check_params(self) -> None:
        check_params(self)

    def _vertex_count(self, n_features: int) -> int:
        if n_features % 3 or n_features // 3 < MIN_VERTICES:
            raise ValueError(
                f"X has {n_features} feature(s) (columns); RigidDisplacementEncoder needs "
                f"x, y, z per vertex, i.e. 3 * n_vertices columns with n_vertices >= "
                f"{MIN_VERTICES} (see sklmotion.sequence.flatten_vertices)")
        return n_features // 3

    def _validate_frames(self, X, reset: bool) -> np.ndarray:
        """Validated ``(n_frames, n_vertices, 3)`` float64 view of ``X``."""
        if not reset:
            check_is_fitted(self)
            n_cols = _n_columns(X)
            if n_cols is not None and n_cols != self.n_features_in_:
                raise ValueError(
                    f"X has {n_cols} features, but {type(self).__name__} is expecting "
                    f"{self.n_features_in_} features as input: {n_cols / 3:g} vertices per "
                    f"frame, but the encoder was fitted on a subject with {self.n_vertices_} "
                    "vertices")
        X = validate_data(self, X, reset=reset, dtype=np.float64, ensure_min_samples=1)
        n_vertices = self._vertex_count(X.shape[1])
        return X.reshape(X.shape[0], n_vertices, 3)

    # ------------------------------------------------------------------ fitting
    def fit(self, X, y=None, sequence_lengths=None):
        """Learn the subject's reference shape.

        Parameters
        ----------
        X : array-like of shape (n_frames, 3 * n_vertices)
            Frames of one subject, one flattened frame per row.
        y : None
            Ignored.
        sequence_lengths : array-like of int, optional
            Lengths of the stacked sequences (validated; the reference does not depend on
            the boundaries).

        Returns
        -------
        self
        """
        self._check_params()
        frames = self._validate_frames(X, reset=True)
        check_sequence_lengths(sequence_lengths, len(frames))
        if self.reference == "first":
            reference = frames[0]
        else:
            reference = generalized_procrustes(frames)  # in the first frame's placement
        self.reference_ = reference - reference.mean(axis=0)
        self.n_vertices_ = frames.shape[1]
        return self

    # ------------------------------------------------------------------ encoding
    def _placements(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return rigid_align(self.reference_, frames)

    def placements(self, X, sequence_lengths=None) -> tuple[np.ndarray, np.ndarray]:
        """Absolute placement of every frame relative to the reference.

        Parameters
        ----------
        X : array-like of shape (n_frames, 3 * n_vertices)
        sequence_lengths : array-like of int, optional
            Validated only: placements do not depend on sequence boundaries.

        Returns
        -------
        R : ndarray of shape (n_frames, 3, 3)
            Rotations, ``frame ~= reference_ @ R[i].T + T[i]``.
        T : ndarray of shape (n_frames, 3)
            Translations (the frames' vertex centroids).
        """
        frames = self._validate_frames(X, reset=False)
        check_sequence_lengths(sequence_lengths, len(frames))
        return self._placements(frames)

    def initial_placements(self, X, sequence_lengths=None) -> tuple[np.ndarray, np.ndarray]:
        """Placement of the first frame of each sequence: what decoding starts from.

        Returns
        -------
        R : ndarray of shape (n_sequences, 3, 3)
        T : ndarray of shape (n_sequences, 3)
        """
        frames = self._validate_frames(X, reset=False)
        lengths = check_sequence_lengths(sequence_lengths, len(frames))
        R, T = self._placements(frames[sequence_starts(lengths)])
        return R, T

    def transform(self, X, sequence_lengths=None) -> np.ndarray:
        """Rigid displacement (6 numbers) and aligned vertices of every frame.

        Parameters
        ----------
        X : array-like of shape (n_frames, 3 * n_vertices)
        sequence_lengths : array-like of int, optional
            Lengths of the stacked sequences; ``None`` means one sequence. The first frame
            of each sequence gets a zero displacement.

        Returns
        -------
        Z : ndarray of shape (n_frames, 6 + 3 * n_vertices)
            ``[dtx, dty, dtz, h1, h2, h3, x0, y0, z0, x1, ...]`` per frame.
        """
        frames = self._validate_frames(X, reset=False)
        lengths = check_sequence_lengths(sequence_lengths, len(frames))
        R, T = self._placements(frames)
        aligned = np.matmul(frames - T[:, None, :], R)  # R^T (x - T) per vertex
        Z = np.empty((len(frames), N_RIGID + frames[0].size))
        Z[:, :N_RIGID] = rigid_displacements(R, T, lengths)
        Z[:, N_RIGID:] = aligned.reshape(len(frames), -1)
        return Z

    def fit_transform(self, X, y=None, sequence_lengths=None) -> np.ndarray:
        """Fit the reference on ``X`` and encode ``X`` (passing ``sequence_lengths`` to both).

        Returns
        -------
        Z : ndarray of shape (n_frames, 6 + 3 * n_vertices)
        """
        return self.fit(X, sequence_lengths=sequence_lengths).transform(
            X, sequence_lengths=sequence_lengths)

    # ------------------------------------------------------------------ decoding
    def integrate(
        self, displacements, sequence_lengths=None, initial_rotation=None,
        initial_translation=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Absolute placements integrated from displacements; see
        :func:`integrate_displacements` (needs no fitting)."""
        return integrate_displacements(displacements, sequence_lengths, initial_rotation,
                                       initial_translation)

    def inverse_transform(
        self, Z, sequence_lengths=None, initial_rotation=None, initial_translation=None
    ) -> np.ndarray:
        """Placed frames from displacements and aligned vertices.

        Parameters
        ----------
        Z : array-like of shape (n_frames, 6 + 3 * n_vertices)
            Output of :meth:`transform` (or a prediction of it).
        sequence_lengths : array-like of int, optional
            Lengths of the stacked sequences; ``None`` means one sequence.
        initial_rotation : array-like of shape (3, 3) or (n_sequences, 3, 3), optional
            Rotation of the first frame of each sequence (see :meth:`initial_placements`).
            Default: identity, i.e. the reference's orientation.
        initial_translation : array-like of shape (3,) or (n_sequences, 3), optional
            Translation of the first frame of each sequence. Default: zero, i.e. the
            reference placement (centroid at the origin).

        Returns
        -------
        X : ndarray of shape (n_frames, 3 * n_vertices)
            Placed vertices, flattened, one frame per row.
        """
        check_is_fitted(self)
        Z = np.asarray(Z, dtype=np.float64)
        n_cols = N_RIGID + 3 * self.n_vertices_
        if Z.ndim != 2 or Z.shape[1] != n_cols or len(Z) == 0:
            raise ValueError(
                f"Z must have shape (n_frames >= 1, 6 + 3 * n_vertices) = (n, {n_cols}) for "
                f"the fitted subject of {self.n_vertices_} vertices; got shape {Z.shape}")
        if not np.all(np.isfinite(Z)):
            row = int(np.argmax(~np.isfinite(Z).all(axis=1)))
            raise ValueError(f"Z contains NaN or inf (row {row})")
        R, T = self.integrate(Z[:, :N_RIGID], sequence_lengths, initial_rotation,
                              initial_translation)
        aligned = Z[:, N_RIGID:].reshape(len(Z), self.n_vertices_, 3)
        # apply_rigid(aligned, R, T), as a batched matmul (4x faster than its einsum here)
        placed = np.matmul(aligned, R.transpose(0, 2, 1)) + T[:, None, :]
        return placed.reshape(len(Z), -1)

    # ------------------------------------------------------------------ sklearn API
    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        """``dtx, dty, dtz, h1, h2, h3, x0, y0, z0, x1, ...`` (vertex index after the axis).

        Parameters
        ----------
        input_features : array-like of str, optional
            Checked against the fitted input (count, and names if fitted on a DataFrame);
            the output names do not depend on them.

        Returns
        -------
        ndarray of str of shape (6 + 3 * n_vertices,)
        """
        check_is_fitted(self)
        if input_features is not None:
            input_features = np.asarray(input_features, dtype=object)
            if len(input_features) != self.n_features_in_:
                raise ValueError(
                    f"input_features has {len(input_features)} names; expected "
                    f"{self.n_features_in_}")
            fitted = getattr(self, "feature_names_in_", None)
            if fitted is not None and not np.array_equal(input_features, fitted):
                raise ValueError("input_features is not equal to feature_names_in_")
        vertex_names = [f"{axis}{v}" for v in range(self.n_vertices_) for axis in "xyz"]
        return np.asarray(list(RIGID_FEATURE_NAMES) + vertex_names, dtype=object)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = False
        tags.transformer_tags.preserves_dtype = ["float64"]
        return tags


def _n_columns(X) -> int | None:
    """Column count of a 2-D array-like or DataFrame without converting it, else None."""
    shape = getattr(X, "shape", None)
    if isinstance(shape, tuple) and len(shape) == 2:
        return int(shape[1])
    return None


def _initial_placement(rotation, translation, n_sequences: int):
    """Broadcast the initial placement to ``(n_sequences, 3, 3)`` and ``(n_sequences, 3)``."""
    R0 = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    T0 = np.zeros(3) if translation is None else np.asarray(translation, dtype=np.float64)
    if R0.shape == (3, 3):
        R0 = np.broadcast_to(R0, (n_sequences, 3, 3))
    if T0.shape == (3,):
        T0 = np.broadcast_to(T0, (n_sequences, 3))
    if R0.shape != (n_sequences, 3, 3):
        raise ValueError(
            f"initial_rotation must have shape (3, 3) or ({n_sequences}, 3, 3) for "
            f"{n_sequences} sequence(s); got {np.shape(rotation)}")
    if T0.shape != (n_sequences, 3):
        raise ValueError(
            f"initial_translation must have shape (3,) or ({n_sequences}, 3) for "
            f"{n_sequences} sequence(s); got {np.shape(translation)}")
    if not (np.all(np.isfinite(R0)) and np.all(np.isfinite(T0))):
        raise ValueError("initial_rotation and initial_translation must be finite")
    orthogonal = np.allclose(np.einsum("sba,sbc->sac", R0, R0), np.eye(3), atol=1e-6)
    if not orthogonal or not np.allclose(np.linalg.det(R0), 1.0, atol=1e-6):
        raise ValueError("initial_rotation must hold proper rotation matrices (R^T R = I, "
                         "det R = +1)")
    return R0, T0
