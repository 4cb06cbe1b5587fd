"""GroundedPlacement and its helpers on sklmotion.datasets data with exact shapes."""

import copy
import warnings

import numpy as np
import pytest
from _datasets import small_transfer_dataset
from scipy.spatial.transform import Rotation

import sklmotion.placement as placement_module
from sklmotion.datasets import make_transfer_dataset
from sklmotion.metrics import floor_error, foot_skating
from sklmotion.placement import (
    GroundedPlacement,
    check_up_axis,
    find_feet,
    ground_contacts,
    hip_joints,
    support_height,
    swing_twist,
    up_axis_and_floor,
)
from sklmotion.procrustes import apply_rigid
from sklmotion.sequence import stack_sequences


@pytest.fixture(scope="module")
def data():
    return small_transfer_dataset()


def _fit(data, turn=None, target_frames=None, target_reference=None, source_joints=None,
         target_joints=None, **kw):
    """Fitted on the exact frame correspondences (no DTW, no regression)."""
    pairs = data.train
    Xs, ls = stack_sequences([p.source for p in pairs])
    Xt, lt = stack_sequences([p.target for p in pairs])
    offs_s = np.concatenate([[0], np.cumsum(ls)[:-1]])
    offs_t = np.concatenate([[0], np.cumsum(lt)[:-1]])
    rs = np.concatenate([o + np.arange(p.source.n_frames)
                         for o, p in zip(offs_s, pairs, strict=True)])
    rt = np.concatenate([o + p.correspondence for o, p in zip(offs_t, pairs, strict=True)])
    g = np.concatenate([np.full(p.source.n_frames, k) for k, p in enumerate(pairs)])
    Vs, Vt = Xs.reshape(len(Xs), -1, 3), Xt.reshape(len(Xt), -1, 3)
    ref_t = Vt[0] - Vt[0].mean(0) if target_reference is None else target_reference
    if target_frames is not None:
        Vt = target_frames
    seg_s, seg_t = data.source.segmentation, data.target.segmentation
    return GroundedPlacement(**kw).fit(
        Vs, Vt, source_faces=data.source.faces, target_faces=data.target.faces,
        source_reference=Vs[0] - Vs[0].mean(0), target_reference=ref_t,
        source_rows=rs, target_rows=rt, groups=g, fps=pairs[0].source.fps,
        source_root=seg_s.parts[seg_s.root], target_root=seg_t.parts[seg_t.root],
        source_attachments=[seg_s.bands[c] for c in seg_s.children(seg_s.root)],
        target_attachments=[seg_t.bands[c] for c in seg_t.children(seg_t.root)],
        source_joints=source_joints, target_joints=target_joints)


@pytest.fixture(scope="module")
def placement(data):
    return _fit(data)


def test_up_axis_floor_and_feet_found_from_the_data(data, placement):
    assert placement.source_up_.tolist() == [0, 0, 1] and placement.target_up_.tolist() == [0, 0, 1]
    assert abs(placement.target_floor_) < 0.01
    assert len(placement.source_feet_) == len(placement.target_feet_) == 2
    # y-up captures (the realistic convention): the same body turned -90 deg about x
    turn = Rotation.from_rotvec([-np.pi / 2, 0, 0]).as_matrix()
    walk = data.train[0].target.vertices @ turn.T
    up, floor = up_axis_and_floor(walk)
    assert up.tolist() == [0, 1, 0]
    assert floor == pytest.approx(placement.target_floor_, abs=1e-9)
    feet = find_feet(walk, data.target.faces, up)
    upright = find_feet(data.train[0].target.vertices, data.target.faces, [0, 0, 1])
    assert [f.tolist() for f in feet] == [f.tolist() for f in upright]
    # from all training motions: the same soles, give or take a vertex ring
    for fitted in placement.target_feet_:
        best = max(len(np.intersect1d(fitted, f)) / len(np.union1d(fitted, f)) for f in feet)
        assert best > 0.7
    # the feet are left and right: apart across the body (x), at the bottom
    x = [data.target.vertices[f, 0].mean() for f in placement.target_feet_]
    assert x[0] * x[1] < 0
    assert check_up_axis("-y").tolist() == [0, -1, 0]
    with pytest.raises(ValueError, match="up_axis"):
        check_up_axis("w")


