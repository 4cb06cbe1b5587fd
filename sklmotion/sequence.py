"""The mesh-sequence container and the sklearn-side array convention.

A captured subject is one triangle mesh topology (``faces``) whose vertices move over
time: ``vertices`` has shape ``(n_frames, n_vertices, 3)``. On the scikit-learn side a
sequence is a 2-D array ``X`` with one row per frame and the frame's vertices flattened
in C order, ``X[i] = [x0, y0, z0, x1, y1, z1, ...]`` (shape ``(n_frames, 3 * n_vertices)``).
:func:`flatten_vertices` and :func:`unflatten_vertices` convert between the two.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MeshSequence", "flatten_vertices", "unflatten_vertices", "stack_sequences"]


def flatten_vertices(vertices: np.ndarray) -> np.ndarray:
    """Flatten ``(n_frames, n_vertices, 3)`` vertices to ``(n_frames, 3 * n_vertices)`` rows.

    A single frame ``(n_vertices, 3)`` gives one row.

    Examples
    --------
    >>> import numpy as np
    >>> flatten_vertices(np.arange(12.0).reshape(2, 2, 3)).shape
    (2, 6)
    """
    v = np.asarray(vertices, dtype=float)
    if v.ndim == 2 and v.shape[1] == 3:
        v = v[None]
    if v.ndim != 3 or v.shape[2] != 3:
        raise ValueError(
            f"vertices must have shape (n_frames, n_vertices, 3); got {np.shape(vertices)}"
        )
    return v.reshape(v.shape[0], -1)


def unflatten_vertices(X: np.ndarray, n_vertices: int | None = None) -> np.ndarray:
    """Reshape rows of flattened vertices back to ``(n_frames, n_vertices, 3)``.

    Parameters
    ----------
    X : array-like of shape (n_frames, 3 * n_vertices)
        One frame per row; a 1-D array is one frame.
    n_vertices : int, optional
        Expected vertex count; a mismatch raises ``ValueError``.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.random.default_rng(0).normal(size=(4, 5, 3))
    >>> bool(np.array_equal(unflatten_vertices(flatten_vertices(v)), v))
    True
    """
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[None]
    if X.ndim != 2 or X.shape[1] % 3:
        raise ValueError(
            "X must be 2-D with 3 * n_vertices columns (x, y, z per vertex); "
            f"got shape {X.shape}"
        )
    if n_vertices is not None and X.shape[1] != 3 * n_vertices:
        raise ValueError(
            f"X has {X.shape[1]} columns, i.e. {X.shape[1] // 3} vertices; "
            f"expected {n_vertices} vertices ({3 * n_vertices} columns)"
        )
    return X.reshape(X.shape[0], -1, 3)


@dataclass
class MeshSequence:
    """A temporally consistent triangle-mesh sequence: one topology, moving vertices.

    Parameters
    ----------
    vertices : ndarray of shape (n_frames, n_vertices, 3)
        Vertex positions per frame (float64).
    faces : ndarray of shape (n_faces, 3)
        Triangle vertex indices (int64), shared by every frame.
    fps : float, default=25.0
        Frame rate of the capture.
    name : str, default=""
        A label (motion kind, subject, file name).

    Examples
    --------
    >>> import numpy as np
    >>> seq = MeshSequence(np.zeros((3, 4, 3)), np.array([[0, 1, 2], [0, 2, 3]]), fps=50)
    >>> seq.n_frames, seq.n_vertices, seq.to_X().shape
    (3, 4, (3, 12))
    """

    vertices: np.ndarray
    faces: np.ndarray
    fps: float = 25.0
    name: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        if v.ndim == 2 and v.shape[1] == 3:
            v = v[None]
        if v.ndim != 3 or v.shape[2] != 3:
            raise ValueError(
                f"MeshSequence {self.name!r}: vertices must have shape "
                f"(n_frames, n_vertices, 3); got {np.shape(self.vertices)}"
            )
        f = np.asarray(self.faces)
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(
                f"MeshSequence {self.name!r}: faces must have shape (n_faces, 3); got {f.shape}"
            )
        if f.size and not np.issubdtype(f.dtype, np.integer):
            if not np.all(np.equal(np.mod(f, 1), 0)):
                raise ValueError(f"MeshSequence {self.name!r}: faces must be integer indices")
        f = f.astype(np.int64)
        if f.size and (f.min() < 0 or f.max() >= v.shape[1]):
            raise ValueError(
                f"MeshSequence {self.name!r}: face indices must lie in [0, {v.shape[1] - 1}]; "
                f"found range [{f.min()}, {f.max()}]"
            )
        try:
            fps = float(self.fps)
        except (TypeError, ValueError):
            fps = float("nan")
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"MeshSequence {self.name!r}: fps must be a positive finite "
                             f"number; got {self.fps!r}")
        self.vertices = v
        self.faces = f
        self.fps = fps

    @property
    def n_frames(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[1])

    @property
    def duration(self) -> float:
        """Length in seconds (``n_frames / fps``)."""
        return self.n_frames / self.fps

    def to_X(self) -> np.ndarray:
        """The sklearn-side 2-D array, one flattened frame per row."""
        return flatten_vertices(self.vertices)

    @classmethod
    def from_X(
        cls, X: np.ndarray, faces: np.ndarray, fps: float = 25.0, name: str = ""
    ) -> MeshSequence:
        """Build a sequence from rows of flattened vertices and the shared faces."""
        return cls(unflatten_vertices(X), faces, fps=fps, name=name)

    def __getitem__(self, index) -> MeshSequence:
        """Frames by index, slice or index array, as a new sequence with the same faces.

        Metadata arrays with one entry per frame (first axis of length ``n_frames``, e.g.
        ``"phase"``) are indexed with the frames; other entries are copied.
        """
        if isinstance(index, (int, np.integer)):
            index = [index]
        v = self.vertices[index]
        meta = {}
        for key, value in self.metadata.items():
            if isinstance(value, np.ndarray) and value.ndim >= 1 and len(value) == self.n_frames:
                value = value[index]
            meta[key] = value
        return MeshSequence(v, self.faces, fps=self.fps, name=self.name, metadata=meta)

    def __len__(self) -> int:
        return self.n_frames

    def __repr__(self) -> str:
        return (
            f"MeshSequence(name={self.name!r}, n_frames={self.n_frames}, "
            f"n_vertices={self.n_vertices}, n_faces={len(self.faces)}, fps={self.fps:g})"
        )


def stack_sequences(sequences: list[MeshSequence]) -> tuple[np.ndarray, np.ndarray]:
    """Stack several sequences of one subject into one X and their lengths.

    Returns
    -------
    X : ndarray of shape (sum of n_frames, 3 * n_vertices)
    sequence_lengths : ndarray of int, one entry per sequence
        The sklearn-side way to mark sequence boundaries in a stacked X (see
        :class:`sklmotion.rigid.RigidDisplacementEncoder`).
    """
    if not sequences:
        raise ValueError("stack_sequences needs at least one sequence")
    n_v = sequences[0].n_vertices
    for s in sequences:
        if s.n_vertices != n_v:
            raise ValueError(
                f"sequence {s.name!r} has {s.n_vertices} vertices; the first has {n_v}"
            )
    X = np.vstack([s.to_X() for s in sequences])
    lengths = np.array([s.n_frames for s in sequences], dtype=np.int64)
    return X, lengths
