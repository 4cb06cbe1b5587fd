"""BodyPartPCA: blocks, exact round trips, monotone error, invariance, sklearn contract."""

import warnings

import joblib
import numpy as np
import pytest
from _tube import bend_sequence, three_part_tube
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from sklearn.base import clone
from sklearn.decomposition import PCA
from sklearn.utils.estimator_checks import parametrize_with_checks

from sklmotion.parts import BodyPartPCA
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.segmentation import Segmentation

N_FRAMES = 30


@pytest.fixture(scope="module")
def tube():
    vertices, faces, seg = three_part_tube(12, 8)
    frames = bend_sequence(vertices, N_FRAMES, random_state=0)
    return seg, frames


def flat(frames):
    return frames.reshape(len(frames), -1)


def with_rigid(frames, seed=1):
    rigid = np.random.default_rng(seed).normal(size=(len(frames), 6))
    return np.hstack([rigid, flat(frames)])


def fit_quiet(est, X):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return est.fit(X)


# ------------------------------------------------------------------ layout
def test_blocks_layout_and_feature_names(tube):
    seg, frames = tube
    est = BodyPartPCA(seg, n_components={"torso": 5, "top": 3, "bottom": 4},
                      child_placement=True).fit(with_rigid(frames))
    assert list(est.blocks_) == ["rigid", "torso", "top", "bottom",
                                 "placement:top", "placement:bottom"]
    sizes = [s.stop - s.start for s in est.blocks_.values()]
    assert sizes == [6, 5, 3, 4, 6, 6]
    starts = [s.start for s in est.blocks_.values()]
    assert starts == list(np.cumsum([0] + sizes[:-1]))
    Z = est.transform(with_rigid(frames))
    assert Z.shape == (N_FRAMES, sum(sizes))
    names = est.get_feature_names_out()
    assert len(names) == Z.shape[1]
    assert names[0] == "rigid_0" and names[6] == "torso_0" and names[-1] == "placement:bottom_5"


def test_rigid_block_passes_through(tube):
    seg, frames = tube
    X = with_rigid(frames)
    est = BodyPartPCA(seg, n_components=4).fit(X)
    Z = est.transform(X)
    np.testing.assert_array_equal(Z[:, est.blocks_["rigid"]], X[:, :6])
    np.testing.assert_array_equal(est.inverse_transform(Z)[:, :6], X[:, :6])


def test_whole_body_mode_equals_plain_pca(tube):
    _, frames = tube
    X = flat(frames)
    est = BodyPartPCA(n_components=7, part_alignment="none", rigid_columns=0,
                      svd_solver="full").fit(X)
    assert list(est.blocks_) == ["body"]
    ref = PCA(7, svd_solver="full").fit(X)
    np.testing.assert_allclose(np.abs(est.transform(X)), np.abs(ref.transform(X)),
                               atol=1e-10)
    np.testing.assert_allclose(est.inverse_transform(est.transform(X)),
                               ref.inverse_transform(ref.transform(X)), atol=1e-10)


def test_n_components_capped_with_warning_naming_the_part(tube):
    seg, frames = tube
    with pytest.warns(UserWarning) as caught:
        est = BodyPartPCA(seg, n_components=50, rigid_columns=0).fit(flat(frames[:10]))
    assert sorted(str(w.message) for w in caught) == [  # one warning per part
        f"BodyPartPCA: part {name!r}: n_components=50 capped to 9 (n_frames - 1 = 9)"
        for name in ("bottom", "top", "torso")]
    assert est.n_components_ == {"torso": 9, "top": 9, "bottom": 9}
    small = Segmentation.whole_body(2)
    with pytest.warns(UserWarning, match=r"part 'body'.*dimension 3 \* n_vertices = 6"):
        BodyPartPCA(small, n_components=10, rigid_columns=0).fit(flat(frames[:, :2]))


# ------------------------------------------------------------- round trips
def aligned_parts(est, frames):
    return {name: apply_rigid(frames[:, idx], *rigid_align(frames[:, idx],
                                                           est.references_[name]))
            for name, idx in est.segmentation_.parts.items()}