def test_up_axis_sign_from_the_flat_soles_not_from_the_jitter_of_the_lowest_point(data):
    # a capture whose lowest vertices jitter from frame to frame more than the top of the
    # head moves (as on captured walks, where the lowest point passes from heel to toe
    # and from foot to foot): the soles still say where the floor is
    walk = data.train[0].target.vertices.copy()
    h = walk[..., 2]
    soles = h <= h.min(axis=1, keepdims=True) + 0.02
    jitter = np.random.default_rng(0).normal(0.0, 0.004, len(walk))
    walk[..., 2] += np.where(soles, jitter[:, None], 0.0)
    lo, hi = walk[..., 2].min(axis=1), walk[..., 2].max(axis=1)
    assert np.median(np.abs(np.diff(lo))) > np.median(np.abs(np.diff(hi)))  # the trap
    for turn in (np.eye(3), Rotation.from_rotvec([-np.pi / 2, 0, 0]).as_matrix()):
        up, _ = up_axis_and_floor(walk @ turn.T)
        np.testing.assert_allclose(up, turn @ [0, 0, 1.0], atol=1e-12)
        down, _ = up_axis_and_floor(-(walk @ turn.T))
        np.testing.assert_allclose(down, -(turn @ [0, 0, 1.0]), atol=1e-12)


def test_swing_twist_round_trip():
    R = Rotation.random(20, random_state=0)
    angle, swing = swing_twist(R.as_matrix(), [0, 0, 1])
    back = Rotation.from_rotvec(angle[:, None] * [0, 0, 1]) * Rotation.from_matrix(swing)
    np.testing.assert_allclose(back.as_matrix(), R.as_matrix(), atol=1e-10)
    # the swing leaves the up axis's heading alone: its rotation axis is horizontal
    np.testing.assert_allclose(Rotation.from_matrix(swing).as_rotvec()[:, 2], 0, atol=1e-10)


def _place_truth(placement, pair):
    truth = pair.target.vertices[pair.correspondence]
    # shapes without placement: each true frame moved to an arbitrary rigid placement
    R = Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix()
    aligned = truth @ R.T + [1.0, 2.0, 3.0]
    Rp, Tp, contacts = placement.place(pair.source.vertices, aligned, pair.source.fps)
    return apply_rigid(aligned, Rp, Tp), truth, contacts


def test_still_source_gives_still_target(data, placement):
    pair = data.test[0]
    still = pair.source.vertices[[10] * 100]
    shapes = pair.target.vertices[[pair.correspondence[10]] * 100]
    R, T, contacts = placement.place(still, shapes, pair.source.fps)
    out = apply_rigid(shapes, R, T)
    drift = np.linalg.norm(out.mean(1) - out[0].mean(0), axis=1).max()
    assert drift < 0.01 and contacts.any(axis=1).all()


def test_a_source_hand_through_the_floor_does_not_sink_the_target(data, placement):
    # the source's hand pushed 12 cm under the floor for some frames (a capture or
    # retargeting artefact): its feet still stand, and the target stays where it was
    pair = data.test[0]
    seg = data.source.segmentation
    arm = seg.parts[[c for c in seg.children(seg.root) if "arm" in c][0]]
    src = pair.source.vertices.copy()
    shapes = pair.target.vertices[pair.correspondence]
    frames = np.arange(10, 16)
    lowest_arm = src[frames][:, arm, 2].min(axis=1)
    src[frames[:, None], arm, 2] -= (lowest_arm - placement.source_floor_ + 0.12)[:, None]
    assert (src[frames].min(axis=1)[:, 2] < placement.source_floor_ - 0.11).all()
    R0, T0, _ = placement.place(pair.source.vertices, shapes, pair.source.fps)
    R1, T1, _ = placement.place(src, shapes, pair.source.fps)
    up = placement.target_up_
    # the feet of every frame stand as high as they did (the source's feet did not move)
    h0, h1 = apply_rigid(shapes, R0, T0) @ up, apply_rigid(shapes, R1, T1) @ up
    feet = np.concatenate(placement.target_feet_)
    np.testing.assert_allclose(h1[:, feet].min(axis=1), h0[:, feet].min(axis=1), atol=0.01)
    assert np.abs(h1.min(axis=1) - h0.min(axis=1)).max() < 0.02


