"""MeshReconstructor: identity with every stage, stages switching off, placement, pickling."""

import dataclasses
import pickle
import re

import joblib
import numpy as np
import pytest
from _tube import bend_ends
from scipy.spatial.transform import Rotation
from sklearn.base import clone

from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.reconstruct.reconstructor import MeshReconstructor
from sklmotion.reconstruct.stitching import tube_mesh
from sklmotion.segmentation import mesh_edges, segment_from_curves
from sklmotion.sequence import MeshSequence

PARENTS = {"torso": None, "low": "torso", "high": "torso"}


def bent(V, angle_low, angle_high):
    return bend_ends(V, angle_low, angle_high, axis=(1, 0, 0.3))


@pytest.fixture(scope="module")
def subject():
    V, F, rings = tube_mesh(n_around=12, heights=np.linspace(-1, 1, 17))
    seg = segment_from_curves(len(V), F, PARENTS,
                              {"low": (rings[6], rings[2]), "high": (rings[10], rings[14])})
    angles = np.linspace(-0.6, 0.6, 8)
    X = np.stack([bent(V, a, -0.7 * a + 0.1) * (1 + 0.02 * np.sin(3 * a)) for a in angles])
    return X, F, seg


@pytest.fixture(scope="module")
def fitted(subject):
    X, F, seg = subject
    return MeshReconstructor().fit(X, F, seg)


def parts_of(X, seg):
    return {n: X[:, seg.parts[n]] for n in seg.names}


def placements(n, rng):
    R = Rotation.from_rotvec(rng.normal(scale=0.4, size=(n, 3))).as_matrix()
    T = np.cumsum(rng.normal(scale=0.1, size=(n, 3)), axis=0)
    return R, T


def displacements(R, T):
    """Rigid displacements computed directly from their definition (first frame zero)."""
    D = np.zeros((len(R), 6))
    dR = np.einsum("fba,fbc->fac", R[:-1], R[1:])
    D[1:, 3:] = Rotation.from_matrix(dR).as_rotvec()
    D[1:, :3] = np.einsum("fba,fb->fa", R[:-1], T[1:] - T[:-1])
    return D


def diag(X):
    return np.linalg.norm(X.max(axis=(0, 1)) - X.min(axis=(0, 1)))


def test_identity_with_every_stage(subject, fitted):
    X, _, seg = subject
    rng = np.random.default_rng(0)
    R, T = placements(len(X), rng)
    # Parts given each in a different rigid placement: stitching must put them back.
    parts = parts_of(X, seg)
    Rc = Rotation.from_rotvec([0.3, 0.1, -0.2]).as_matrix()
    parts["low"] = parts["low"] @ Rc.T + 0.5
    out = fitted.reconstruct(parts, rigid=displacements(R, T), initial_rotation=R[0],
                             initial_translation=T[0])
    expected = np.einsum("fvb,fab->fva", X, R) + T[:, None]
    assert np.abs(out - expected).max() < 1e-6 * diag(X)


def test_stages_switch_off(subject, fitted):
    X, F, seg = subject
    rng = np.random.default_rng(1)
    # Shrunk by 3%, with noise drawn independently per part (overlaps disagree).
    parts = {n: p + 0.003 * rng.normal(size=p.shape)
             for n, p in parts_of(X[:3] * 0.97, seg).items()}
    raw = clone(fitted).set_params(correction=False, stitching=False).fit(X, F, seg)
    out_raw = raw.reconstruct(parts)
    # Raw output = the overlap vertices averaged (children aligned on their bands).
    placed = raw.stitcher_.place(parts)
    manual = np.zeros_like(out_raw)
    count = np.zeros(out_raw.shape[1])
    for n in seg.names:
        manual[:, seg.parts[n]] += placed[n]
        count[seg.parts[n]] += 1
    assert np.allclose(out_raw, manual / count[:, None])
    stitched = clone(fitted).set_params(correction=False).fit(X, F, seg).reconstruct(parts)
    full = fitted.reconstruct(parts)
    assert not np.allclose(stitched, out_raw) and not np.allclose(full, stitched)

    # Correction undoes the 3% shrinkage: edge lengths closer to the true ones.
    def edge_error(Y):
        e, _ = mesh_edges(F)
        lt = np.linalg.norm(X[:3, e[:, 0]] - X[:3, e[:, 1]], axis=2)
        ly = np.linalg.norm(Y[:, e[:, 0]] - Y[:, e[:, 1]], axis=2)
        return np.abs(ly - lt).mean()

    assert edge_error(full) < 0.5 * edge_error(out_raw)
    # placement=False ignores the rigid displacements.
    R, T = placements(3, rng)
    off = clone(fitted).set_params(placement=False).fit(X, F, seg)
    assert np.allclose(off.reconstruct(parts, rigid=displacements(R, T)), full)


