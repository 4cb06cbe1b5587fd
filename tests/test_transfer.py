"""End-to-end tests of the MotionTransfer façade on small synthetic subjects."""

import dataclasses
import io

import joblib
import numpy as np
import pytest
from _datasets import finer_legs_segmentation, small_transfer_dataset

from sklmotion.evaluation import error_budget
from sklmotion.metrics import shape_rmse
from sklmotion.persistence import load_model, save_model
from sklmotion.sequence import MeshSequence
from sklmotion.transfer import MotionTransfer


@pytest.fixture(scope="module")
def data():
    return small_transfer_dataset()


def _fit(data, **kw):
    kw.setdefault("n_components", 8)
    kw.setdefault("random_state", 0)
    return MotionTransfer(**kw).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)


@pytest.fixture(scope="module")
def model(data):
    return _fit(data)


def test_transfer_gives_target_mesh_at_source_rate(data, model):
    pair = data.test[0]
    out = model.transfer(pair.source)
    assert isinstance(out, MeshSequence)
    assert out.n_frames == pair.source.n_frames
    assert out.fps == pair.source.fps
    assert out.n_vertices == data.target.n_vertices
    np.testing.assert_array_equal(out.faces, data.target.faces)
    assert np.all(np.isfinite(out.vertices))
    std = out.metadata["posterior_std"]
    assert std.shape == (pair.source.n_frames, len(out.metadata["blocks"]))
    assert np.all(std > 0)


def test_transferred_shapes_beat_the_mean_pose(data, model):
    # A new take of a trained kind: the transfer must follow the motion, i.e. be much
    # closer to the true target poses than the target's own mean training pose.
    pair = data.test[0]
    out = model.transfer(pair.source).vertices
    truth = pair.target.vertices[pair.correspondence]
    mean_pose = model.target_parts_.inverse_transform(
        model.dense_.Y.mean(axis=0, keepdims=True))[:, 6:].reshape(1, -1, 3)
    err = shape_rmse(truth, out)
    baseline = shape_rmse(truth, np.repeat(mean_pose, len(truth), axis=0))
    assert err < 0.5 * baseline, (err, baseline)
    assert err < 0.05  # metres, on 1.85 m tall subject


@pytest.fixture(scope="module")
def paper_model(data):
    return _fit(data, placement="integrated")


def test_transfer_travels_like_the_target(data, paper_model):
    # The rigid targets are re-expressed per source frame (25 vs 50 fps): the output
    # must cover the target's distance at the output rate, and start at its place.
    pair = data.test[0]
    out = paper_model.transfer(pair.source).vertices
    truth = pair.target.vertices[pair.correspondence]
    travel_out = np.linalg.norm(out[-1].mean(0) - out[0].mean(0))
    travel_true = np.linalg.norm(truth[-1].mean(0) - truth[0].mean(0))
    assert travel_true > 1.0
    assert abs(travel_out - travel_true) < 0.2 * travel_true
    assert np.linalg.norm(out[0].mean(0) - truth[0].mean(0)) < 0.05


def test_persistence_and_determinism(data, model, tmp_path):
    pair = data.test[0]
    expected = model.transfer(pair.source).vertices
    buf = io.BytesIO()
    joblib.dump(model, buf)
    buf.seek(0)
    # factorisations and the correctors' caches are rebuilt after loading, the same
    # arrays in the same memory layout: the output is the same bit for bit
    np.testing.assert_array_equal(joblib.load(buf).transfer(pair.source).vertices, expected)
    path = save_model(model, tmp_path / "model.skops")
    np.testing.assert_array_equal(load_model(path).transfer(pair.source).vertices, expected)
    again = _fit(data)
    np.testing.assert_allclose(again.transfer(pair.source).vertices, expected, atol=1e-9)


def test_raw_output_switch(data):
    raw = _fit(data, correction=False, stitching=False)
    out = raw.transfer(data.test[0].source)
    assert np.all(np.isfinite(out.vertices))
    np.testing.assert_array_equal(out.faces, data.target.faces)


