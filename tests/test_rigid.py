"""Tests of RigidDisplacementEncoder: round trips, rigid invariance, known displacements,
stacked sequences, metadata routing through a Pipeline, estimator checks, persistence."""

from __future__ import annotations

import joblib
import numpy as np
import pytest
import sklearn
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import FunctionTransformer
from sklearn.utils.estimator_checks import parametrize_with_checks

from sklmotion.procrustes import generalized_procrustes
from sklmotion.rigid import (
    RigidDisplacementEncoder,
    check_sequence_lengths,
    integrate_displacements,
    rigid_displacements,
)

N_V = 12


def rigid_sequence(n_frames: int, n_vertices: int = N_V, seed: int = 0, noise: float = 0.05):
    """A shape that deforms a little and moves along a random rigid trajectory.

    Returns the flattened frames and the true placements (R, T) applied to each frame.
    """
    rng = np.random.default_rng(seed)
    shape = rng.normal(size=(n_vertices, 3)) * [0.3, 0.2, 0.9]
    R = Rotation.from_rotvec(rng.normal(scale=1.0, size=(n_frames, 3))).as_matrix()
    T = rng.normal(scale=2.0, size=(n_frames, 3))
    local = shape + noise * rng.normal(size=(n_frames, n_vertices, 3))
    frames = np.einsum("fpb,fab->fpa", local, R) + T[:, None]
    return frames.reshape(n_frames, -1), R, T


# ----------------------------------------------------------------------------- estimator checks

_COLUMNS = ("the check's random X has {} columns, not x, y, z per vertex (3 * n_vertices); "
            "tested on mesh data in test_common_properties_on_mesh_data")
_ROWS = ("rows of a sequence are not independent: each frame's displacement is relative to "
         "the previous row, so reordering or subsetting rows changes it")


def _expected_failed_checks(estimator):
    return {
        "check_estimators_overwrite_params": _COLUMNS.format(2),
        "check_estimators_fit_returns_self": _COLUMNS.format(2),
        "check_readonly_memmap_input": _COLUMNS.format(2),
        "check_n_features_in_after_fitting": _COLUMNS.format(4),
        "check_positive_only_tag_during_fit": _COLUMNS.format(4) + " (iris)",
        "check_estimators_dtypes": _COLUMNS.format(5),
        "check_dtype_object": _COLUMNS.format(10),
        "check_fit2d_1sample": _COLUMNS.format(10),
        "check_fit_idempotent": _COLUMNS.format(2),
        "check_fit_check_is_fitted": _COLUMNS.format(2),
        "check_n_features_in": _COLUMNS.format(2),
        "check_methods_sample_order_invariance": _ROWS,
        "check_methods_subset_invariance": _ROWS,
    }


