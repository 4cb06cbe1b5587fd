"""The default transfer benchmark: structure, frame rates, ground truth, keyposes."""

import numpy as np
import pytest

from sklmotion.datasets.body import SOURCE_PROPORTIONS, TARGET_PROPORTIONS, make_subject
from sklmotion.datasets.motions import NOVEL_KINDS, TRAINING_KINDS
from sklmotion.datasets.transfer import (
    MotionPair,
    TransferDataset,
    click_keyposes,
    make_transfer_dataset,
    phase_correspondence,
)


@pytest.fixture(scope="module")
def subjects():
    # The default pair's shapes at lower resolution (make_subject_pair: 2700 / 5000
    # vertices) keep the tests fast; motions, frame counts and ground truth do not depend
    # on the resolution.
    return (make_subject(900, SOURCE_PROPORTIONS, name="source", random_state=1),
            make_subject(1200, TARGET_PROPORTIONS, name="target", random_state=2))


@pytest.fixture(scope="module")
def dataset(subjects):
    return make_transfer_dataset(0, subjects=subjects)


def test_structure_and_frame_rates(dataset, subjects):
    assert isinstance(dataset, TransferDataset)
    assert dataset.source is subjects[0] and dataset.target is subjects[1]
    assert [p.kind for p in dataset.train] == list(TRAINING_KINDS)
    assert [p.kind for p in dataset.test] == list(NOVEL_KINDS)
    for p in dataset.train + dataset.test:
        assert p.source.fps == 25.0 and p.target.fps == 50.0
        assert p.source.metadata["kind"] == p.target.metadata["kind"] == p.kind
        assert p.source.n_vertices == dataset.source.n_vertices
        assert p.target.n_vertices == dataset.target.n_vertices
        assert np.array_equal(p.target.faces, dataset.target.faces)
        assert p.correspondence.shape == (p.source.n_frames,)
    assert dataset.pair("duck") is dataset.test[0]
    with pytest.raises(KeyError, match="no pair of kind 'moonwalk'"):
        dataset.pair("moonwalk")


def test_training_set_size_is_like_the_papers(dataset):
    # ~70 source frames per motion, ~350 frame pairs after densification.
    n = [p.source.n_frames for p in dataset.train]
    assert 300 <= sum(n) <= 400
    assert all(55 <= k <= 90 for k in n)
    assert sum(len(p.keyposes) for p in dataset.train) == 25


def test_correspondence_matches_phase(dataset):
    for p in dataset.train + dataset.test:
        ps, pt = p.source.metadata["phase"], p.target.metadata["phase"]
        c = p.correspondence
        # Brute force: the nearest target phase for every source phase.
        brute = np.argmin(np.abs(pt[None, :] - ps[:, None]), axis=1)
        np.testing.assert_array_equal(pt[c], pt[brute])
        # Within half a target frame step of the source phase.
        gaps = np.diff(pt)
        last = len(gaps) - 1
        local = np.maximum(gaps[np.clip(c - 1, 0, last)], gaps[np.clip(c, 0, last)])
        assert np.all(np.abs(ps - pt[c]) <= 0.5 * local + 1e-12), p.kind
        # Monotone, ends matched, and reachable by the densifier's steps (<= 3 runs).
        d = np.diff(c)
        assert d.min() >= 0 and d.max() <= 4, p.kind
        assert c[0] == 0 and c[-1] == p.target.n_frames - 1
        # Not a linear resampling: the two subjects' timings differ.
        linear = np.round(np.arange(p.source.n_frames) * (p.target.n_frames - 1)
                          / (p.source.n_frames - 1))
        assert np.abs(c - linear).max() >= 2, p.kind


def test_keyposes_in_order_and_near_the_truth(dataset):
    off = 0
    for p in dataset.train + dataset.test:
        k = p.keyposes
        assert k.shape == (5, 2)
        assert np.all(np.diff(k, axis=0) > 0), p.kind
        ps, pt = p.source.metadata["phase"], p.target.metadata["phase"]
        assert np.all(np.abs(ps[k[:, 0]] - pt[k[:, 1]]) < 0.05), p.kind
        assert np.all(np.abs(p.correspondence[k[:, 0]] - k[:, 1]) <= 6), p.kind
        # spread over the motion
        assert ps[k[0, 0]] < 0.15 and ps[k[-1, 0]] > 0.85
        off += int(np.sum(p.correspondence[k[:, 0]] != k[:, 1]))
    assert off > 10  # clicked by hand: most are a frame or two off


def test_deterministic_and_seed_dependent(subjects):
    kw = dict(subjects=subjects, train_kinds=("walk",), test_kinds=("push",))
    a = make_transfer_dataset(3, **kw)
    b = make_transfer_dataset(3, **kw)
    c = make_transfer_dataset(4, **kw)
    for pa, pb in zip(a.train + a.test, b.train + b.test, strict=True):
        assert np.array_equal(pa.source.vertices, pb.source.vertices)
        assert np.array_equal(pa.target.vertices, pb.target.vertices)
        assert np.array_equal(pa.keyposes, pb.keyposes)
        assert np.array_equal(pa.correspondence, pb.correspondence)
    assert not np.array_equal(a.train[0].keyposes, c.train[0].keyposes) or \
        a.train[0].source.n_frames != c.train[0].source.n_frames


def test_repr_is_readable(dataset):
    text = repr(dataset)
    assert "TransferDataset(" in text and "kind='walk'" in text and "kind='duck'" in text
    assert "@ 50 fps" in text and "source frames" in text


def test_phase_correspondence_against_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(20):
        ps = np.sort(rng.uniform(0, 1, rng.integers(2, 40)))
        pt = np.sort(rng.uniform(0, 1, rng.integers(1, 90)))
        c = phase_correspondence(ps, pt)
        best = np.abs(pt[None] - ps[:, None]).min(axis=1)
        np.testing.assert_allclose(np.abs(pt[c] - ps), best)
        assert np.all(np.diff(c) >= 0)
    with pytest.raises(ValueError, match="non-decreasing"):
        phase_correspondence([0.0, 0.5, 0.2], [0.0, 1.0])


def test_click_keyposes_validation():
    with pytest.raises(ValueError, match="n_keyposes"):
        click_keyposes(np.linspace(0, 1, 4), np.linspace(0, 1, 8), n_keyposes=5)


def test_motion_pair_validates(dataset):
    p = dataset.train[0]
    with pytest.raises(ValueError, match="keyposes must be an"):
        MotionPair(p.source, p.target, np.zeros((5, 3), int), p.correspondence, "walk")
    with pytest.raises(ValueError, match="target keypose frames"):
        MotionPair(p.source, p.target, np.array([[0, 10**6]]), p.correspondence, "walk")
    with pytest.raises(ValueError, match="one per source frame"):
        MotionPair(p.source, p.target, p.keyposes, p.correspondence[:-1], "walk")


def test_unknown_kind_rejected(subjects):
    with pytest.raises(ValueError, match="unknown motion kind"):
        make_transfer_dataset(0, subjects=subjects, train_kinds=("fly",))
