"""Left-right mirrored training motions: the mirror map and MotionTransfer(mirror=...)."""

import warnings

import numpy as np
import pytest
from _datasets import small_transfer_dataset
from scipy.spatial.transform import Rotation

from sklmotion import MeshSequence, MotionTransfer
from sklmotion.mirror import (
    SYMMETRY_TOLERANCE,
    mirror_frames,
    mirror_map,
    mirror_sequence,
    symmetric_frame,
    symmetry_plane,
)


@pytest.fixture(scope="module")
def data():
    return small_transfer_dataset()


def _centroid(frames, idx):
    return frames[..., idx, :].mean(axis=-2)


def test_symmetry_plane_is_found_on_a_turned_and_moved_body(data):
    subject = data.source
    R = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix()
    V = subject.vertices @ R.T + [0.4, -1.0, 2.0]
    normal, offset, residual = symmetry_plane(V, subject.faces)
    # the generated body is symmetric about x = 0 before the turn and the move
    true_normal = R[:, 0]
    assert abs(abs(normal @ true_normal) - 1) < 1e-4
    assert abs(offset * np.sign(normal @ true_normal) - true_normal @ [0.4, -1.0, 2.0]) < 2e-3
    assert residual < 0.02  # to the surface samples: vertices and triangle centroids


def test_the_mirror_map_swaps_the_sides_and_undoes_itself(data):
    subject = data.target
    seg = subject.segmentation
    m = mirror_map(subject.vertices, subject.faces, seg)
    assert m.partners == {"torso": "torso", "left_arm": "right_arm", "right_arm": "left_arm",
                          "left_leg": "right_leg", "right_leg": "left_leg"}
    assert m.residual < 0.005 and np.allclose(m.weights.sum(axis=1), 1)
    # a walk frame mirrored: its left hand is where the right hand's mirror image was
    frames = data.train[0].target.vertices[[5, 20]]
    once = mirror_frames(frames, m)
    left, right = seg.parts["left_arm"], seg.parts["right_arm"]
    reflect = np.eye(3) - 2 * np.outer(m.normal, m.normal)
    expected = (_centroid(frames, right) - m.offset * m.normal) @ reflect.T \
        + m.offset * m.normal
    assert np.abs(_centroid(once, left) - expected).max() < 0.01
    assert np.abs(_centroid(frames, left) - _centroid(once, left)).max() > 0.05
    # mirrored twice is the motion again, to the map's interpolation
    twice = mirror_frames(once, m)
    size = np.ptp(subject.vertices, axis=0).max()
    assert np.sqrt(np.mean(np.sum((twice - frames) ** 2, axis=-1))) < 0.005 * size


def test_mirror_sequence_keeps_mesh_rate_and_names_itself(data):
    seq = data.train[0].source
    m = mirror_map(data.source.vertices, data.source.faces, data.source.segmentation)
    out = mirror_sequence(seq, m)
    assert out.fps == seq.fps and out.n_frames == seq.n_frames
    np.testing.assert_array_equal(out.faces, seq.faces)
    assert out.name.endswith("(mirrored)")


def test_a_posed_body_is_far_from_its_mirror_image(data):
    # one arm raised 0.2 m: the plane still swaps the sides, and the map says how far
    # from symmetric the pose is (3% of the size, against 0.4% at rest)
    subject = data.source
    seg = subject.segmentation
    size = np.ptp(subject.vertices, axis=0).max()
    V = subject.vertices.copy()
    V[seg.parts["left_arm"]] += [0.0, 0.0, 0.2]
    m = mirror_map(V, subject.faces, seg)
    assert m.partners["left_arm"] == "right_arm" and abs(m.normal[0]) > 0.99
    assert m.residual > 0.02 * size > 3 * mirror_map(subject.vertices, subject.faces,
                                                     seg).residual
    # raised 0.6 m, above the head: no plane pairs the parts off as two sides
    V[seg.parts["left_arm"]] += [0.0, 0.0, 0.4]
    with pytest.raises(ValueError, match="pairs its parts off"):
        mirror_map(V, subject.faces, seg)


def _fit(data, **kw):
    pairs = data.train
    return MotionTransfer(random_state=0, n_components=6, **kw).fit(
        [p.source for p in pairs], [p.target for p in pairs], [p.keyposes for p in pairs],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)


@pytest.fixture(scope="module")
def mirrored(data):
    pairs = data.train
    return MotionTransfer(random_state=0, n_components=6).fit(
        [p.source for p in pairs], [p.target for p in pairs], [p.keyposes for p in pairs],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation,
        source_rest=data.source.vertices, target_rest=data.target.vertices)