def test_round_trip_exact_full_rank_body_frame(tube):
    seg, frames = tube
    X = with_rigid(frames)
    est = fit_quiet(BodyPartPCA(seg, n_components=N_FRAMES, part_alignment="none",
                                svd_solver="full"), X)
    Z = est.transform(X)
    np.testing.assert_allclose(est.inverse_transform(Z), X, atol=1e-8)
    parts = est.inverse_transform_parts(Z)
    for name, idx in seg.parts.items():
        np.testing.assert_allclose(parts[name], frames[:, idx], atol=1e-8)


def test_round_trip_exact_full_rank_rigid_parts(tube):
    seg, frames = tube
    est = fit_quiet(BodyPartPCA(seg, n_components=N_FRAMES, rigid_columns=0,
                                svd_solver="full"), flat(frames))
    parts = est.inverse_transform_parts(est.transform(flat(frames)))
    expected = aligned_parts(est, frames)
    for name in seg.names:
        assert parts[name].shape == (N_FRAMES, len(seg.parts[name]), 3)
        np.testing.assert_allclose(parts[name], expected[name], atol=1e-8)
    # the merged mesh averages the parts on their overlap
    merged = est.inverse_transform(est.transform(flat(frames))).reshape(frames.shape)
    band = seg.bands["top"]
    pos_torso = np.searchsorted(seg.parts["torso"], band)
    pos_top = np.searchsorted(seg.parts["top"], band)
    np.testing.assert_allclose(
        merged[:, band], 0.5 * (parts["torso"][:, pos_torso] + parts["top"][:, pos_top]))


def test_round_trip_exact_with_child_placement(tube):
    seg, frames = tube
    X = flat(frames)
    est = fit_quiet(BodyPartPCA(seg, n_components=N_FRAMES, rigid_columns=0,
                                child_placement=True, svd_solver="full"), X)
    parts = est.inverse_transform_parts(est.transform(X))
    # every part comes back where it is relative to the root: the whole frame moved by
    # the root's alignment to its reference
    R, t = rigid_align(frames[:, seg.parts["torso"]], est.references_["torso"])
    placed = apply_rigid(frames, R, t)
    for name, idx in seg.parts.items():
        np.testing.assert_allclose(parts[name], placed[:, idx], atol=1e-8)
    merged = est.inverse_transform(est.transform(X)).reshape(frames.shape)
    np.testing.assert_allclose(merged, placed, atol=1e-8)


def test_weighted_child_alignment_weights_fall_off_from_the_joint(tube):
    seg, frames = tube
    est = fit_quiet(BodyPartPCA(seg, n_components=5, rigid_columns=0,
                                child_alignment_radius=1.0), flat(frames))
    assert est.alignment_weights_["torso"] is None  # the root keeps equal weights
    for child in ("top", "bottom"):
        w = est.alignment_weights_[child]
        ref = est.references_[child]
        band = np.searchsorted(seg.parts[child], seg.bands[child])
        d = np.linalg.norm(ref - ref[band].mean(axis=0), axis=1)
        order = np.argsort(d)
        assert np.all(np.diff(w[order]) <= 1e-12)  # heaviest at the joint, then falling
        assert w[band].min() > 0.7 and w.min() == pytest.approx(np.exp(-1.0))
    none = fit_quiet(BodyPartPCA(seg, n_components=5, rigid_columns=0), flat(frames))
    assert all(w is None for w in none.alignment_weights_.values())


@pytest.mark.parametrize("radius", [0, -1.0, "wide"])
def test_weighted_child_alignment_radius_must_be_positive(tube, radius):
    seg, frames = tube
    with pytest.raises((ValueError, TypeError), match="child_alignment_radius"):
        BodyPartPCA(seg, rigid_columns=0, child_alignment_radius=radius).fit(flat(frames))


@pytest.mark.parametrize("child_placement", [True, "joint"])
def test_round_trip_exact_with_weighted_child_alignment(tube, child_placement):
    seg, frames = tube
    X = flat(frames)
    est = fit_quiet(BodyPartPCA(seg, n_components=N_FRAMES, rigid_columns=0,
                                child_placement=child_placement, child_alignment_radius=0.5,
                                svd_solver="full"), X)
    parts = est.inverse_transform_parts(est.transform(X))
    R, t = rigid_align(frames[:, seg.parts["torso"]], est.references_["torso"])
    placed = apply_rigid(frames, R, t)
    for name, idx in seg.parts.items():
        np.testing.assert_allclose(parts[name], placed[:, idx], atol=1e-8)