def test_planted_feet_stay_planted_and_walk_travels_the_true_distance(data, placement):
    # exact target shapes, placed from the source alone: the feet the source stands on
    # stay put, on the floor, and the body covers the target's own distance
    out, truth, contacts = _place_truth(placement, data.test[0])
    gp = placement
    kw = dict(up_axis=gp.target_up_, floor=gp.target_floor_)
    assert contacts.any(axis=1).mean() > 0.5
    assert foot_skating(out, gp.target_feet_, 25.0, contacts=contacts, **kw) < 0.05
    assert floor_error(out, contacts.any(axis=1), **kw) < 0.01

    def travel(v):
        d = v.mean(1)[-1] - v.mean(1)[0]
        return np.linalg.norm(d[:2])

    assert travel(truth) > 1.0
    assert abs(travel(out) - travel(truth)) < 0.1 * travel(truth), (travel(out), travel(truth))
    # without planting the same shapes slide
    free, _, _ = _place_truth(_fit(data, plant_weight=0.0), data.test[0])
    assert foot_skating(free, gp.target_feet_, 25.0, contacts=contacts, **kw) > 0.05


def test_root_point_is_the_pelvis_between_the_hips(data):
    # the mean of the limb attachments below the torso's centre: the two hip bands
    placement = _fit(data, root_point="pelvis")
    seg = data.target.segmentation
    ref = placement.target_reference_
    torso = ref[seg.parts[seg.root]].mean(0)
    hips = [ref[seg.bands[c]].mean(0) for c in seg.children(seg.root)
            if ref[seg.bands[c]].mean(0)[2] < torso[2]]
    assert len(hips) == 2
    np.testing.assert_allclose(placement.target_anchor_, np.mean(hips, axis=0), atol=1e-12)
    assert abs(placement.target_anchor_[0] - torso[0]) < 0.02  # between the legs
    torso_point = _fit(data, root_point="torso")
    np.testing.assert_allclose(torso_point.target_anchor_, torso, atol=1e-12)
    with pytest.raises(ValueError, match="root_point='pelvis' needs limbs"):
        GroundedPlacement(root_point="pelvis").fit(
            data.train[0].source.vertices, data.train[0].target.vertices[:5],
            source_faces=data.source.faces, target_faces=data.target.faces,
            source_reference=data.source.vertices, target_reference=data.target.vertices,
            source_rows=np.arange(5), target_rows=np.arange(5), groups=np.zeros(5), fps=25.0)


def _band_joints(data, who):
    """Every limb of ``who`` with its band's centre on the fitted reference as its joint."""
    seg = getattr(data, who).segmentation
    ref = _fit(data).__getattribute__(f"{who}_reference_")
    return [(seg.parts[c], ref[seg.bands[c]].mean(0)) for c in seg.children(seg.root)]


def test_hips_are_the_joints_of_the_limbs_that_hold_the_feet(data, placement):
    seg = data.target.segmentation
    joints = _band_joints(data, "target")
    assert len(joints) == 4
    hips = hip_joints(joints, placement.target_feet_)
    legs = [c for c in seg.children(seg.root)
            if any(np.isin(f, seg.parts[c]).mean() > 0.5 for f in placement.target_feet_)]
    assert len(legs) == 2 and len(hips) == 2
    assert sorted(tuple(h[0][:3]) for h in hips) == sorted(tuple(seg.parts[c][:3]) for c in legs)
    with pytest.raises(ValueError, match="3-D point"):
        hip_joints([(seg.parts[legs[0]], np.zeros(2))], placement.target_feet_)


def test_hips_root_point_is_carried_by_the_pelvis_not_the_chest(data):
    hips = _fit(data, root_point="hips", source_joints=_band_joints(data, "source"),
                target_joints=_band_joints(data, "target"))
    assert hips.root_point_ == "hips" and len(hips.target_joints_) == 2
    centre = np.mean([c for _, c in hips.target_joints_], axis=0)
    np.testing.assert_allclose(hips.target_anchor_, centre, atol=1e-12)
    # frames that are rigid motions of the reference carry the hips rigidly
    ref = hips.target_reference_
    R = Rotation.from_rotvec([[0.1, -0.2, 0.4], [0.0, 0.3, -0.1]]).as_matrix()
    t = np.array([[0.5, -1.0, 0.2], [2.0, 0.3, -0.4]])
    frames = np.einsum("nab,vb->nva", R, ref) + t[:, None]
    Q, point = hips._root_pose(frames, "target")
    np.testing.assert_allclose(Q, R, atol=1e-9)
    np.testing.assert_allclose(point, np.einsum("nab,b->na", R, centre) + t, atol=1e-9)
    # a swaying chest moves the torso's centroid, not the hips
    seg = data.target.segmentation
    torso = seg.parts[seg.root]
    chest = torso[ref[torso, 2] > ref[torso, 2].mean() + 0.15]
    swayed = frames.copy()
    swayed[:, chest] += np.array([0.2, 0.0, 0.0])
    moved = hips._root_pose(swayed, "target")[1] - point
    torso_moved = swayed[:, torso].mean(1) - frames[:, torso].mean(1)
    assert np.abs(moved).max() < 0.1 * np.abs(torso_moved).max()
    with pytest.raises(ValueError, match="root_point='hips' needs the joints"):
        _fit(data, root_point="hips")