def test_bands_and_child_placement_follow_the_prediction(subject, fitted):
    """Children are placed on the predicted bands; keep_bands leaves the bands untouched."""
    X, F, seg = subject
    rng = np.random.default_rng(3)
    parts = {n: p + 0.003 * rng.normal(size=p.shape)
             for n, p in parts_of(X[:3] * 0.97, seg).items()}
    Rc = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
    parts["high"] = parts["high"] @ Rc.T + 0.2  # a child away from its place
    raw = clone(fitted).set_params(correction=False, stitching=False).fit(X, F, seg)
    out_raw = raw.reconstruct(parts)
    bands = np.unique(np.concatenate(list(seg.bands.values())))
    kept = clone(fitted).set_params(stitching=False, keep_bands=True).fit(X, F, seg)
    out = kept.reconstruct(parts)
    np.testing.assert_allclose(out[:, bands], out_raw[:, bands], atol=1e-12)
    assert not np.allclose(out, out_raw)
    # the default corrects the bands too, but places each corrected child with the
    # rigid map found on the *predicted* bands
    full = clone(fitted).set_params(stitching=False).fit(X, F, seg).reconstruct(parts)
    placed = raw.stitcher_.place(parts)
    for child in ("low", "high"):
        corrected = fitted.correctors_[child].correct(parts[child])
        R, t = rigid_align(parts[child], placed[child])
        expected = apply_rigid(corrected, R, t)
        only_child = np.setdiff1d(seg.parts[child], bands)
        pos = np.searchsorted(seg.parts[child], only_child)
        np.testing.assert_allclose(full[:, only_child], expected[:, pos], atol=1e-9)
    # identity still holds with both options
    both = clone(fitted).set_params(keep_bands=True, prediction_weight=0.5).fit(X, F, seg)
    np.testing.assert_allclose(both.reconstruct(parts_of(X, seg)), X, atol=1e-6 * diag(X))
    with pytest.raises(ValueError, match="prediction_weight"):
        clone(fitted).set_params(prediction_weight=1.5).fit(X, F, seg)


def test_placement_round_trip_with_sequences(subject):
    X, F, seg = subject
    rng = np.random.default_rng(2)
    rec = MeshReconstructor(correction=False, stitching=False).fit(X, F, seg)
    R, T = placements(len(X), rng)
    lengths = [5, 3]
    # Second sequence restarts: its first displacement is not used, its placement given.
    D = np.vstack([displacements(R[:5], T[:5]), displacements(R[5:], T[5:])])
    out = rec.reconstruct(parts_of(X, seg), rigid=D, sequence_lengths=lengths,
                          initial_rotation=np.stack([R[0], R[5]]),
                          initial_translation=np.stack([T[0], T[5]]))
    expected = np.einsum("fvb,fab->fva", X, R) + T[:, None]
    assert np.allclose(out, expected, atol=1e-10)


def test_pickle_joblib_clone_and_parallel(subject, fitted, tmp_path):
    X, F, seg = subject
    parts = parts_of(X * 0.98, seg)
    ref = fitted.reconstruct(parts)
    again = pickle.loads(pickle.dumps(fitted))
    assert again.stitcher_.__dict__["_solver"] is None
    assert np.allclose(again.reconstruct(parts), ref, atol=1e-12)
    joblib.dump(fitted, tmp_path / "rec.joblib")
    assert np.allclose(joblib.load(tmp_path / "rec.joblib").reconstruct(parts), ref, atol=1e-12)
    par = clone(fitted).set_params(n_jobs=2, chunk_size=3, progress=False).fit(X, F, seg)
    assert np.allclose(par.reconstruct(parts), ref, atol=1e-10)
    assert clone(fitted).get_params() == fitted.get_params()



def test_model_file_holds_each_part_training_frame_once(subject, tmp_path):
    # The correctors keep every training mesh of every part in float32 (any of them can be
    # a neighbour), and nothing else per training frame: the arrays their neighbour
    # search derives from them, as large again, are rebuilt on load, not stored.
    from sklmotion.persistence import save_model

    X, F, seg = subject
    one_copy = 3 * 4 * sum(len(seg.parts[n]) for n in seg.names)  # bytes per frame
    more = np.concatenate([X, X[::-1] * 1.01])  # as many frames again, all distinct

    def sizes(frames):
        rec = MeshReconstructor().fit(frames, F, seg)
        path = save_model(rec, tmp_path / f"rec{len(frames)}.skops")
        return np.array([len(pickle.dumps(rec)), path.stat().st_size])

    ratio = (sizes(more) - sizes(X)) / len(X) / one_copy  # pickle, skops file
    assert np.all((0.95 < ratio) & (ratio < 1.05)), ratio  # the file's fixed part varies