def test_weighted_child_alignment_follows_the_segment_next_to_the_joint():
    # a limb whose far half bends while the half at the joint stays put: with weights
    # around the joint its placement hardly moves, and the bend goes into its shape
    vertices, _, seg = three_part_tube(16, 8)
    z = vertices[:, 2]
    top = z[seg.parts["top"]]
    knee = (top.min() + top.max()) / 2  # the far half of the top limb bends about here
    ramp = np.clip((z - knee) / 0.3, 0, 1)
    frames = []
    for angle in np.linspace(-0.8, 0.8, 12):
        R = Rotation.from_rotvec(np.outer(angle * ramp, [1.0, 0.0, 0.0])).as_matrix()
        pivot = np.array([0.0, 0.0, knee])
        frames.append(np.einsum("nab,nb->na", R, vertices - pivot) + pivot)
    frames = np.stack(frames)
    X = flat(frames)
    turn = {}
    for radius in (None, 0.4):
        est = fit_quiet(BodyPartPCA(seg, n_components=5, rigid_columns=0,
                                    child_placement=True, child_alignment_radius=radius), X)
        rotvec = est.transform(X)[:, est.blocks_["placement:top"]][:, 3:]
        turn[radius] = np.ptp(np.linalg.norm(rotvec - rotvec.mean(axis=0), axis=1))
    assert turn[0.4] < 0.5 * turn[None]


@pytest.mark.parametrize("alignment", ["rigid", "none"])
def test_error_falls_monotonically_with_n_components(tube, alignment):
    seg, frames = tube
    X = flat(frames)
    errors = []
    for k in [1, 2, 4, 8, 16, N_FRAMES - 1]:
        est = BodyPartPCA(seg, n_components=k, part_alignment=alignment, rigid_columns=0,
                          svd_solver="full").fit(X)
        parts = est.inverse_transform_parts(est.transform(X))
        target = aligned_parts(est, frames) if alignment == "rigid" else {
            n: frames[:, i] for n, i in seg.parts.items()}
        errors.append(sum(np.sum((parts[n] - target[n]) ** 2) for n in seg.names))
    assert np.all(np.diff(errors) <= 1e-9 * np.asarray(errors[:-1])), errors
    assert errors[0] > 1e3 * errors[-1]
    assert errors[-1] < 1e-16 * np.sum(frames ** 2)


def test_rigid_limbs_need_fewer_components(tube):
    seg, frames = tube
    X = flat(frames)
    limb_error = {}
    for alignment in ("rigid", "none"):
        est = BodyPartPCA(seg, n_components=2, part_alignment=alignment, rigid_columns=0,
                          child_placement=alignment == "rigid").fit(X)
        parts = est.inverse_transform_parts(est.transform(X))
        target = frames
        if alignment == "rigid":  # children come back placed relative to the root
            target = apply_rigid(frames, *rigid_align(frames[:, seg.parts["torso"]],
                                                      est.references_["torso"]))
        limb_error[alignment] = sum(np.mean((parts[n] - target[:, seg.parts[n]]) ** 2)
                                    for n in ("top", "bottom"))
    # the limbs swing (3 rotation angles each): aligned limbs placed back by their 6
    # numbers need far fewer shape components than limbs kept in the body frame
    assert limb_error["rigid"] < 0.25 * limb_error["none"], limb_error