def test_auto_root_point_picks_the_path_that_transfers(data):
    # the target's chest sways sideways on its own: its torso centroid no longer
    # follows the source's, its pelvis still does
    seg = data.target.segmentation
    Xt, _ = stack_sequences([p.target for p in data.train])
    Vt = Xt.reshape(len(Xt), -1, 3).copy()
    ref = Vt[0] - Vt[0].mean(0)
    torso = seg.parts[seg.root]
    chest = torso[ref[torso, 2] > ref[torso, 2].mean() + 0.15]
    sway = 0.2 * np.sin(np.arange(len(Vt)) * 0.7)
    Vt[:, chest, 0] += sway[:, None]
    auto = _fit(data, target_frames=Vt)
    mismatch = auto.root_point_mismatch_
    assert auto.root_point_ == "pelvis" and mismatch["torso"] > 1.3 * mismatch["pelvis"]
    plain = _fit(data).root_point_mismatch_
    assert mismatch["torso"] > 1.3 * plain["torso"]
    assert mismatch["pelvis"] == pytest.approx(plain["pelvis"], rel=0.02)


def test_auto_follows_the_hips_only_when_their_paths_agree_clearly_better(data, monkeypatch):
    joints = {"source_joints": _band_joints(data, "source"),
              "target_joints": _band_joints(data, "target")}
    plain = _fit(data, **joints)
    mismatch = plain.root_point_mismatch_
    assert set(mismatch) == {"torso", "pelvis", "hips"}
    # on this synthetic pair the three nearly tie: the torso or pelvis is kept
    others = min(mismatch["torso"], mismatch["pelvis"])
    assert abs(mismatch["hips"] - others) < 0.1 * others and plain.root_point_ != "hips"
    # the target's torso and pelvis paths made to wander (as a bending body's skin
    # does), its hips not: the hips are followed
    root_path = GroundedPlacement._root_path

    def wandering(self, frames, who, point, anchor):
        R, P = root_path(self, frames, who, point, anchor)
        if who == "target" and point != "hips" and len(P) > 100:
            P = P + 0.05 * np.stack([np.sin(np.arange(len(P)) * 0.3),
                                     np.cos(np.arange(len(P)) * 0.2), np.zeros(len(P))], 1)
        return R, P

    monkeypatch.setattr(GroundedPlacement, "_root_path", wandering)
    hips = _fit(data, **joints)
    assert hips.root_point_ == "hips"
    assert hips.root_point_mismatch_["hips"] == pytest.approx(mismatch["hips"])
    assert hips.root_point_mismatch_["hips"] < 0.9 * min(
        hips.root_point_mismatch_["torso"], hips.root_point_mismatch_["pelvis"])


def _torso_tilt(frames, seg, up=(0, 0, 1.0)):
    """Angle (deg) of each frame's torso axis (torso centre to shoulders) to up."""
    torso = frames[:, seg.parts[seg.root]].mean(1)
    shoulders = np.mean([frames[:, seg.bands[c]].mean(1) for c in seg.children(seg.root)
                         if frames[0, seg.bands[c]].mean(0)[2] > torso[0, 2]], axis=0)
    axis = shoulders - torso
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return np.degrees(np.arccos(axis @ np.asarray(up)))