def test_mirrored_training_doubles_the_pairs_but_not_the_world_placement(data, mirrored):
    plain = _fit(data, mirror=False)
    assert mirrored.mirrored_ and not plain.mirrored_
    n = len(data.train)
    assert set(np.unique(mirrored.dense_.pair)) == set(range(2 * n))
    # the world placement and the start offsets read the captured motions only (a
    # mirror image starts on the other side); their dense pairs move a little with the
    # part PCAs, which learn the mirror images too
    np.testing.assert_allclose(mirrored.start_offset_, plain.start_offset_, atol=1e-12)
    np.testing.assert_allclose(mirrored.placement_.start_offset_,
                               plain.placement_.start_offset_, atol=1e-3)
    for name in ("travel_scale_", "heading_scale_", "height_scale_"):
        np.testing.assert_allclose(getattr(mirrored.placement_, name),
                                   getattr(plain.placement_, name), rtol=0.02)
    out = mirrored.transfer(data.test[0].source)
    assert out.n_frames == data.test[0].source.n_frames and np.isfinite(out.vertices).all()


def test_a_mirrored_training_motion_is_transferred_like_its_mirror_image(data, mirrored):
    # the transfer of a mirrored source motion, mirrored back, is close to the transfer
    # of the motion itself: both were learnt
    ms = mirror_map(data.source.vertices, data.source.faces, data.source.segmentation)
    mt = mirror_map(data.target.vertices, data.target.faces, data.target.segmentation)
    source = data.train[0].source
    direct = mirrored.transfer(source).vertices
    back = mirror_frames(mirrored.transfer(mirror_sequence(source, ms)).vertices, mt)
    shape = [np.sqrt(np.mean(np.sum((a - a.mean(0) - (b - b.mean(0))) ** 2, axis=-1)))
             for a, b in zip(direct, back, strict=True)]
    size = np.ptp(data.target.vertices, axis=0).max()
    assert np.median(shape) < 0.01 * size


def _arm_raised(sequence, segmentation, lift=0.2):
    V = sequence.vertices.copy()
    V[:, segmentation.parts["left_arm"]] += [0.0, 0.0, lift]
    return MeshSequence(V, sequence.faces, fps=sequence.fps, name=sequence.name)


def test_symmetric_frame_finds_the_one_symmetric_pose(data):
    # every frame posed with one arm raised but a calibration pose held for 0.4 s, and
    # a take starting in it: the rest pose, turned and moved
    subject = data.source
    seg = subject.segmentation
    motions = [_arm_raised(p.source, seg) for p in data.train]
    R = Rotation.from_rotvec([0.0, 0.7, 0.0]).as_matrix()
    held = motions[1].vertices.copy()
    held[20:30] = subject.vertices @ R.T + [1.0, 0.0, -0.5]
    motions[1] = MeshSequence(held, motions[1].faces, fps=motions[1].fps)
    k, f, asymmetry = symmetric_frame(motions, seg)
    assert k == 1 and 20 <= f < 30
    size = np.ptp(subject.vertices, axis=0).max()
    rest = mirror_map(subject.vertices, subject.faces, seg).residual / size
    assert asymmetry < 3 * rest + 0.002
    first = motions[2].vertices.copy()
    first[0] = subject.vertices + [0.0, 0.1, 0.3]
    motions[1] = _arm_raised(data.train[1].source, seg)
    motions[2] = MeshSequence(first, motions[2].faces, fps=motions[2].fps)
    assert symmetric_frame(motions, seg)[:2] == (2, 0)
    # without them the best frame is a posed one, far from symmetric
    motions[2] = _arm_raised(data.train[2].source, seg)
    assert symmetric_frame(motions, seg)[2] > SYMMETRY_TOLERANCE


def test_without_rest_poses_the_most_symmetric_training_frames_are_mirrored(data, mirrored):
    # the synthetic motions hold moments as symmetric as the rest pose (a jump's take-off)
    found = _fit(data)
    assert found.mirrored_
    for who, subject in (("source", data.source), ("target", data.target)):
        pose = found.mirror_poses_[who]
        assert pose["sequence"] is not None and pose["asymmetry"] < SYMMETRY_TOLERANCE
        assert mirrored.mirror_poses_[who]["sequence"] is None  # the rest pose given
        # the map found on that frame pairs the rest pose's vertices as the rest's own map
        seq = getattr(data.train[pose["sequence"]], who)
        maps = [mirror_map(V, subject.faces, subject.segmentation)
                for V in (subject.vertices, seq.vertices[pose["frame"]])]
        partner = [np.einsum("vjc,vj->vc", subject.vertices[m.triangles], m.weights)
                   for m in maps]
        size = np.ptp(subject.vertices, axis=0).max()
        assert np.median(np.linalg.norm(partner[0] - partner[1], axis=1)) < 0.01 * size
    # `sklmotion fit` names the frames (and the rest poses of the other model)
    from sklmotion.cli import mirror_summary

    captures = {"source": [p.source for p in data.train], "target": [p.target for p in data.train],
                "source_segmentation": data.source.segmentation, "source_rest": None}
    pose = found.mirror_poses_["target"]
    name = data.train[pose["sequence"]].target.name
    assert f"target: frame {pose['frame']} of {name!r}, {pose['asymmetry']:.2%} of its " \
        "size" in mirror_summary(found, captures, "pairs.json")
    assert "source: its rest pose" in mirror_summary(mirrored, captures, "pairs.json")
    test = data.test[0].source
    a, b = found.transfer(test).vertices, mirrored.transfer(test).vertices
    size = np.ptp(data.target.vertices, axis=0).max()
    assert np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))) < 0.02 * size


