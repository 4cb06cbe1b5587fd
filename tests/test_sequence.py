import numpy as np
import pytest

from sklmotion.sequence import MeshSequence, flatten_vertices, stack_sequences, unflatten_vertices

FACES = np.array([[0, 1, 2], [0, 2, 3]])


def test_flatten_round_trip_and_layout():
    v = np.random.default_rng(0).normal(size=(4, 5, 3))
    X = flatten_vertices(v)
    assert X.shape == (4, 15)
    np.testing.assert_array_equal(X[2, 3:6], v[2, 1])  # x, y, z of vertex 1, C order
    np.testing.assert_array_equal(unflatten_vertices(X, n_vertices=5), v)
    with pytest.raises(ValueError, match="expected 6 vertices"):
        unflatten_vertices(X, n_vertices=6)
    with pytest.raises(ValueError, match="3 \\* n_vertices"):
        unflatten_vertices(np.zeros((2, 7)))


def test_sequence_validates_input():
    with pytest.raises(ValueError, match="face indices"):
        MeshSequence(np.zeros((2, 3, 3)), FACES)
    for fps in (0, -25, float("inf"), float("nan"), "fast", None):
        with pytest.raises(ValueError, match="'w': fps must be a positive finite number"):
            MeshSequence(np.zeros((2, 4, 3)), FACES, fps=fps, name="w")
    with pytest.raises(ValueError, match="vertices must have shape"):
        MeshSequence(np.zeros((2, 4, 2)), FACES)


def test_indexing_keeps_per_frame_metadata_in_step():
    seq = MeshSequence(np.arange(36.0).reshape(3, 4, 3), FACES, fps=50, name="a",
                       metadata={"phase": np.array([0.0, 0.5, 1.0]), "kind": "walk"})
    sub = seq[np.array([2, 0])]
    np.testing.assert_array_equal(sub.vertices, seq.vertices[[2, 0]])
    np.testing.assert_array_equal(sub.metadata["phase"], [1.0, 0.0])
    assert sub.metadata["kind"] == "walk" and sub.fps == 50
    assert seq[1].n_frames == 1
    np.testing.assert_array_equal(MeshSequence.from_X(seq.to_X(), FACES).vertices, seq.vertices)


def test_stack_sequences_lengths_and_mismatch():
    a = MeshSequence(np.zeros((3, 4, 3)), FACES)
    b = MeshSequence(np.ones((2, 4, 3)), FACES)
    X, lengths = stack_sequences([a, b])
    assert X.shape == (5, 12) and lengths.tolist() == [3, 2]
    c = MeshSequence(np.zeros((2, 5, 3)), FACES)
    with pytest.raises(ValueError, match="5 vertices"):
        stack_sequences([a, c])