def test_a_target_that_holds_itself_otherwise_than_its_reference_keeps_its_lean(data):
    # every target frame leans 8 deg forward about its pelvis, but its reference does
    # not: the training pairs say the target holds its torso turned from the source's
    seg = data.target.segmentation
    lean = Rotation.from_rotvec([0, np.radians(8.0), 0]).as_matrix()

    def leaned(V):
        p = V[:, seg.parts[seg.root]].mean(1, keepdims=True)
        return (V - p) @ lean.T + p

    Xt, _ = stack_sequences([p.target for p in data.train])
    Vt = Xt.reshape(len(Xt), -1, 3)
    fitted = _fit(data, target_frames=leaned(Vt), target_reference=Vt[0] - Vt[0].mean(0))
    angle = np.degrees(Rotation.from_matrix(fitted.orientation_offset_).magnitude())
    assert 6.0 < angle < 10.0
    pair = data.test[0]
    truth = leaned(pair.target.vertices[pair.correspondence])
    Rp, Tp, _ = fitted.place(pair.source.vertices, truth, pair.source.fps)
    out = apply_rigid(truth, Rp, Tp)
    err = np.abs(_torso_tilt(out, seg) - _torso_tilt(truth, seg))
    assert err.mean() < 1.5, err.mean()
    # the same without the offset: the lean is lost
    fitted.orientation_offset_ = np.eye(3)
    Rp, Tp, _ = fitted.place(pair.source.vertices, truth, pair.source.fps)
    lost = np.abs(_torso_tilt(apply_rigid(truth, Rp, Tp), seg) - _torso_tilt(truth, seg))
    assert lost.mean() > 5.0, lost.mean()


def test_bad_parameters_are_named(data):
    with pytest.raises(ValueError, match="plant_weight"):
        _fit(data, plant_weight=-1)
    with pytest.raises(ValueError, match="floor"):
        _fit(data, floor=(0.0, 0.0, 0.0))


def test_travel_fitted_at_each_training_pair_s_own_frame_rate(data):
    # the same training motions, one of them exported at half the rate (every other source
    # frame): with each pair's own rate the travel fit hardly changes, with the first
    # pair's rate for all it reads that pair's half-second steps as one-second ones
    pairs = data.train
    full = _fit(data)
    slow = 1
    Vs, rs, rt, g, fps, offset = [], [], [], [], [], 0
    Xt, lt = stack_sequences([p.target for p in pairs])
    offs_t = np.concatenate([[0], np.cumsum(lt)[:-1]])
    for k, p in enumerate(pairs):
        keep = np.arange(0, p.source.n_frames, 2 if k == slow else 1)
        Vs.append(p.source.vertices[keep])
        rs.append(offset + np.arange(len(keep)))
        rt.append(offs_t[k] + p.correspondence[keep])
        g.append(np.full(len(keep), k))
        fps.append(p.source.fps / (2 if k == slow else 1))
        offset += len(keep)
    Vs, rs, rt, g = np.concatenate(Vs), np.concatenate(rs), np.concatenate(rt), np.concatenate(g)
    Vt = Xt.reshape(len(Xt), -1, 3)
    seg_s, seg_t = data.source.segmentation, data.target.segmentation

    def fit(rate):
        return GroundedPlacement().fit(
            Vs, Vt, source_faces=data.source.faces, target_faces=data.target.faces,
            source_reference=full.source_reference_, target_reference=full.target_reference_,
            source_rows=rs, target_rows=rt, groups=g, fps=rate,
            source_root=seg_s.parts[seg_s.root], target_root=seg_t.parts[seg_t.root],
            source_attachments=[seg_s.bands[c] for c in seg_s.children(seg_s.root)],
            target_attachments=[seg_t.bands[c] for c in seg_t.children(seg_t.root)])

    own, first = fit(fps), fit(fps[0])
    speeds = np.array([0.3, 0.8])
    assert np.abs(own.travel_ratio(speeds) - full.travel_ratio(speeds)).max() < 0.02
    assert np.abs(first.travel_ratio(speeds) - full.travel_ratio(speeds)).max() > \
        2 * np.abs(own.travel_ratio(speeds) - full.travel_ratio(speeds)).max()
    with pytest.raises(ValueError, match="one per training pair"):
        fit(fps[:-1])
    with pytest.raises(ValueError, match="positive finite"):
        fit([0.0] * len(fps))