# ----------------------------------------------------------------- invariance
@settings(max_examples=15, deadline=None)
@given(rotvec=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       shift=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_part_coefficients_invariant_to_rigid_motion(rotvec, shift):
    seg, frames = _INVARIANCE_DATA
    est = _INVARIANCE_EST
    R = Rotation.from_rotvec(rotvec).as_matrix()
    moved = frames @ R.T + np.asarray(shift)
    np.testing.assert_allclose(est.transform(flat(moved)), est.transform(flat(frames)),
                               atol=1e-8)


_INVARIANCE_DATA = three_part_tube(12, 8)[2], bend_sequence(three_part_tube(12, 8)[0], 12)
_INVARIANCE_EST = BodyPartPCA(_INVARIANCE_DATA[0], n_components=5, rigid_columns=0,
                              child_placement=True).fit(flat(_INVARIANCE_DATA[1]))


# ------------------------------------------------------------------ pipeline
def test_pipeline_with_rigid_encoder_on_stacked_sequences(tube):
    rigid = pytest.importorskip("sklmotion.rigid")
    import sklearn
    from sklearn.pipeline import make_pipeline

    seg, _ = tube
    vertices = three_part_tube(12, 8)[0]
    rng = np.random.default_rng(3)
    sequences = []
    for seed, n in enumerate((12, 9, 15)):
        frames = bend_sequence(vertices, n, random_state=seed)
        rot = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.1, size=(n, 3)), axis=0))
        sequences.append(np.einsum("fab,fpb->fpa", rot.as_matrix(), frames)
                         + np.cumsum(rng.normal(size=(n, 1, 3)), axis=0))
    X = np.vstack([flat(s) for s in sequences])
    lengths = [len(s) for s in sequences]
    with sklearn.config_context(enable_metadata_routing=True):
        pipe = make_pipeline(rigid.RigidDisplacementEncoder(),
                             BodyPartPCA(seg, n_components=6))
        Z = pipe.fit(X, sequence_lengths=lengths).transform(X, sequence_lengths=lengths)
    bpp = pipe[-1]
    assert Z.shape == (len(X), 6 + 3 * 6)
    # first frame of each sequence has zero displacement, in the pass-through block
    starts = np.cumsum([0] + lengths[:-1])
    np.testing.assert_allclose(Z[starts, bpp.blocks_["rigid"]], 0.0, atol=1e-12)
    encoded = pipe[0].transform(X, sequence_lengths=lengths)
    np.testing.assert_allclose(Z, bpp.transform(encoded))
    assert bpp.inverse_transform(Z).shape == encoded.shape


# ---------------------------------------------------------------- validation
def test_bad_input_errors(tube):
    seg, frames = tube
    X = with_rigid(frames)
    n_vertices = seg.n_vertices
    with pytest.raises(ValueError, match=f"X has {n_vertices - 1} vertices .* segmentation "
                                         f"is for a mesh of {n_vertices} vertices"):
        BodyPartPCA(seg).fit(X[:, :-3])
    est = BodyPartPCA(seg, n_components=3).fit(X)
    with pytest.raises(ValueError, match=f"{n_vertices + 1} vertices after 6 rigid columns, "
                                         f"while the fitted subject has {n_vertices}"):
        est.transform(np.hstack([X, X[:, :3]]))
    bad = X.copy()
    bad[3, 10] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        BodyPartPCA(seg).fit(bad)
    with pytest.raises(ValueError, match="NaN"):
        est.transform(bad)
    with pytest.raises(ValueError, match="1 sample"):
        BodyPartPCA(seg).fit(X[:1])
    with pytest.raises(ValueError, match=r"Z has 10 columns; BodyPartPCA produces 15 "
                                         r"\(rigid 6, torso 3, top 3, bottom 3\)"):
        est.inverse_transform(np.zeros((2, 10)))
    with pytest.raises(ValueError, match="multiple of 3"):
        BodyPartPCA(rigid_columns=0).fit(X[:, :7])
    with pytest.raises(ValueError, match="part_alignment must be"):
        BodyPartPCA(seg, part_alignment="affine").fit(X)
    with pytest.raises(ValueError, match="child_placement=True needs part_alignment='rigid'"):
        BodyPartPCA(seg, part_alignment="none", child_placement=True).fit(X)
    with pytest.raises(ValueError, match=r"missing \['bottom'\]"):
        BodyPartPCA(seg, n_components={"torso": 2, "top": 2}).fit(X)
    with pytest.raises(ValueError, match="n_components for part 'torso' must be a positive"):
        BodyPartPCA(seg, n_components=0).fit(X)
    with pytest.raises(ValueError, match="rigid_columns must be an int >= 0"):
        BodyPartPCA(seg, rigid_columns=-1).fit(X)
    with pytest.raises(TypeError, match="segmentation must be"):
        BodyPartPCA(segmentation={"torso": [0, 1]}).fit(X)