def test_as_sequence_and_flat_input(subject):
    X, F, seg = subject
    rec = MeshReconstructor(correction=False).fit(X.reshape(len(X), -1), F, seg)
    seq = rec.reconstruct(parts_of(X[:2], seg), as_sequence=True, fps=50)
    assert isinstance(seq, MeshSequence) and seq.fps == 50
    assert np.array_equal(seq.faces, F) and np.allclose(seq.vertices, X[:2])


def test_non_cylinder_band_refused_at_fit(subject):
    X, F, seg = subject
    band_faces = dict(seg.band_faces)
    band_faces["low"] = band_faces["low"][2:]
    broken = dataclasses.replace(seg, band_faces=band_faces)
    with pytest.raises(ValueError, match="band of part 'low' is not a cylinder"):
        MeshReconstructor(correction=False).fit(X, F, broken)


def test_bad_inputs_raise_clear_errors(subject, fitted):
    X, F, seg = subject
    with pytest.raises(ValueError, match="columns"):
        MeshReconstructor().fit(X[:, :-1], F, seg)
    with pytest.raises(ValueError, match="faces differ"):
        MeshReconstructor().fit(X, F[::-1], seg)
    with pytest.raises(TypeError, match="Segmentation"):
        MeshReconstructor().fit(X, F, {"torso": None})
    with pytest.raises(ValueError, match="n_neighbors"):
        MeshReconstructor(n_neighbors=20).fit(X, F, seg)
    with pytest.raises(ValueError, match="stitching must be a bool"):
        MeshReconstructor(stitching="yes").fit(X, F, seg)
    with pytest.raises(ValueError, match=r"rigid must have shape .*\(2, 6\)"):
        fitted.reconstruct(parts_of(X[:2], seg), rigid=np.zeros((3, 6)))
    with pytest.raises(ValueError, match="missing part"):
        fitted.reconstruct({"torso": X[:2, seg.parts["torso"]]})


def test_degenerate_prediction_stays_finite(subject, fitted):
    X, _, seg = subject
    parts = parts_of(X[:1].copy(), seg)
    parts["high"][0, :30] = parts["high"][0, 0]  # collapse 30 vertices onto one point
    with pytest.warns(UserWarning, match="degenerate"):
        out = fitted.reconstruct(parts)
    assert np.all(np.isfinite(out))


def test_degenerate_triangles_warned_once_for_the_whole_motion(subject):
    """A realistic 91-frame transfer printed 14 warnings (5 parts x 3 chunks of 32
    frames, with each chunk's count), then 5 (one per part); now one for the motion,
    with each part's count."""
    import warnings

    X, F, seg = subject
    parts = parts_of(np.repeat(X[:1], 6, axis=0), seg)
    parts["high"][:, :30] = parts["high"][:, :1]  # collapsed in every frame

    def messages(chunk_size, parts):
        model = MeshReconstructor(chunk_size=chunk_size).fit(X, F, seg)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model.reconstruct(parts)
        return [str(w.message) for w in caught if "degenerate" in str(w.message)]

    one_chunk, chunked = messages(6, parts), messages(2, parts)
    assert len(one_chunk) == 1 and one_chunk[0].startswith("part 'high': ")
    assert "over 6 frame(s)" in one_chunk[0]
    assert chunked == one_chunk
    low = [n for n in parts if n != "high"][0]
    parts[low][:, :30] = parts[low][:, :1]
    both = messages(2, parts)
    assert len(both) == 1
    counts = {name: int(re.search(rf"part '{name}' (\d+) \(", both[0]).group(1))
              for name in ("high", low)}
    assert f"{sum(counts.values())} predicted triangle(s) over 6 frame(s)" in both[0]
    assert counts["high"] == int(re.search(r": (\d+) predicted", one_chunk[0]).group(1))


# --------------------------------------------------------------------------- end to end
def _e2e_metrics(mesh, truth, edges):
    aligned = apply_rigid(mesh, *rigid_align(mesh, truth))
    rmse = np.sqrt(np.mean(np.sum((aligned - truth) ** 2, axis=-1)))
    lm = np.linalg.norm(mesh[:, edges[:, 0]] - mesh[:, edges[:, 1]], axis=-1)
    lt = np.linalg.norm(truth[:, edges[:, 0]] - truth[:, edges[:, 1]], axis=-1)
    return rmse, np.mean(np.abs(lm - lt) / lt)


