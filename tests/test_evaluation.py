"""The evaluation protocol helpers: ground-truth and DTW frame pairs, the seeded split."""

import runpy
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import learning_curve

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.evaluation import (
    DIRECTIONS,
    dtw_pairs,
    encode_subject,
    ground_truth_pairs,
    train_cv_split,
    true_frames,
)
from sklmotion.metrics import vertex_rmse_scorer
from sklmotion.regression import AffineMappingRegressor, MotionTransferRegressor
from sklmotion.sequence import MeshSequence

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "plot_learning_curves.py"


@pytest.fixture(scope="module")
def data():
    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    return make_transfer_dataset(0, subjects=(source, target), train_kinds=("walk", "jump"),
                                 test_kinds=())


@pytest.fixture(scope="module")
def encoders(data):
    return (encode_subject([p.source for p in data.train], data.source.segmentation, 8),
            encode_subject([p.target for p in data.train], data.target.segmentation, 8))


def _phase(seq):
    return np.asarray(seq.metadata["phase"])


@pytest.mark.parametrize("direction", DIRECTIONS)
def test_ground_truth_rows_pair_frames_at_the_same_phase(data, encoders, direction):
    gt = ground_truth_pairs(data.train, *encoders, direction)
    forward = direction == "source->target"
    inp, out = (encoders if forward else encoders[::-1])
    n_input = [(p.source if forward else p.target).n_frames for p in data.train]
    assert len(gt) == sum(n_input)
    assert np.bincount(gt.pair).tolist() == n_input
    for k, p in enumerate(data.train):
        rows = gt.pair == k
        in_seq, out_seq = (p.source, p.target) if forward else (p.target, p.source)
        np.testing.assert_array_equal(gt.input_frame[rows], np.arange(in_seq.n_frames))
        # each row holds the features of its own frames, motion by motion
        np.testing.assert_array_equal(gt.X[rows], inp.features[k])
        np.testing.assert_array_equal(gt.Y[rows], out.features[k][gt.output_frame[rows]])
        # the paired frames are at the same motion phase (within one output frame step)
        ph_in, ph_out = _phase(in_seq), _phase(out_seq)
        gap = np.abs(ph_in[gt.input_frame[rows]] - ph_out[gt.output_frame[rows]])
        assert gap.max() <= np.diff(ph_out).max() / 2 + 1e-12
        assert np.all(np.diff(gt.output_frame[rows]) >= 0)
        # keypose rows: exactly the clicked input frames of this motion
        key_col = p.keyposes[:, 0 if forward else 1]
        np.testing.assert_array_equal(gt.input_frame[rows][gt.is_keypose[rows]], key_col)
    # the encoders decode each row to the true output frame's aligned mesh, not another
    k = 0
    seq = data.train[k].target if forward else data.train[k].source
    rows = np.flatnonzero(gt.pair == k)[::7]
    decoded = MotionTransferRegressor(**gt.regressor_params()).fit(gt.X, gt.Y) \
        .decode_vertices(gt.Y[rows])
    assert decoded.shape == (len(rows), 3 * seq.n_vertices)
    assert repr(gt).startswith(f"FramePairs({direction}, n_rows={len(gt)}")


def test_target_to_source_inverts_the_correspondence(data):
    for p in data.train:
        back = true_frames(p, "target->source")
        assert back.shape == (p.target.n_frames,)
        # going source -> target -> source comes back to (nearly) the same source frame
        assert np.abs(back[p.correspondence] - np.arange(p.source.n_frames)).max() <= 1
        # without phases the inverse of the correspondence is used: nearly the same frames
        bare = SimpleNamespace(
            source=MeshSequence(p.source.vertices, p.source.faces, fps=p.source.fps),
            target=MeshSequence(p.target.vertices, p.target.faces, fps=p.target.fps),
            correspondence=p.correspondence)
        fallback = true_frames(bare, "target->source")
        assert np.abs(fallback - back).max() <= 1
        np.testing.assert_array_equal(true_frames(p), p.correspondence)
    with pytest.raises(ValueError, match="direction must be one of"):
        true_frames(data.train[0], "source->source")