def test_bad_inputs_are_named(data, model):
    src = [p.source for p in data.train]
    tgt = [p.target for p in data.train]
    keys = [p.keyposes for p in data.train]
    with pytest.raises(ValueError, match="matching pairs"):
        MotionTransfer().fit(src, tgt[:-1], keys)
    with pytest.raises(ValueError, match="keyposes has"):
        MotionTransfer().fit(src, tgt, keys[:-1])
    with pytest.raises(ValueError, match="both subjects or for neither"):
        MotionTransfer().fit(src, tgt, keys, source_segmentation=data.source.segmentation)
    with pytest.raises(TypeError, match="list of MeshSequence"):
        MotionTransfer().fit(src[0], tgt, keys)
    with pytest.raises(ValueError, match="vertices"):
        model.transfer(data.test[0].target)


def _reordered_faces(faces, seed):
    """The same triangles, listed in another order, some rotated, some flipped."""
    rng = np.random.default_rng(seed)
    out = np.roll(faces[rng.permutation(len(faces))], 1, axis=1)
    flip = rng.random(len(out)) < 0.3
    out[flip] = out[flip, ::-1]
    return out


def test_fit_accepts_one_mesh_with_its_faces_reordered(data, model):
    # Motions exported separately may list the same mesh's triangles differently: the
    # same model as with identical face arrays. Another connectivity is refused, named.
    src = [p.source for p in data.train]
    tgt = [p.target for p in data.train]
    keys = [p.keyposes for p in data.train]
    src[1] = dataclasses.replace(src[1], faces=_reordered_faces(src[1].faces, 0))
    tgt[2] = dataclasses.replace(tgt[2], faces=_reordered_faces(tgt[2].faces, 1))
    refit = MotionTransfer(n_components=8, random_state=0).fit(
        src, tgt, keys, source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    seq = data.test[0].source
    np.testing.assert_array_equal(refit.predict_features(seq), model.predict_features(seq))
    np.testing.assert_array_equal(refit.target_faces_, model.target_faces_)
    relabel = np.arange(src[1].n_vertices)
    relabel[[0, 500]] = relabel[[500, 0]]  # two vertices swap numbers
    src[1] = dataclasses.replace(src[1], faces=relabel[src[1].faces])
    with pytest.raises(ValueError, match=r"source_sequences\[1\] .*different connectivity"):
        MotionTransfer().fit(src, tgt, keys)


def test_sparse_gp_method_reaches_the_regressor(data, model):
    from sklearn.base import clone
    from sklearn.gaussian_process import GaussianProcessRegressor

    from sklmotion.sparse_gp import SparseGaussianProcessRegressor

    assert model.regressor_.method_ == "exact"  # "auto" with a few hundred pairs
    assert all(isinstance(gp, GaussianProcessRegressor) for gp in model.regressor_.estimators_)
    sparse = _fit(data, method="sparse", n_inducing=40)
    assert clone(sparse).get_params()["method"] == "sparse"
    assert sparse.regressor_.method == "sparse" and sparse.regressor_.n_inducing == 40
    assert sparse.regressor_.method_ == "sparse"
    for gp in sparse.regressor_.estimators_:
        assert isinstance(gp, SparseGaussianProcessRegressor)
        assert gp.inducing_points_.shape[0] == 40
    pair = data.test[0]
    truth = pair.target.vertices[pair.correspondence]
    err = shape_rmse(truth, sparse.transfer(pair.source).vertices)
    assert err < 1.5 * shape_rmse(truth, model.transfer(pair.source).vertices), err
    with pytest.raises(ValueError, match="method"):
        _fit(data, method="fast")


def test_correction_variants_reach_the_reconstructor(data, model):
    variant = _fit(data, keep_bands=True, prediction_weight=0.5, max_training_meshes=20)
    assert variant.reconstructor_.keep_bands
    assert variant.reconstructor_.prediction_weight == 0.5
    n_frames = sum(p.target.n_frames for p in data.train)
    for name, corrector in variant.reconstructor_.correctors_.items():
        assert len(corrector.training_indices_) == 20 < n_frames, name
        assert len(model.reconstructor_.correctors_[name].training_indices_) == n_frames
    seq = data.test[0].source
    out = variant.transfer(seq).vertices
    assert np.all(np.isfinite(out))
    # same regression, other correction: the meshes differ, but not the raw output
    np.testing.assert_allclose(variant.transfer(seq, raw=True).vertices,
                               model.transfer(seq, raw=True).vertices, atol=1e-9)
    assert np.abs(out - model.transfer(seq).vertices).max() > 1e-6


def test_max_pairs_subsamples_the_training_pairs(data, model):
    small = _fit(data, max_pairs=60)
    rows = small.training_rows_
    assert len(rows) == 60 and len(small.dense_) == len(model.dense_) > 60
    assert set(np.flatnonzero(small.dense_.is_keypose)) <= set(rows)
    assert small.regressor_.log_marginal_likelihood_.shape == (len(small.regressor_.block_names_),)
    np.testing.assert_array_equal(model.training_rows_, np.arange(len(model.dense_)))
    pair = data.test[0]
    truth = pair.target.vertices[pair.correspondence]
    err = shape_rmse(truth, small.transfer(pair.source).vertices)
    assert err < 2 * shape_rmse(truth, model.transfer(pair.source).vertices)


# ------------------------------------------------------------- model selection on motions
def test_score_is_minus_pooled_shape_rmse_and_pairs_layout_fits_the_same(data, model):
    pairs = data.train[:2] + data.test
    errors = [shape_rmse(p.target.vertices[p.correspondence], model.transfer(p.source).vertices)
              for p in pairs]
    frames = [p.source.n_frames for p in pairs]
    expected = -np.sqrt(np.average(np.square(errors), weights=frames))
    assert model.score(pairs) == pytest.approx(expected, rel=1e-12)
    # tuples (source, target, keyposes, frame map) score the same as MotionPair objects
    as_tuples = [(p.source, p.target, p.keyposes, p.correspondence) for p in pairs]
    assert model.score(as_tuples) == model.score(pairs)
    # fit(pairs) is fit(sources, targets, keyposes)
    again = MotionTransfer(n_components=8, random_state=0).fit(
        data.train, source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    np.testing.assert_array_equal(again.predict_features(data.test[0].source),
                                  model.predict_features(data.test[0].source))
    with pytest.raises(ValueError, match=r"X\[0\] has no frame map"):
        model.score([p[:3] for p in as_tuples])
    with pytest.raises(TypeError, match=r"X\[1\] must be a motion pair"):
        model.score([pairs[0], "walk"])
    with pytest.raises(TypeError, match="give target_sequences and keyposes, or neither"):
        MotionTransfer().fit(data.train, [p.target for p in data.train])


def test_densified_pairs_get_the_noise_floor(model):
    # MotionTransfer learns the noise of every block, floored at 0.1 for DTW pairs
    regressor = model.regressor_
    assert regressor.alpha == "learn" and tuple(regressor.noise_bounds) == (0.1, 10.0)
    assert np.all(regressor.noise_variance_ >= 0.1 - 1e-12)
    np.testing.assert_array_equal(regressor.noise_variance_,
                                  [gp.alpha for gp in regressor.estimators_])


# ------------------------------------------------------------------ placement in the world
def _centroid_path(vertices):
    return np.asarray(vertices).mean(axis=1)


def test_still_source_gives_still_target(data, model):
    still = MeshSequence(np.repeat(data.test[0].source.vertices[:1], 100, axis=0),
                         data.test[0].source.faces, fps=data.test[0].source.fps)
    out = model.transfer(still).vertices
    drift = np.linalg.norm(_centroid_path(out) - _centroid_path(out)[0], axis=1).max()
    assert drift < 0.01, drift


def test_contact_feet_stay_planted_and_on_the_floor(data, model, paper_model):
    from sklmotion.metrics import floor_error, foot_skating

    pair = data.test[0]
    out = model.transfer(pair.source)
    gp = model.placement_
    contacts = out.metadata["contacts"]
    assert contacts.shape == (out.n_frames, len(gp.target_feet_)) and contacts.any()
    kw = dict(up_axis=gp.target_up_, floor=gp.target_floor_)
    skate = foot_skating(out.vertices, gp.target_feet_, out.fps, contacts=contacts, **kw)
    assert skate < 0.05, skate
    assert floor_error(out.vertices, contacts.any(axis=1), **kw) < 0.02
    # the paper's integrated placement slides far more on the same frames
    paper = paper_model.transfer(pair.source).vertices
    assert foot_skating(paper, gp.target_feet_, out.fps, contacts=contacts, **kw) > 2 * skate


def test_paper_placement_integrates_the_regressed_displacements(data, paper_model):
    from sklmotion.procrustes import apply_rigid
    from sklmotion.rigid import integrate_displacements

    paper = paper_model
    assert paper.placement_ is None
    seq = data.test[0].source
    Y = paper.predict_features(seq)
    aligned = paper.reconstructor_.reconstruct(paper.target_parts_.inverse_transform_parts(Y))
    R0, T0 = paper.source_rigid_.initial_placements(seq.to_X())
    R, T = integrate_displacements(Y[:, paper.target_parts_.blocks_["rigid"]],
                                   initial_rotation=R0[0],
                                   initial_translation=T0[0] + R0[0] @ paper.start_offset_)
    np.testing.assert_allclose(paper.transfer(seq).vertices, apply_rigid(aligned, R, T),
                               atol=1e-10)
    with pytest.raises(ValueError, match="placement"):
        _fit(data, placement="floating")


def test_a_grounded_placement_instance_is_cloned_with_its_parameters(data, model):
    from sklearn.base import clone

    from sklmotion.placement import GroundedPlacement

    given = GroundedPlacement(root_point="torso", plant_weight=3.0)
    custom = _fit(data, placement=given, up_axis="z")
    assert not hasattr(given, "root_point_")  # the user's instance is not fitted
    fitted = custom.placement_
    assert fitted is not given and fitted.root_point_ == "torso"
    assert fitted.plant_weight == 3.0 and fitted.up_axis == "z"
    params = custom.get_params()
    assert params["placement__root_point"] == "torso"
    assert clone(custom).set_params(placement__root_point="pelvis").placement.root_point == \
        "pelvis"
    pair = data.test[0]
    out = custom.transfer(pair.source)
    # the same shapes as the default model, placed with other settings
    default = model.transfer(pair.source)
    assert np.abs(out.vertices - default.vertices).max() > 1e-4
    with pytest.raises(ValueError, match="placement"):
        _fit(data, placement="floating")


def test_limbs_are_aligned_with_weights_toward_the_joint(model):
    # the default weighs each limb's vertices toward its joint; the root keeps equal weights
    for parts in (model.source_parts_, model.target_parts_):
        seg = parts.segmentation_
        assert parts.child_alignment_radius == model.child_alignment_radius == 1.0
        assert parts.alignment_weights_[seg.root] is None
        for name in seg.names:
            if name != seg.root:
                w = parts.alignment_weights_[name]
                assert w.shape == (len(seg.parts[name]),) and 0 < w.min() < w.max() <= 1
    params = MotionTransfer(child_alignment_radius=None).get_params()
    assert params["child_alignment_radius"] is None


def _in(seq, k):
    return MeshSequence(seq.vertices * k, seq.faces, fps=seq.fps, name=seq.name)


def test_captures_in_millimetres_transfer_as_in_metres(data, model):
    # the same captures in mm: found to be mm, transferred as in metres, output in mm
    mm = _fit_scaled(data, 1000.0)
    assert (mm.source_unit_scale_, mm.target_unit_scale_) == (0.001, 0.001)
    assert (model.source_unit_scale_, model.target_unit_scale_) == (1.0, 1.0)
    pair = data.test[0]
    out_m = model.transfer(pair.source)
    out_mm = mm.transfer(_in(pair.source, 1000.0))
    np.testing.assert_allclose(out_mm.vertices / 1000.0, out_m.vertices, atol=1e-9)
    # lengths given in the captures' units: the start
    start = np.array([0.5, -0.25, 0.0])
    np.testing.assert_allclose(
        mm.transfer(_in(pair.source, 1000.0), initial_translation=1000 * start).vertices / 1000,
        model.transfer(pair.source, initial_translation=start).vertices, atol=1e-9)
    # the error budget reports in the captures' units
    b_m = error_budget(model, pair.source, pair.target, pair.correspondence)
    b_mm = error_budget(mm, _in(pair.source, 1000.0), _in(pair.target, 1000.0),
                        pair.correspondence)
    for r_m, r_mm in zip(b_m.rows, b_mm.rows, strict=True):
        assert r_mm["shape"] == pytest.approx(1000 * r_m["shape"], rel=1e-6)
        assert r_mm["placed"] == pytest.approx(1000 * r_m["placed"], rel=1e-6, nan_ok=True)
    assert b_mm.placement["floor_error"] == pytest.approx(
        1000 * b_m.placement["floor_error"], rel=1e-6, abs=1e-6)
    # a floor given in the captures' units reaches the placement in model units
    from sklmotion.placement import GroundedPlacement

    floored = _fit_scaled(data, 1000.0, placement=GroundedPlacement(floor=(5.0, -20.0)),
                          correction=False, n_components=4)
    assert floored.placement_.source_floor_ == pytest.approx(0.005)
    assert floored.placement_.target_floor_ == pytest.approx(-0.020)
    assert floored.placement.floor == (5.0, -20.0)  # the user's estimator is not touched
    # a motion in other units than the training captures is named, not transferred
    with pytest.raises(ValueError, match="1e\\+03 times the size.*other units"):
        model.transfer(_in(pair.source, 1000.0))


def _fit_scaled(data, k, **kw):
    kw.setdefault("n_components", 8)
    kw.setdefault("random_state", 0)
    return MotionTransfer(**kw).fit(
        [_in(p.source, k) for p in data.train], [_in(p.target, k) for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)


def test_foot_lock_keeps_standing_feet_from_skating(data, model):
    from sklmotion.evaluation import placement_metrics

    pair = data.test[0]
    truth = pair.target.vertices[pair.correspondence]
    import copy

    locked = model.transfer(pair.source)
    unlocked = copy.copy(model)
    unlocked.foot_lock = False
    free = unlocked.transfer(pair.source)
    assert model.foot_lock  # the default
    skate_locked = placement_metrics(model, locked, truth)["foot_skating"]
    skate_free = placement_metrics(model, free, truth)["foot_skating"]
    assert skate_locked < 0.5 * skate_free and skate_locked < 0.01, (skate_locked, skate_free)
    # the legs bend a little, nothing else moves
    moved = np.linalg.norm(locked.vertices - free.vertices, axis=-1)
    seg = data.target.segmentation
    legs = np.union1d(seg.parts["left_leg"], seg.parts["right_leg"])
    assert moved[:, np.setdiff1d(np.arange(moved.shape[1]), legs)].max() == 0
    assert 0 < moved.max() < 0.05


def test_leg_weights_are_fitted_once_and_older_models_compute_them(data, model, monkeypatch):
    import copy

    import sklmotion._transfer_placement as transfer_placement

    seg, gp = data.target.segmentation, model.placement_
    legs = model.target_leg_weights_
    assert [k for k, _, _ in legs] == [0, 1]  # both feet, each on its own leg
    names = set()
    for k, leg, w in legs:
        name = [c for c in ("left_leg", "right_leg") if np.array_equal(seg.parts[c], leg)]
        assert len(name) == 1 and np.isin(gp.target_feet_[k], leg).all()
        names.update(name)
        # the foot follows all the way, the joint band where the leg meets the torso not
        assert 0 <= w.min() and w.max() <= 1
        assert w[np.isin(leg, gp.target_feet_[k])].mean() > 0.95
        assert w[np.isin(leg, seg.bands[name[0]])].mean() < 0.05
    assert names == {"left_leg", "right_leg"}
    pair = data.test[0]
    expected = model.transfer(pair.source).vertices
    older = copy.copy(model)  # a model saved before the attribute: computed at transfer
    del older.target_leg_weights_
    np.testing.assert_array_equal(older.transfer(pair.source).vertices, expected)

    def no_recompute(*args, **kwargs):
        raise AssertionError("leg_weights recomputed at transfer")

    monkeypatch.setattr(transfer_placement, "leg_weights", no_recompute)
    np.testing.assert_array_equal(model.transfer(pair.source).vertices, expected)


def test_placement_gets_the_hip_joints_the_limb_placements_pivot_about(data, model):
    # the leg pivots the limb placements found, moved into the reference's coordinates:
    # in rest coordinates (the torso carries them there) their mean lies between the
    # skeleton's hip joints, and between the legs' bands and the hip joints in height
    # (a whole-leg alignment that also bends at the knee pivots lower than the hip)
    from sklmotion.procrustes import rigid_align

    subject, gp = data.target, model.placement_
    seg = subject.segmentation
    torso = seg.parts[seg.root]
    R, t = rigid_align(model.target_rigid_.reference_[torso], subject.vertices[torso])
    legs = [c for c in seg.children(seg.root)
            if np.isin(gp.target_feet_[0], seg.parts[c]).mean() > 0.5
            or np.isin(gp.target_feet_[1], seg.parts[c]).mean() > 0.5]
    assert len(legs) == 2 and len(gp.target_joints_) == 2
    assert sorted(len(limb) for limb, _ in gp.target_joints_) == sorted(
        len(seg.parts[c]) for c in legs)
    centre = np.mean([R @ c + t for _, c in gp.target_joints_], axis=0)
    skeleton = subject.skeleton
    hip = np.mean([skeleton.rest_positions[skeleton.index(j)] for j in ("l_hip", "r_hip")], 0)
    band = np.mean([subject.vertices[seg.bands[c]].mean(0) for c in legs], axis=0)
    assert np.linalg.norm(centre[:2] - hip[:2]) < 0.02
    assert band[2] - 0.02 < centre[2] < hip[2] + 0.02


def test_hips_found_when_the_legs_are_segmented_finer(data):
    # thighs and shins as parts of their own: the hip joints are the thighs', whose
    # limbs (thigh and shin below it) hold the feet
    seg_s, seg_t = finer_legs_segmentation(data.source), finer_legs_segmentation(data.target)
    assert len(seg_t.names) == 7
    model = MotionTransfer(n_components=6, random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train], source_segmentation=seg_s,
        target_segmentation=seg_t)
    gp = model.placement_
    assert len(gp.target_joints_) == 2 and len(gp.source_joints_) == 2
    for limb, _ in gp.target_joints_:
        thigh = next(c for c in seg_t.children(seg_t.root)
                     if np.isin(seg_t.parts[c], limb).all() and "leg" in c)
        assert np.isin(seg_t.parts[f"{thigh}_shin"], limb).all()


def test_a_warning_from_deep_inside_names_the_user_s_call(data, model):
    # a calibration frame 2 m away before the walk: the placement warns from three calls
    # down, and the warning names this line, not one of sklmotion's own
    src = data.test[0].source
    cut = MeshSequence(np.concatenate([src.vertices[:1] + [0.0, 2.0, 0.0], src.vertices]),
                       src.faces, fps=src.fps)
    with pytest.warns(UserWarning, match="the source body jumps in one frame") as rec:
        model.transfer(cut)
    jump = [w for w in rec if "jumps in one frame" in str(w.message)]
    assert jump and all(w.filename == __file__ for w in jump)