def test_a_calibration_frame_recorded_elsewhere_is_left_out_of_the_fit(data, placement,
                                                                        monkeypatch):
    # the realistic pairs' brisk walk starts with the skeleton's rest pose two metres
    # from where the walk begins; its half-second step over the jump weighed as dozens
    # of steps in the travel fit and its start decided where transfers start
    pairs = data.train
    Xs, ls = stack_sequences([p.source for p in pairs])
    Xt, lt = stack_sequences([p.target for p in pairs])
    offs_s, offs_t = np.cumsum(ls) - ls, np.cumsum(lt) - lt
    rs = np.concatenate([o + np.arange(p.source.n_frames)
                         for o, p in zip(offs_s, pairs, strict=True)])
    rt = np.concatenate([o + p.correspondence for o, p in zip(offs_t, pairs, strict=True)])
    g = np.concatenate([np.full(p.source.n_frames, k) for k, p in enumerate(pairs)])
    Vs, Vt = Xs.reshape(len(Xs), -1, 3), Xt.reshape(len(Xt), -1, 3)
    away = np.array([2.0, 0.0, 0.0])  # the same pose, elsewhere, in both captures
    Vs, Vt = np.concatenate([Vs, Vs[:1] + away]), np.concatenate([Vt, Vt[:1] + away])
    k = 2  # prepended to the third pair
    at = np.flatnonzero(g == k)[0]
    rs_cal, rt_cal = np.insert(rs, at, len(Vs) - 1), np.insert(rt, at, len(Vt) - 1)
    g_cal = np.insert(g, at, k)
    seg_s, seg_t = data.source.segmentation, data.target.segmentation

    def fit(rows_s, rows_t, groups):
        return GroundedPlacement().fit(
            Vs, Vt, source_faces=data.source.faces, target_faces=data.target.faces,
            source_reference=placement.source_reference_,
            target_reference=placement.target_reference_,
            source_rows=rows_s, target_rows=rows_t, groups=groups, fps=pairs[0].source.fps,
            source_root=seg_s.parts[seg_s.root], target_root=seg_t.parts[seg_t.root],
            source_attachments=[seg_s.bands[c] for c in seg_s.children(seg_s.root)],
            target_attachments=[seg_t.bands[c] for c in seg_t.children(seg_t.root)])

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no cut in the data itself
        clean = fit(rs, rt, g)
    jumps = (f"source {2.0 / placement.source_height_:.2g}, target "
             f"{2.0 / placement.target_height_:.2g} body heights")
    with pytest.warns(UserWarning, match=rf"training pair {k}, between its matched frames 0 "
                      rf"and 1: {jumps};.*\(1 matched frames left out\)"):
        cut = fit(rs_cal, rt_cal, g_cal)
    for name in ("travel_scale_", "travel_speed_slope_", "heading_scale_",
                 "orientation_offset_", "start_offset_", "root_point_", "start_point_"):
        np.testing.assert_array_equal(getattr(cut, name), getattr(clean, name), err_msg=name)
    # what the fit read before: the jump as a step of the travel, a start elsewhere
    monkeypatch.setattr(placement_module, "_CUT_SPEED", np.inf)
    blind = fit(rs_cal, rt_cal, g_cal)
    assert abs(blind.travel_scale_ - clean.travel_scale_) > 1e-3


def test_the_start_is_placed_by_the_point_the_training_starts_agree_on(data, placement):
    import copy

    assert placement.start_point_ in ("pelvis", "torso")
    assert placement.start_offset_.shape == (3,)
    pair = data.test[0]
    shapes = pair.target.vertices[pair.correspondence]
    R, T, _ = placement.place(pair.source.vertices, shapes, pair.source.fps)
    # the start follows the source: the source moved on the floor, the target moves as far
    shift = np.array([0.7, -0.4, 0.0])
    R2, T2, _ = placement.place(pair.source.vertices + shift, shapes, pair.source.fps)
    np.testing.assert_allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(T2, T + shift, atol=1e-6)
    # the start point is the root point's twin when they coincide, and a model saved
    # before the start point (no start attributes) places by its root point, as it did
    old = copy.deepcopy(placement)
    for name in ("start_point_", "source_start_anchor_", "target_start_anchor_"):
        delattr(old, name)
    same = copy.deepcopy(placement)
    same.start_point_ = same.root_point_
    same.source_start_anchor_, same.target_start_anchor_ = same.source_anchor_, same.target_anchor_
    np.testing.assert_allclose(old.place(pair.source.vertices, shapes, pair.source.fps)[1],
                               same.place(pair.source.vertices, shapes, pair.source.fps)[1],
                               atol=1e-9)