def test_captures_without_a_symmetric_moment_are_not_mirrored(data):
    pairs = data.train
    raised = [_arm_raised(p.source, data.source.segmentation) for p in pairs]
    args = (raised, [p.target for p in pairs], [p.keyposes for p in pairs])
    segs = dict(source_segmentation=data.source.segmentation,
                target_segmentation=data.target.segmentation)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # "auto" says nothing: nothing to mirror
        model = MotionTransfer(n_components=6, random_state=0).fit(*args, **segs)
    assert not model.mirrored_
    assert model.mirror_poses_["source"]["asymmetry"] > SYMMETRY_TOLERANCE
    with pytest.raises(ValueError, match="no training frame of the source is a symmetric"):
        MotionTransfer(n_components=6, mirror=True).fit(*args, **segs)
    # their rest poses given, they are
    assert MotionTransfer(n_components=6, random_state=0).fit(
        *args, **segs, source_rest=data.source.vertices,
        target_rest=data.target.vertices).mirrored_


def test_mirror_options_and_rest_poses_are_checked(data):
    pairs = data.train
    args = ([p.source for p in pairs], [p.target for p in pairs], [p.keyposes for p in pairs])
    segs = dict(source_segmentation=data.source.segmentation,
                target_segmentation=data.target.segmentation)
    with pytest.raises(ValueError, match="both, or neither"):
        MotionTransfer(n_components=6).fit(*args, **segs, source_rest=data.source.vertices)
    shuffled = data.source.vertices[np.random.default_rng(0).permutation(900)]
    with pytest.raises(ValueError, match="source_rest does not look like the source mesh"):
        MotionTransfer(n_components=6).fit(*args, **segs, source_rest=shuffled,
                                           target_rest=data.target.vertices)
    # in centimetres it is still the same mesh: the map needs no unit
    assert MotionTransfer(n_components=6, random_state=0, mirror=True).fit(
        *args, **segs, source_rest=100 * data.source.vertices,
        target_rest=data.target.vertices).mirrored_
    with pytest.raises(ValueError, match="source_rest must be the source mesh's 900"):
        MotionTransfer(n_components=6).fit(*args, **segs, source_rest=data.source.vertices[1:],
                                           target_rest=data.target.vertices)
    # a rest pose that is not symmetric: "auto" warns and learns the captured pairs only
    posed = data.target.vertices.copy()
    posed[data.target.segmentation.parts["left_arm"]] += [0.0, 0.0, 0.2]
    with pytest.warns(UserWarning, match="target_rest is not a symmetric pose") as rec:
        model = MotionTransfer(n_components=6, random_state=0).fit(
            *args, **segs, source_rest=data.source.vertices, target_rest=posed)
    assert rec[0].filename == __file__  # names the call of fit, not sklmotion's line
    assert not model.mirrored_
    with pytest.raises(ValueError, match="target_rest is not a symmetric pose"):
        MotionTransfer(n_components=6, mirror=True).fit(
            *args, **segs, source_rest=data.source.vertices, target_rest=posed)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        off = MotionTransfer(n_components=6, mirror=False, random_state=0).fit(
            *args, **segs, source_rest=data.source.vertices, target_rest=posed)
    assert not off.mirrored_
    with pytest.raises(ValueError, match="mirror"):
        MotionTransfer(mirror="yes").fit(*args, **segs)


def test_auto_does_not_mirror_the_whole_body_mode_but_true_does(data):
    pairs = data.train[:2]
    args = ([p.source for p in pairs], [p.target for p in pairs], [p.keyposes for p in pairs])
    rests = dict(source_rest=data.source.vertices, target_rest=data.target.vertices)
    assert not MotionTransfer(n_components=4, random_state=0).fit(*args, **rests).mirrored_
    model = MotionTransfer(n_components=4, random_state=0, mirror=True).fit(*args, **rests)
    assert model.mirrored_ and len(np.unique(model.dense_.pair)) == 4