def test_end_to_end_synthetic_transfer():
    """Source walk/jog/jump -> target, GP regression on part codes, new takes predicted.

    The full reconstruction (correction + stitching) must not be worse than the raw
    output in vertex RMSE (after rigid alignment to the truth: parts come back in the
    root's reference placement) and must have a clearly lower edge-length distortion.
    """
    import warnings

    from sklmotion.datasets.body import SOURCE_PROPORTIONS, TARGET_PROPORTIONS, make_subject
    from sklmotion.datasets.transfer import make_transfer_dataset
    from sklmotion.parts import BodyPartPCA
    from sklmotion.regression import MotionTransferRegressor
    from sklmotion.rigid import RigidDisplacementEncoder

    src = make_subject(1200, SOURCE_PROPORTIONS, name="source", random_state=1)
    tgt = make_subject(2000, TARGET_PROPORTIONS, name="target", random_state=2)
    kinds = ("walk", "jog", "jump")
    train = make_transfer_dataset(0, train_kinds=kinds, test_kinds=(), subjects=(src, tgt))
    test = make_transfer_dataset(7, train_kinds=(), test_kinds=("walk", "jog"),
                                 subjects=(src, tgt)).test

    def encode(seqs):
        X = np.vstack([s.to_X() for s in seqs])
        lengths = [s.n_frames for s in seqs]
        enc = RigidDisplacementEncoder().fit(X, sequence_lengths=lengths)
        return enc, enc.transform(X, sequence_lengths=lengths), lengths

    es, Zs, ls = encode([p.source for p in train.train])
    et, Zt, lt = encode([p.target for p in train.train])
    ps = BodyPartPCA(src.segmentation, n_components=20, random_state=0).fit(Zs)
    pt = BodyPartPCA(tgt.segmentation, n_components=20, random_state=0).fit(Zt)
    rows_s = np.concatenate([np.arange(n) + o for n, o in zip(ls, np.cumsum([0] + ls[:-1]),
                                                                strict=True)])
    rows_t = np.concatenate([p.correspondence + o for p, o in
                             zip(train.train, np.cumsum([0] + lt[:-1]), strict=True)])
    # the paper's noise (0.1): the thresholds below are for its smoother predictions
    reg = MotionTransferRegressor(source_blocks=ps, target_blocks=pt, alpha=0.1,
                                  random_state=0)
    reg.fit(ps.transform(Zs)[rows_s], pt.transform(Zt)[rows_t])
    edges, _ = mesh_edges(tgt.faces)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # thin bands at 2000 vertices
        recs = {name: MeshReconstructor(**cfg).fit(Zt[:, 6:], tgt.faces, tgt.segmentation)
                for name, cfg in (("raw", dict(correction=False, stitching=False)),
                                  ("stitched", dict(correction=False)), ("full", {}),
                                  ("kept", dict(keep_bands=True)),
                                  ("blend", dict(keep_bands=True, prediction_weight=0.5)))}
    sq = {name: [] for name in recs}
    dist = {name: [] for name in recs}
    for pair in test:
        pred = reg.predict(ps.transform(es.transform(pair.source.to_X())))
        truth = et.transform(pair.target.to_X())[pair.correspondence, 6:]
        truth = truth.reshape(len(pred), -1, 3)
        parts = pt.inverse_transform_parts(pred)
        for name, rec in recs.items():
            rmse, d = _e2e_metrics(rec.reconstruct(parts), truth, edges)
            sq[name].append(rmse ** 2 * len(pred))
            dist[name].append(d * len(pred))
    n = sum(len(p.correspondence) for p in test)
    rmse = {k: np.sqrt(sum(v) / n) for k, v in sq.items()}
    distortion = {k: sum(v) / n for k, v in dist.items()}
    print("end-to-end RMSE", rmse, "edge-length distortion", distortion)
    assert rmse["full"] <= rmse["raw"]
    assert rmse["stitched"] <= rmse["raw"] * (1 + 1e-3)
    assert distortion["full"] < 0.75 * distortion["raw"]
    assert distortion["stitched"] < distortion["raw"]
    # the options for novel poses: bands kept as predicted, prediction in the blend
    assert rmse["kept"] <= rmse["raw"] and rmse["blend"] <= rmse["raw"]
    assert distortion["kept"] < 0.75 * distortion["raw"]
    assert distortion["blend"] < distortion["raw"]


def test_progress_bar_on_request_only(subject, capsys):
    pytest.importorskip("tqdm")
    X, F, seg = subject
    rec = MeshReconstructor(correction=False, chunk_size=2, progress=True).fit(X, F, seg)
    out = rec.reconstruct(parts_of(X, seg))
    assert "reconstruct" in capsys.readouterr().err
    rec.set_params(progress=False)
    assert np.array_equal(rec.reconstruct(parts_of(X, seg)), out)
    assert capsys.readouterr().err == ""