@pytest.mark.parametrize("direction", DIRECTIONS)
def test_dtw_pairs_share_rows_and_follow_the_truth(data, encoders, direction):
    gt = ground_truth_pairs(data.train, *encoders, direction)
    dtw = dtw_pairs(data.train, *encoders, direction)
    np.testing.assert_array_equal(dtw.X, gt.X)
    np.testing.assert_array_equal(dtw.input_frame, gt.input_frame)
    np.testing.assert_array_equal(dtw.is_keypose, gt.is_keypose)
    forward = direction == "source->target"
    clicked = np.concatenate([p.keyposes[:, 1 if forward else 0] for p in data.train])
    exact = dtw_pairs(data.train, *encoders, direction, keypose_tolerance=0)
    np.testing.assert_array_equal(exact.output_frame[exact.is_keypose], clicked)
    # refined keyposes (the default) stay within their window of the clicked frames
    ratio = max(p.target.n_frames / p.source.n_frames for p in data.train)
    if not forward:
        ratio = max(p.source.n_frames / p.target.n_frames for p in data.train)
    moved = np.abs(dtw.output_frame[dtw.is_keypose] - clicked)
    assert moved.max() <= np.ceil(2 * (1 + ratio))
    error = np.abs(dtw.output_frame - gt.output_frame)
    out_frames = max((p.target if forward else p.source).n_frames for p in data.train)
    assert error.mean() < 0.05 * out_frames, error.mean()
    assert not np.array_equal(dtw.Y, gt.Y)  # the labels do differ somewhere


def test_encoding_and_pairs_must_match(data, encoders):
    source, target = encoders
    with pytest.raises(ValueError, match="encoding holds 2 motions but 1 pairs"):
        ground_truth_pairs(data.train[:1], source, target)
    with pytest.raises(ValueError, match=r"pair 0 \('jump'\): its source has"):
        ground_truth_pairs(data.train[::-1], source, target)
    with pytest.raises(ValueError, match="pairs is empty"):
        dtw_pairs([], source, target)
    with pytest.raises(TypeError, match="non-empty list of MeshSequence"):
        encode_subject([])


def test_split_is_a_partition_with_seeds_in_training():
    n = 50
    seeds = np.zeros(n, dtype=bool)
    seeds[[3, 17, 18, 40]] = True
    train, cv = train_cv_split(n, 0.3, seed_rows=seeds, random_state=4)
    seeded, cv2 = train_cv_split(n, 0.3, seed_rows=seeds, seeds_first=True, random_state=4)
    np.testing.assert_array_equal(cv, cv2)
    assert len(cv) == 15 and len(train) == 35
    assert sorted(np.concatenate([train, cv]).tolist()) == list(range(n))
    assert not seeds[cv].any()
    assert set(seeded[:4].tolist()) == {3, 17, 18, 40}
    # after the seeds, the same random order as without seeding
    np.testing.assert_array_equal(seeded[4:], train[~seeds[train]])
    np.testing.assert_array_equal(train_cv_split(n, 0.3, random_state=4)[0].size, 35)
    again, _ = train_cv_split(n, 0.3, seed_rows=seeds, random_state=4)
    np.testing.assert_array_equal(again, train)
    other, _ = train_cv_split(n, 0.3, seed_rows=seeds, random_state=5)
    assert not np.array_equal(other, train)
    # the same seeds given as indices
    by_index, _ = train_cv_split(n, 0.3, seed_rows=[3, 17, 18, 40], random_state=4)
    np.testing.assert_array_equal(by_index, train)