def test_a_source_that_jumps_between_two_frames_is_placed_as_two_motions(data, placement):
    # a calibration pose 2 m away before the walk: followed through the jump, the
    # smoothed travel and the speed-dependent ratio sent the target metres off
    pair = data.test[0]
    shapes = pair.target.vertices[pair.correspondence]
    walk, fps = pair.source.vertices, pair.source.fps
    R, T, contacts = placement.place(walk, shapes, fps)
    cut = np.concatenate([walk[:1] + [0.0, 2.0, 0.0], walk])
    heights = f"{2.0 / placement.source_height_:.2g} body heights"
    with pytest.warns(UserWarning, match=rf"between frames 0 and 1 \({heights}\)") as rec:
        R2, T2, contacts2 = placement.place(cut, np.concatenate([shapes[:1], shapes]), fps)
    assert rec[0].filename == __file__  # the warning names the caller's line
    assert len(R2) == len(T2) == len(contacts2) == len(walk) + 1
    np.testing.assert_array_equal(R2[1:], R)
    np.testing.assert_array_equal(T2[1:], T)
    np.testing.assert_array_equal(contacts2[1:], contacts)
    first = apply_rigid(shapes[:1], R2[:1], T2[:1])[0]  # the pose elsewhere stays there
    assert np.linalg.norm(first.mean(0) - (walk[0].mean(0) + [0, 2, 0])) < 0.5


def test_one_take_started_elsewhere_does_not_move_every_start(data, placement):
    # the target of one training pair captured 1 m further along x: a mean of the three
    # start offsets would move a third of that, their median stays between the others
    Xt, lt = stack_sequences([p.target for p in data.train])
    Vt = Xt.reshape(len(Xt), -1, 3).copy()
    k = 1
    Vt[np.sum(lt[:k]):np.sum(lt[:k + 1])] += [1.0, 0.0, 0.0]
    moved = _fit(data, target_frames=Vt)
    assert moved.start_point_ == placement.start_point_
    assert np.linalg.norm(moved.start_offset_ - placement.start_offset_) < 0.05
    assert moved.travel_scale_ == pytest.approx(placement.travel_scale_, rel=1e-9)


def test_support_height_holds_the_ground_the_body_last_and_next_stands_on():
    lowest = np.array([0.3, 0.0, 0.1, 0.17, 0.25, 0.17, 0.4])
    standing = np.array([False, True, False, True, False, True, False])
    np.testing.assert_allclose(support_height(lowest, standing),
                               [0.0, 0.0, 0.0, 0.17, 0.17, 0.17, 0.17])
    np.testing.assert_array_equal(support_height(lowest, np.zeros(7, bool)), np.zeros(7))
    with pytest.raises(ValueError, match="same length"):
        support_height(lowest, standing[:-1])


@pytest.fixture(scope="module")
def stairs(data):
    """Both subjects of ``data`` up and down one shared staircase."""
    return make_transfer_dataset(0, subjects=(data.source, data.target), train_kinds=("walk",),
                                 test_kinds=("upstairs", "downstairs")).test


def test_shared_ground_puts_the_target_on_the_source_s_steps(data, stairs):
    # one staircase for both: with ground="shared" the target stands on the very steps
    # the source stands on; "scaled" (the default) lifts them by the height ratio
    for ground, worst in (("shared", 0.01), ("scaled", None)):
        placement = _fit(data, ground=ground)
        for pair in stairs:
            out, truth, contacts = _place_truth(placement, pair)
            standing = contacts.any(axis=1)
            assert standing.mean() > 0.5
            off = np.abs(out[..., 2].min(axis=1) - truth[..., 2].min(axis=1))[standing]
            if worst is None:
                assert off.max() > 0.04, (pair.kind, off.max())
            else:
                assert off.max() < worst, (pair.kind, off.max())