@parametrize_with_checks(
    [RigidDisplacementEncoder(), RigidDisplacementEncoder(reference="procrustes_mean")],
    expected_failed_checks=_expected_failed_checks,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


@pytest.mark.parametrize("reference", ["first", "procrustes_mean"])
def test_common_properties_on_mesh_data(reference):
    """What the column-count-skipped checks assert, on valid (3 * n_vertices) data."""
    X, _, _ = rigid_sequence(6)
    enc = RigidDisplacementEncoder(reference=reference)
    params = enc.get_params()
    with pytest.raises(NotFittedError):
        enc.transform(X)
    assert enc.fit(X) is enc  # fit returns self
    assert enc.get_params() == params  # parameters not overwritten
    assert enc.n_features_in_ == X.shape[1] and enc.n_vertices_ == N_V
    Z = enc.transform(X)
    assert np.array_equal(enc.fit(X).transform(X), Z)  # idempotent fit
    for dtype in (np.float32, np.int64, object):  # dtypes / object arrays of numbers
        Xd = np.round(X * 100).astype(dtype)
        Zd = clone(enc).fit(Xd).transform(Xd)
        assert Zd.dtype == np.float64 and np.all(np.isfinite(Zd))
    X_ro = X.copy()
    X_ro.setflags(write=False)  # read-only input (memmap)
    assert np.array_equal(clone(enc).fit(X_ro).transform(X_ro), Z)
    one = clone(enc).fit(X[:1])  # one sample is a valid sequence
    assert np.array_equal(one.transform(X[:1])[0, :6], np.zeros(6))
    with pytest.raises(ValueError, match=r"X has 33 features, but RigidDisplacementEncoder "
                                         r"is expecting 36 features as input"):
        enc.transform(X[:, :33])


# ----------------------------------------------------------------------------- round trip


@st.composite
def stacked_sequences(draw):
    lengths = draw(st.lists(st.integers(1, 6), min_size=1, max_size=3))
    seed = draw(st.integers(0, 2**31 - 1))
    n_vertices = draw(st.integers(3, 15))
    scale = draw(st.sampled_from([1e-2, 1.0, 1e3]))
    parts = [rigid_sequence(n, n_vertices, seed + k)[0] * scale for k, n in enumerate(lengths)]
    return np.vstack(parts), lengths, seed


@settings(max_examples=40, deadline=None)
@given(data=stacked_sequences(), reference=st.sampled_from(["first", "procrustes_mean"]))
def test_encode_decode_round_trip(data, reference):
    X, lengths, _ = data
    enc = RigidDisplacementEncoder(reference=reference).fit(X, sequence_lengths=lengths)
    Z = enc.transform(X, sequence_lengths=lengths)
    R0, T0 = enc.initial_placements(X, sequence_lengths=lengths)
    back = enc.inverse_transform(Z, sequence_lengths=lengths,
                                 initial_rotation=R0, initial_translation=T0)
    assert np.max(np.abs(back - X)) <= 1e-6 * np.max(np.abs(X))
    # The integrated placements are the Procrustes placements of every frame.
    R, T = enc.integrate(Z[:, :6], lengths, R0, T0)
    R_true, T_true = enc.placements(X)
    assert np.allclose(R, R_true, atol=1e-8)
    assert np.allclose(T, T_true, atol=1e-8 * np.max(np.abs(X)))


@settings(max_examples=40, deadline=None)
@given(data=stacked_sequences(), rotvec=st.tuples(*[st.floats(-3, 3)] * 3),
       shift=st.tuples(*[st.floats(-100, 100)] * 3))
def test_rigidly_moved_copy_gives_identical_features(data, rotvec, shift):
    X, lengths, _ = data
    Q = Rotation.from_rotvec(rotvec).as_matrix()
    n = len(X)
    moved = (X.reshape(n, -1, 3) @ Q.T + np.asarray(shift)).reshape(n, -1)
    enc = RigidDisplacementEncoder().fit(X)
    Z = enc.transform(X, sequence_lengths=lengths)
    Z_moved = enc.transform(moved, sequence_lengths=lengths)
    scale = max(1.0, np.max(np.abs(X)), np.max(np.abs(shift)))
    assert np.allclose(Z_moved[:, 6:], Z[:, 6:], rtol=0, atol=1e-8 * scale)  # aligned shapes
    assert np.allclose(Z_moved[:, :3], Z[:, :3], rtol=0, atol=1e-8 * scale)  # dT
    assert np.allclose(Z_moved[:, 3:6], Z[:, 3:6], rtol=0, atol=1e-7)  # h
    R, T = enc.placements(X)
    R_m, T_m = enc.placements(moved)
    assert np.allclose(R_m, Q @ R, atol=1e-8)
    assert np.allclose(T_m, T @ Q.T + shift, atol=1e-8 * scale)


@settings(max_examples=40, deadline=None)
@given(lengths=st.lists(st.integers(1, 8), min_size=1, max_size=4), seed=st.integers(0, 10**6),
       big=st.booleans())
def test_integrate_inverts_rigid_displacements(lengths, seed, big):
    # Arbitrary absolute placements, including rotations of nearly pi between frames.
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    rotvecs = rng.normal(size=(n, 3))
    if big:
        rotvecs *= (np.pi - 1e-3) / np.linalg.norm(rotvecs, axis=1, keepdims=True)
    R = Rotation.from_rotvec(rotvecs).as_matrix()
    T = rng.normal(scale=10, size=(n, 3))
    D = rigid_displacements(R, T, lengths)
    starts = np.cumsum([0, *lengths[:-1]])
    assert np.array_equal(D[starts], np.zeros((len(lengths), 6)))
    R_back, T_back = integrate_displacements(D, lengths, R[starts], T[starts])
    assert np.allclose(R_back, R, atol=1e-9)
    assert np.allclose(T_back, T, atol=1e-8)


# ----------------------------------------------------------------------------- known values


def test_displacements_match_independent_computation():
    X, R_true, T_true = rigid_sequence(8, noise=0.0)
    enc = RigidDisplacementEncoder().fit(X)
    Z = enc.transform(X)
    # With no deformation the placements relative to frame 0 are known exactly:
    # frame_i = R_i R_0^T (frame_0 - c_0) + T_i', so the encoder's R_i = R_true_i R_true_0^T.
    rel = Rotation.from_matrix(R_true) * Rotation.from_matrix(R_true[0]).inv()
    centroids = X.reshape(8, -1, 3).mean(axis=1)
    for i in range(1, 8):
        d_rot = rel[i - 1].inv() * rel[i]
        assert np.allclose(Z[i, 3:6], d_rot.as_rotvec(), atol=1e-10)
        assert np.allclose(Z[i, :3], rel[i - 1].inv().apply(centroids[i] - centroids[i - 1]),
                           atol=1e-10)
    assert np.array_equal(Z[0, :6], np.zeros(6))
    # Every aligned frame is the reference itself.
    aligned = Z[:, 6:].reshape(8, -1, 3)
    assert np.allclose(aligned, enc.reference_[None], atol=1e-10)


def test_constant_turn_and_forward_step_in_body_frame():
    # Walking forward 0.1 per frame while turning 0.2 rad per frame about z: in the
    # previous frame's coordinates every step is the same (dT = forward, h = 0.2 z).
    rng = np.random.default_rng(3)
    shape = rng.normal(size=(30, 3))
    shape -= shape.mean(axis=0)
    heading = Rotation.from_euler("z", 0.2 * np.arange(10)[:, None])
    position = np.cumsum(np.vstack([[0, 0, 0], heading[:-1].apply([0, 0.1, 0])]), axis=0)
    X = np.stack([heading[i].apply(shape) + position[i] for i in range(10)]).reshape(10, -1)
    Z = RigidDisplacementEncoder().fit(X).transform(X)
    assert np.allclose(Z[1:, :3], [0, 0.1, 0], atol=1e-12)
    assert np.allclose(Z[1:, 3:6], [0, 0, 0.2], atol=1e-12)


def test_reference_placement_is_documented_one():
    X, _, _ = rigid_sequence(5, seed=4)
    frames = X.reshape(5, -1, 3)
    first = RigidDisplacementEncoder().fit(X)
    assert np.allclose(first.reference_, frames[0] - frames[0].mean(axis=0), atol=1e-14)
    gpa = RigidDisplacementEncoder(reference="procrustes_mean").fit(X)
    mean = generalized_procrustes(frames)
    assert np.allclose(gpa.reference_, mean - mean.mean(axis=0), atol=1e-14)
    assert np.allclose(gpa.reference_.mean(axis=0), 0, atol=1e-14)
    # The mean beats the first frame as a reference: smaller total aligned residual.
    res = [np.sum((e.transform(X)[:, 6:].reshape(5, -1, 3) - e.reference_) ** 2)
           for e in (first, gpa)]
    assert res[1] < res[0]


def test_stacked_sequences_equal_separate_ones():
    X1, _, _ = rigid_sequence(5, seed=1)
    X2, _, _ = rigid_sequence(3, seed=2)
    enc = RigidDisplacementEncoder().fit(X1)
    Z = enc.transform(np.vstack([X1, X2]), sequence_lengths=[5, 3])
    assert np.array_equal(Z, np.vstack([enc.transform(X1), enc.transform(X2)]))
    assert np.array_equal(Z[5, :6], np.zeros(6))
    Z_one = enc.transform(np.vstack([X1, X2]))  # as one sequence, frame 5 moves
    assert np.abs(Z_one[5, :6]).max() > 1e-3


def test_default_initial_placement_is_reference_placement():
    X, _, _ = rigid_sequence(4, seed=5)
    enc = RigidDisplacementEncoder().fit(X)
    Z = enc.transform(X)
    back = enc.inverse_transform(Z)
    assert np.allclose(back[0], Z[0, 6:], atol=1e-14)  # identity rotation, zero translation
    # The decoded motion equals the true one up to one rigid transform.
    R0, T0 = enc.initial_placements(X)
    placed = back.reshape(4, -1, 3) @ R0[0].T + T0[0]
    assert np.allclose(placed.reshape(4, -1), X, atol=1e-9)


def test_first_row_displacement_is_not_used_when_decoding():
    X, _, _ = rigid_sequence(4, seed=6)
    enc = RigidDisplacementEncoder().fit(X)
    Z = enc.transform(X)
    Z_noisy = Z.copy()
    Z_noisy[0, :6] = [1, 2, 3, 0.1, 0.2, 0.3]
    assert np.array_equal(enc.inverse_transform(Z_noisy), enc.inverse_transform(Z))


@pytest.fixture(scope="module")
def humanoid_motions():
    datasets = pytest.importorskip("sklmotion.datasets.motions")
    from sklmotion.datasets.body import make_subject

    subject = make_subject(n_vertices=800, random_state=0)
    walk = datasets.make_motion(subject, "walk", n_frames=20, random_state=0)
    jump = datasets.make_motion(subject, "jump", n_frames=15, random_state=1)
    return np.vstack([walk.to_X(), jump.to_X()]), [20, 15]


@pytest.mark.parametrize("reference", ["first", "procrustes_mean"])
def test_synthetic_humanoid_round_trip(humanoid_motions, reference):
    X, lengths = humanoid_motions
    enc = RigidDisplacementEncoder(reference=reference).fit(X, sequence_lengths=lengths)
    Z = enc.transform(X, sequence_lengths=lengths)
    # The body really moves: non-trivial displacements inside each sequence.
    assert np.abs(Z[1:20, :3]).max() > 1e-3 and np.abs(Z[1:20, 3:6]).max() > 1e-4
    R0, T0 = enc.initial_placements(X, lengths)
    back = enc.inverse_transform(Z, sequence_lengths=lengths, initial_rotation=R0,
                                 initial_translation=T0)
    assert np.max(np.abs(back - X)) <= 1e-6 * np.max(np.abs(X))
    # Aligned shapes are no farther from the reference than the raw, placed frames are.
    aligned = Z[:, 6:].reshape(len(X), -1, 3)
    raw = X.reshape(len(X), -1, 3) - X.reshape(len(X), -1, 3).mean(axis=1, keepdims=True)
    assert (np.sum((aligned - enc.reference_) ** 2, axis=(1, 2))
            <= np.sum((raw - enc.reference_) ** 2, axis=(1, 2)) + 1e-9).all()


# ----------------------------------------------------------------------------- sklearn API


def test_pipeline_routes_sequence_lengths_with_metadata_routing():
    X1, _, _ = rigid_sequence(5, seed=1)
    X2, _, _ = rigid_sequence(4, seed=2)
    X, lengths = np.vstack([X1, X2]), [5, 4]
    direct = RigidDisplacementEncoder().fit(X).transform(X, sequence_lengths=lengths)
    with sklearn.config_context(enable_metadata_routing=True):
        pipe = Pipeline([("rigid", RigidDisplacementEncoder()),
                         ("identity", FunctionTransformer())])
        fitted = pipe.fit(X, sequence_lengths=lengths)
        assert np.array_equal(fitted.transform(X, sequence_lengths=lengths), direct)
        assert np.array_equal(pipe.fit_transform(X, sequence_lengths=lengths), direct)
        R0, T0 = pipe[0].initial_placements(X, lengths)
        back = pipe.inverse_transform(direct, sequence_lengths=lengths,
                                      initial_rotation=R0, initial_translation=T0)
        assert np.allclose(back, X, atol=1e-9)
        # An explicit request change is honoured: no step consumes the lengths any more.
        enc = RigidDisplacementEncoder().set_fit_request(sequence_lengths=False)
        pipe2 = Pipeline([("rigid", enc.set_transform_request(sequence_lengths=False)),
                          ("identity", FunctionTransformer())])
        with pytest.raises(TypeError, match="sequence_lengths"):
            pipe2.fit(X, sequence_lengths=lengths)
        assert np.abs(pipe2.fit(X).transform(X)[5, :6]).max() > 1e-3  # boundary not seen


def test_pipeline_without_routing_passes_fit_params_only():
    X, _, _ = rigid_sequence(5)
    pipe = Pipeline([("rigid", RigidDisplacementEncoder()), ("identity", FunctionTransformer())])
    pipe.fit(X, rigid__sequence_lengths=[5])
    with pytest.raises(ValueError, match="sum to 4 but X has 5 rows"):
        pipe.fit(X, rigid__sequence_lengths=[4])


def test_set_output_pandas_and_feature_names():
    pd = pytest.importorskip("pandas")
    X, _, _ = rigid_sequence(3, n_vertices=4)
    enc = RigidDisplacementEncoder().fit(X)
    names = enc.get_feature_names_out()
    assert list(names[:9]) == ["dtx", "dty", "dtz", "h1", "h2", "h3", "x0", "y0", "z0"]
    assert list(names[-3:]) == ["x3", "y3", "z3"] and len(names) == 18
    df = clone(enc).set_output(transform="pandas").fit_transform(X)
    assert isinstance(df, pd.DataFrame) and list(df.columns) == list(names)
    assert np.array_equal(df.to_numpy(), enc.transform(X))
    cols = [f"{a}{v}" for v in range(4) for a in "xyz"]
    fitted_df = RigidDisplacementEncoder().fit(pd.DataFrame(X, columns=cols))
    assert list(fitted_df.feature_names_in_) == cols
    with pytest.raises(ValueError, match="input_features"):
        fitted_df.get_feature_names_out(["a"] * 12)


def test_joblib_round_trip_and_clone(tmp_path):
    X, _, _ = rigid_sequence(5)
    enc = RigidDisplacementEncoder(reference="procrustes_mean").fit(X)
    joblib.dump(enc, tmp_path / "enc.joblib")
    loaded = joblib.load(tmp_path / "enc.joblib")
    assert np.array_equal(loaded.transform(X), enc.transform(X))
    fresh = clone(enc)
    assert fresh.reference == "procrustes_mean" and not hasattr(fresh, "reference_")


# ----------------------------------------------------------------------------- bad input


def test_vertex_count_mismatch_names_both_counts():
    X, _, _ = rigid_sequence(3)
    enc = RigidDisplacementEncoder().fit(X)
    X_other, _, _ = rigid_sequence(3, n_vertices=10)
    with pytest.raises(ValueError, match="10 vertices per frame, but the encoder was fitted "
                                         "on a subject with 12 vertices"):
        enc.transform(X_other)
    with pytest.raises(ValueError, match=r"= \(n, 42\).*12 vertices; got shape \(3, 30\)"):
        enc.inverse_transform(X_other)


def test_bad_inputs_raise_clear_errors():
    X, _, _ = rigid_sequence(4)
    enc = RigidDisplacementEncoder()
    with pytest.raises(ValueError, match=r"35 feature\(s\).*3 \* n_vertices"):
        enc.fit(X[:, :35])
    X_nan = X.copy()
    X_nan[2, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        enc.fit(X_nan)
    with pytest.raises(ValueError, match="0 sample"):
        enc.fit(X[:0])
    with pytest.raises(ValueError, match="reference must be"):
        RigidDisplacementEncoder(reference="mean").fit(X)
    enc.fit(X)
    with pytest.raises(ValueError, match="NaN"):
        enc.transform(X_nan)
    with pytest.raises(ValueError, match="sum to 5 but X has 4 rows"):
        enc.transform(X, sequence_lengths=[3, 2])
    with pytest.raises(ValueError, match="sequence 1 has length 0"):
        enc.transform(X, sequence_lengths=[4, 0])
    with pytest.raises(ValueError, match="must be integers"):
        enc.transform(X, sequence_lengths=[2.5, 1.5])
    Z = enc.transform(X)
    Z_nan = Z.copy()
    Z_nan[1, 3] = np.inf
    with pytest.raises(ValueError, match=r"Z contains NaN or inf \(row 1\)"):
        enc.inverse_transform(Z_nan)
    with pytest.raises(ValueError, match="initial_rotation must have shape"):
        enc.inverse_transform(Z, initial_rotation=np.eye(3)[None].repeat(2, 0))
    with pytest.raises(ValueError, match="proper rotation"):
        enc.inverse_transform(Z, initial_rotation=-np.eye(3))
    with pytest.raises(ValueError, match="initial_translation must have shape"):
        enc.inverse_transform(Z, initial_translation=[1.0, 2.0])


def test_check_sequence_lengths_accepts_integral_floats():
    assert check_sequence_lengths(np.array([2.0, 3.0]), 5).tolist() == [2, 3]
    with pytest.raises(ValueError, match="1-D"):
        check_sequence_lengths([[1, 2]], 3)