# ------------------------------------------------------------ sklearn contract
_NOT_MULTIPLE_OF_3 = ("the check's random X has a number of columns that is not 3 per "
                      "vertex; BodyPartPCA rejects it with a clear error")
_EXPECTED_FAILED = {
    name: _NOT_MULTIPLE_OF_3
    for name in [
        "check_estimators_overwrite_params", "check_estimators_fit_returns_self",
        "check_readonly_memmap_input", "check_n_features_in_after_fitting",
        "check_positive_only_tag_during_fit", "check_estimators_dtypes",
        "check_dtype_object", "check_fit_idempotent", "check_fit_check_is_fitted",
        "check_n_features_in",
    ]
}


@parametrize_with_checks(
    [BodyPartPCA(rigid_columns=0), BodyPartPCA(rigid_columns=0, part_alignment="none")],
    expected_failed_checks=lambda est: _EXPECTED_FAILED,
)
def test_sklearn_estimator_checks(estimator, check):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # n_components capped on tiny data
        check(estimator)


def test_clone_joblib_and_set_output(tube, tmp_path):
    pd = pytest.importorskip("pandas")
    seg, frames = tube
    X = with_rigid(frames)
    est = BodyPartPCA(seg, n_components=4, child_placement=True, random_state=0)
    cloned = clone(est)
    assert cloned.get_params()["segmentation"].names == seg.names
    assert not hasattr(cloned, "blocks_")
    est.fit(X)
    path = tmp_path / "bpp.joblib"
    joblib.dump(est, path)
    loaded = joblib.load(path)
    np.testing.assert_array_equal(loaded.transform(X), est.transform(X))
    assert loaded.blocks_ == est.blocks_
    est.set_output(transform="pandas")
    df = est.transform(X)
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == list(est.get_feature_names_out())
    np.testing.assert_array_equal(df.to_numpy(), loaded.transform(X))
    # DataFrame input with named rigid columns: the names pass through
    cols = [f"d{k}" for k in range(6)] + [f"v{k}" for k in range(X.shape[1] - 6)]
    named = clone(est).fit(pd.DataFrame(X, columns=cols))
    assert list(named.get_feature_names_out()[:7]) == cols[:6] + ["torso_0"]


def test_deterministic_under_random_state(tube):
    seg, frames = tube
    X = flat(frames)
    a = BodyPartPCA(seg, 4, rigid_columns=0, svd_solver="randomized", random_state=3).fit(X)
    b = BodyPartPCA(seg, 4, rigid_columns=0, svd_solver="randomized", random_state=3).fit(X)
    np.testing.assert_array_equal(a.transform(X), b.transform(X))


def test_pipeline_on_synthetic_subject_sequences():
    body = pytest.importorskip("sklmotion.datasets.body")
    motions = pytest.importorskip("sklmotion.datasets.motions")
    rigid = pytest.importorskip("sklmotion.rigid")
    import sklearn
    from sklearn.pipeline import make_pipeline

    subject = body.make_subject(900, random_state=0)
    seqs = [motions.make_motion(subject, kind, n_frames=8, random_state=i).to_X()
            for i, kind in enumerate(("walk", "jump", "bend_pick_up"))]
    X, lengths = np.vstack(seqs), [len(s) for s in seqs]
    with sklearn.config_context(enable_metadata_routing=True), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # 30 components capped at 23
        pipe = make_pipeline(rigid.RigidDisplacementEncoder(),
                             BodyPartPCA(subject.segmentation, n_components=30,
                                         part_alignment="none", svd_solver="full"))
        Z = pipe.fit(X, sequence_lengths=lengths).transform(X, sequence_lengths=lengths)
    bpp = pipe[-1]
    assert list(bpp.blocks_) == ["rigid"] + subject.segmentation.names
    assert bpp.n_components_ == dict.fromkeys(subject.segmentation.names, len(X) - 1)
    # full rank on the training frames: the aligned meshes come back exactly
    encoded = pipe[0].transform(X, sequence_lengths=lengths)
    np.testing.assert_allclose(bpp.inverse_transform(Z), encoded, atol=1e-8)