def test_lock_feet_holds_a_sliding_foot_by_bending_its_leg_only():
    from sklmotion.placement import leg_weights, lock_feet

    # a vertical "leg" of 11 vertices from the hip (z=1) to a 4-vertex flat foot (z=0)
    leg_ref = np.column_stack([np.zeros(11), np.zeros(11), np.linspace(1.0, 0.1, 11)])
    foot_ref = np.array([[-0.05, 0, 0.0], [0.05, 0, 0.0], [-0.05, 0.1, 0.0], [0.05, 0.1, 0.0]])
    ref = np.vstack([leg_ref, foot_ref])
    leg, foot = np.arange(15), np.arange(11, 15)
    w = leg_weights(ref, leg, foot, hip=[0, 0, 1.0])
    assert w[0] == 0 and np.all(np.diff(w[:11]) >= 0) and np.all(w[11:] > 0.99)
    # 20 frames; the foot stands in frames 5-14 but slides 1 cm a frame in x
    n = 20
    V = np.repeat(ref[None], n, axis=0)
    slide = np.zeros(n)
    slide[5:15] = 0.01 * np.arange(10)
    slide[15:] = slide[14]
    V[:, foot, 0] += slide[:, None]
    contacts = np.zeros((n, 1), bool)
    contacts[5:15] = True
    out = lock_feet(V, [foot], [(leg, w)], contacts, [0, 0, 1.0], tol=0.01, ease=2)
    held = out[5:15][:, foot]
    np.testing.assert_allclose(np.diff(held[..., 0], axis=0), 0, atol=1e-6)  # no sliding
    np.testing.assert_allclose(out[:, 0], V[:, 0])  # the hip does not move
    np.testing.assert_allclose(out[..., 2], V[..., 2])  # nor does anything vertically
    np.testing.assert_allclose(out[:3], V[:3])  # far from the run: untouched
    np.testing.assert_allclose(out[17:], V[17:])
    # the least offset: centred over the run
    np.testing.assert_allclose((out - V)[5:15, foot, 0].mean(), 0, atol=1e-6)


def test_contacts_hold_through_per_frame_jitter_but_not_on_a_moving_foot():
    # one foot of 20 vertices on the floor, plus a head 1.8 m up; the whole body shifted
    # by 2 mm of independent noise in every frame (registration jitter), 25 fps
    rng = np.random.default_rng(0)
    n, fps = 60, 25.0
    sole = np.c_[rng.uniform(0, 0.25, 20), rng.uniform(0, 0.1, 20), np.zeros(20)]
    still = np.broadcast_to(np.vstack([sole, [[0.1, 0.05, 1.8]]]), (n, 21, 3)).copy()
    moving = still + np.c_[0.2 * np.arange(n) / fps, np.zeros((n, 2))][:, None]  # 0.2 m/s
    jitter = 0.002 * rng.normal(size=(n, 1, 3))
    feet, up = [np.arange(20)], [0, 0, 1.0]
    kw = dict(fps=fps, speed_tol=0.05, height_tol=0.02, body_height=1.8)
    clean = ground_contacts(still, feet, up, 0.0, window=0.0, **kw)
    assert clean.all()
    frame_to_frame = ground_contacts(still + jitter, feet, up, 0.0, window=0.0, **kw)
    assert frame_to_frame.mean() < 0.5  # 2 mm per frame is 0.1 m/s at 25 fps
    assert ground_contacts(still + jitter, feet, up, 0.0, window=0.2, **kw).all()
    # a foot sliding at 0.2 m/s (twice the tolerance) is in contact with no window
    for window in (0.0, 0.2, 0.5):
        assert not ground_contacts(moving + jitter, feet, up, 0.0, window=window, **kw).any()
    # frame-to-frame contacts are always kept
    walk = still + np.c_[0.3 * np.sin(np.arange(n) / 3.0), np.zeros((n, 2))][:, None]
    f2f = ground_contacts(walk, feet, up, 0.0, window=0.0, **kw)
    assert (ground_contacts(walk, feet, up, 0.0, window=0.2, **kw) >= f2f).all() and f2f.any()


def test_a_jittering_source_still_plants_the_target_s_feet(data, placement):
    # the source's whole body shifted by 2 mm of noise in every frame: with a contact
    # window the target's feet stay planted where the clean source's contacts are
    pair = data.test[0]
    truth = pair.target.vertices[pair.correspondence]
    fps = pair.source.fps
    clean = placement.place(pair.source.vertices, truth, fps)[2]
    noisy = pair.source.vertices + 0.002 * np.random.default_rng(0).normal(
        size=(pair.source.n_frames, 1, 3))
    kw = dict(up_axis=placement.target_up_, floor=placement.target_floor_)
    skating = {}
    for window in (0.0, 0.2):
        gp = copy.deepcopy(placement).set_params(contact_window=window)
        R, T, _ = gp.place(noisy, truth, fps)
        skating[window] = foot_skating(apply_rigid(truth, R, T), placement.target_feet_, fps,
                                       contacts=clean, **kw)
    assert skating[0.2] < 0.02 < skating[0.0], skating