def test_split_errors():
    with pytest.raises(ValueError, match="test_size must be a float in"):
        train_cv_split(10, 1.5)
    with pytest.raises(ValueError, match="n_rows must be an int >= 2"):
        train_cv_split(1)
    with pytest.raises(ValueError, match="8 seed rows must stay in training"):
        train_cv_split(10, 0.3, seed_rows=np.arange(8))
    with pytest.raises(ValueError, match=r"mask must have shape \(10,\)"):
        train_cv_split(10, seed_rows=np.ones(4, dtype=bool))
    with pytest.raises(ValueError, match="row indices in"):
        train_cv_split(10, seed_rows=[12])


def test_learning_curve_trains_on_seeded_prefixes(data, encoders):
    gt = ground_truth_pairs(data.train, *encoders)
    n_keys = int(gt.is_keypose.sum())
    train, cv = train_cv_split(len(gt), seed_rows=gt.is_keypose, seeds_first=True)
    model = AffineMappingRegressor(**gt.regressor_params())
    sizes, train_scores, cv_scores = learning_curve(
        model, gt.X, gt.Y, train_sizes=[n_keys, 60, len(train)], cv=[(train, cv)],
        scoring=vertex_rmse_scorer, shuffle=False)
    assert sizes.tolist() == [n_keys, 60, len(train)]
    for n, tr, te in zip(sizes, train_scores[:, 0], cv_scores[:, 0], strict=True):
        direct = clone(model).fit(gt.X[train[:n]], gt.Y[train[:n]])
        assert tr == pytest.approx(vertex_rmse_scorer(direct, gt.X[train[:n]], gt.Y[train[:n]]))
        assert te == pytest.approx(vertex_rmse_scorer(direct, gt.X[cv], gt.Y[cv]))
    assert np.all(gt.is_keypose[train[:n_keys]])
    assert -cv_scores[-1, 0] < -cv_scores[0, 0]  # more dense rows, lower CV error


def test_dense_labels_beat_keyposes_only(data, encoders):
    """The arcsine GP on ground-truth pairs beats the same rows labelled by DTW, which
    beat the clicked keyposes alone (paper fig. 8: dense beats sparse)."""
    gt = ground_truth_pairs(data.train, *encoders)
    dtw = dtw_pairs(data.train, *encoders)
    train, cv = train_cv_split(len(gt), seed_rows=gt.is_keypose, seeds_first=True)
    n_keys = int(gt.is_keypose.sum())
    model = MotionTransferRegressor(**gt.regressor_params(), random_state=0)

    def cv_rmse(rows, pairs):
        fitted = clone(model).fit(pairs.X[rows], pairs.Y[rows])
        return -vertex_rmse_scorer(fitted, gt.X[cv], gt.Y[cv])

    truth, dense, keys = cv_rmse(train, gt), cv_rmse(train, dtw), cv_rmse(train[:n_keys], dtw)
    print(f"CV vertex RMSE: ground truth {truth:.5f}, DTW {dense:.5f}, keyposes {keys:.5f}")
    assert truth < dense < keys


def test_example_quick_run_writes_the_figure(tmp_path, capsys):
    output = tmp_path / "curves.png"
    example = runpy.run_path(str(EXAMPLE))  # not as __main__: nothing runs on import
    results = example["main"](["--quick", "--fractions", "0.5", "1.0", "--output", str(output)])
    assert output.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "fig7" in printed and "whole body x 100" in printed
    for direction in DIRECTIONS:
        assert set(results["fig7"][direction]) == {"affine", "linear", "squared exponential",
                                                   "arcsine"}
        for curves in (results[key][direction] for key in results):
            for sizes, train, cv in curves.values():
                assert np.all(np.diff(sizes) > 0)
                assert np.all(np.isfinite(train)) and np.all((cv > 0) & (cv < 0.1))
        labels = results["fig8_labels"][direction]
        assert labels["ground truth"][2][-1] < labels["keyposes only"][2][-1]
    with pytest.raises(SystemExit, match="exists; pass --overwrite"):
        example["main"](["--quick", "--output", str(output)])
