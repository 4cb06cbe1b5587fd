"""Part stitching: seam curves, Poisson merge, identity, perturbed parts, pickling."""

import dataclasses
import pickle

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from _tube import bend_ends
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve
from scipy.spatial.transform import Rotation

from sklmotion.reconstruct.stitching import (
    PartStitcher,
    check_cylinder_band,
    cut_open_band,
    triangle_stiffness,
    tube_mesh,
)
from sklmotion.segmentation import mesh_edges, segment_from_curves

PARENTS = {"torso": None, "low": "torso", "high": "torso"}


def bent_tube(bend_low=0.0, bend_high=0.0, n_around=12):
    """Tube whose two ends are bent smoothly (a non-rigid, limb-like deformation)."""
    V, F, rings = tube_mesh(n_around=n_around, heights=np.linspace(-1, 1, 17))
    out = bend_ends(V, bend_low, bend_high)
    return out, F, rings


@pytest.fixture(scope="module")
def tube():
    V, F, rings = bent_tube(0.3, -0.4)
    seg = segment_from_curves(len(V), F, PARENTS,
                              {"low": (rings[6], rings[2]), "high": (rings[10], rings[14])})
    return V, F, seg, rings


@pytest.fixture(scope="module")
def stitcher(tube):
    V, _, seg, _ = tube
    return PartStitcher().fit(V, seg)


def true_parts(V, seg):
    return {n: V[seg.parts[n]][None] for n in seg.names}


def perturbed_parts(V, seg, rng, noise=0.01):
    """Every part noisy in its overlap; each child rigidly misplaced."""
    parts = {}
    for i, name in enumerate(seg.names):
        P = V[seg.parts[name]].copy()
        in_band = np.isin(seg.parts[name], np.concatenate(list(seg.bands.values())))
        P[in_band] += noise * rng.normal(size=(in_band.sum(), 3))
        if seg.parents[name] is not None:
            R = Rotation.from_rotvec([0.3, -0.2, 0.1 * i]).as_matrix()
            P = P @ R.T + np.array([0.2, -0.1, 0.3])
        parts[name] = P[None]
    return parts


def mean_edge(V, F):
    e, _ = mesh_edges(F)
    return np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1).mean()


def seam_jump(out, placed, seg, curve, child):
    """Largest departure, on edges leaving the seam, from the owning part's edge vector.

    For an edge (u on the seam, w off it, inside the band), the owner is the part on
    whose side ``w`` lies; the jump is |(x_w - x_u) - (p_w - p_u)| for that part's p.
    """
    band = seg.bands[child]
    e, _ = mesh_edges(seg.faces)
    on_curve = np.zeros(seg.n_vertices, bool)
    on_curve[curve] = True
    in_band = np.zeros(seg.n_vertices, bool)
    in_band[band] = True
    keep = in_band[e[:, 0]] & in_band[e[:, 1]] & ~on_curve[e[:, 0]] & ~on_curve[e[:, 1]]
    k = e[keep]
    adj = sp.coo_matrix((np.ones(len(k)), (k[:, 0], k[:, 1])), shape=(seg.n_vertices,) * 2)
    _, label = connected_components(adj, directed=False)
    parent_label = label[seg.loops[child][0][0]]
    jumps = []
    for a, b in e:
        if on_curve[a] == on_curve[b] or not (in_band[a] and in_band[b]):
            continue
        u, w = (a, b) if on_curve[a] else (b, a)
        owner = seg.parents[child] if label[w] == parent_label else child
        pos = placed[owner][0]
        idx = np.searchsorted(seg.parts[owner], [u, w])
        want = pos[idx[1]] - pos[idx[0]]
        jumps.append(np.linalg.norm((out[w] - out[u]) - want))
    return max(jumps)


def test_identity_true_parts(tube, stitcher):
    V, F, seg, _ = tube
    out = stitcher.stitch(true_parts(V, seg))
    diag = np.linalg.norm(V.max(0) - V.min(0))
    assert np.abs(out[0] - V).max() < 1e-6 * diag
    raw = stitcher.raw_merge(true_parts(V, seg))
    assert np.abs(raw[0] - V).max() < 1e-6 * diag


def test_identity_survives_rigid_misplacement_of_children(tube, stitcher):
    V, _, seg, _ = tube
    parts = true_parts(V, seg)
    R = Rotation.from_rotvec([0.5, 0.2, -0.3]).as_matrix()
    parts["high"] = parts["high"] @ R.T + 1.0
    out = stitcher.stitch(parts)
    assert np.abs(out[0] - V).max() < 1e-9


def _assert_closed_separating_loop(seg, child, curve):
    band = seg.bands[child]
    loops = seg.loops[child]
    assert len(np.unique(curve)) == len(curve) >= 3
    assert np.all(np.isin(curve, band))
    assert not np.any(np.isin(curve, np.concatenate(loops)))
    e, _ = mesh_edges(seg.faces)
    key = set(map(tuple, e))
    nxt = np.roll(curve, -1)
    assert all(tuple(sorted((int(a), int(b)))) in key for a, b in zip(curve, nxt, strict=True))
    # Removing the loop disconnects the band's two boundary loops.
    rest = np.setdiff1d(band, curve)
    sub = e[np.isin(e[:, 0], rest) & np.isin(e[:, 1], rest)]
    adj = sp.coo_matrix((np.ones(len(sub)), (sub[:, 0], sub[:, 1])),
                        shape=(seg.n_vertices,) * 2)
    _, label = connected_components(adj, directed=False)
    assert label[loops[0][0]] != label[loops[1][0]]
    assert len(np.unique(label[loops[0]])) == 1 and len(np.unique(label[loops[1]])) == 1


def test_perturbed_parts_merge_into_one_clean_mesh(tube, stitcher):
    V, F, seg, _ = tube
    rng = np.random.default_rng(0)
    parts = perturbed_parts(V, seg, rng)
    out, curves = stitcher.stitch(parts, return_curves=True)
    assert out.shape == (1, len(V), 3) and np.all(np.isfinite(out))
    mesh = trimesh.Trimesh(out[0], seg.faces, process=False)
    assert mesh.is_watertight and mesh.body_count == 1
    assert np.array_equal(mesh.faces, F)
    placed = stitcher.place(parts)
    h = mean_edge(V, F)
    for child in ("low", "high"):
        _assert_closed_separating_loop(seg, child, curves[0][child])
        # Stated bound: a quarter of the mean edge length (noise is 1/10 of an edge).
        assert seam_jump(out[0], placed, seg, curves[0][child], child) < 0.25 * h
        # The merged mesh is close to every placed part away from the seams.
        core = np.setdiff1d(seg.parts[child], seg.bands[child])
        pos = placed[child][0][np.searchsorted(seg.parts[child], core)]
        assert np.abs(out[0][core] - pos).max() < 0.1 * h
    # Without aligning the children the same metric fails: it can detect a seam.
    bad = dict(parts)
    naive = PartStitcher(align_children=False).fit(V, seg)
    out_bad, curves_bad = naive.stitch(bad, return_curves=True)
    assert seam_jump(out_bad[0], bad, seg, curves_bad[0]["high"], "high") > 0.25 * h


def test_seam_follows_least_difference(tube, stitcher):
    V, _, seg, rings = tube
    parts = true_parts(V, seg)
    band = seg.bands["high"]
    # Disagree everywhere in the band except on one ring: the seam must pick that ring.
    target_ring = rings[12]
    child = parts["high"][0].copy()
    off = np.setdiff1d(band, target_ring)
    child[np.searchsorted(seg.parts["high"], off)] += 0.02 * np.array([1.0, 0.5, 0.0])
    parts["high"] = child[None]
    st = PartStitcher(align_children=False).fit(V, seg)
    _, curves = st.stitch(parts, return_curves=True)
    assert set(curves[0]["high"].tolist()) == set(target_ring.tolist())


def test_matches_direct_dirichlet_solve(tube, stitcher):
    """The Schur-form solve equals a plain sparse solve with the seams as Dirichlet rows."""
    V, F, seg, _ = tube
    parts = perturbed_parts(V, seg, np.random.default_rng(1))
    out, curves = stitcher.stitch(parts, return_curves=True)
    placed = stitcher.place(parts)
    K, _ = triangle_stiffness(V, F)
    owner_pos = np.zeros((len(F), 3, 3))
    band_face = {c: seg.band_faces[c] for c in seg.bands}
    all_band = np.concatenate(list(band_face.values()))
    fixed, values = [], []
    for name in seg.names:
        fi = np.setdiff1d(seg.part_faces[name], all_band)
        owner_pos[fi] = placed[name][0][np.searchsorted(seg.parts[name], F[fi])]
    for c, fi in band_face.items():
        curve = curves[0][c]
        par = seg.parents[c]
        pp = placed[par][0][np.searchsorted(seg.parts[par], curve)]
        cc = placed[c][0][np.searchsorted(seg.parts[c], curve)]
        fixed.append(curve)
        values.append(0.5 * (pp + cc))
        # Faces on the child's side: connected to the child loop without crossing the seam.
        e, _ = mesh_edges(F)
        band = seg.bands[c]
        rest = np.setdiff1d(band, curve)
        sub = e[np.isin(e[:, 0], rest) & np.isin(e[:, 1], rest)]
        adj = sp.coo_matrix((np.ones(len(sub)), (sub[:, 0], sub[:, 1])), shape=(len(V),) * 2)
        _, lab = connected_components(adj, directed=False)
        child_lab = lab[seg.loops[c][1][0]]
        for f in fi:
            off = [v for v in F[f] if v not in set(curve.tolist())]
            who = c if off and lab[off[0]] == child_lab else par
            owner_pos[f] = placed[who][0][np.searchsorted(seg.parts[who], F[f])]
    b = np.zeros((len(V), 3))
    np.add.at(b, F, np.einsum("fij,fjk->fik", K, owner_pos))
    L = sp.coo_matrix((K.ravel(), (np.repeat(F, 3, 1).ravel(), np.tile(F, (1, 3)).ravel())),
                      shape=(len(V),) * 2).tocsr()
    fixed = np.concatenate(fixed)
    free = np.setdiff1d(np.arange(len(V)), fixed)
    x = np.zeros((len(V), 3))
    x[fixed] = np.concatenate(values)
    x[free] = spsolve(L[free][:, free].tocsc(), b[free] - L[free][:, fixed] @ x[fixed])
    assert np.abs(out[0] - x).max() < 1e-8


def test_batched_frames_equal_single_frames(tube, stitcher):
    V, _, seg, _ = tube
    rng = np.random.default_rng(2)
    frames = [perturbed_parts(V, seg, rng) for _ in range(3)]
    batch = {n: np.concatenate([f[n] for f in frames]) for n in seg.names}
    out = stitcher.stitch(batch)
    for i, f in enumerate(frames):
        assert np.allclose(out[i], stitcher.stitch(f)[0], atol=1e-10)


def test_pickle_drops_factorisation_and_gives_same_result(tube, stitcher):
    V, _, seg, _ = tube
    parts = perturbed_parts(V, seg, np.random.default_rng(3))
    st2 = pickle.loads(pickle.dumps(stitcher))
    assert st2.__dict__["_solver"] is None
    assert np.array_equal(st2.stitch(parts), stitcher.stitch(parts))


def test_without_alignment_shares_the_factorisation_and_skips_alignment(tube, stitcher):
    V, _, seg, _ = tube
    parts = perturbed_parts(V, seg, np.random.default_rng(4))
    plain = stitcher.without_alignment()
    assert plain.align_children is False and stitcher.align_children is True
    assert plain.factorize().__dict__["_solver"] is stitcher.__dict__["_solver"]
    reference = PartStitcher(align_children=False).fit(V, seg)
    np.testing.assert_allclose(plain.stitch(parts), reference.stitch(parts), atol=1e-10)
    np.testing.assert_allclose(stitcher.stitch(parts),
                               plain.stitch(stitcher.place(parts)), atol=1e-10)


def test_root_only_segmentation(tube):
    from sklmotion.segmentation import Segmentation

    V, F, _, _ = tube
    seg = Segmentation.whole_body(len(V), F)
    st = PartStitcher().fit(V, seg)
    out = st.stitch({"body": V[None] + 0.5})
    assert np.abs(out[0] - (V + 0.5)).max() < 1e-9


def test_non_cylinder_band_refused(tube):
    V, F, seg, _ = tube
    # Drop one band triangle: the band gets a hole (not a cylinder any more).
    band_faces = dict(seg.band_faces)
    band_faces["high"] = band_faces["high"][1:]
    broken = dataclasses.replace(seg, band_faces=band_faces)
    with pytest.raises(ValueError, match="band of part 'high' is not a cylinder"):
        check_cylinder_band(broken, "high")
    with pytest.raises(ValueError, match="'high'"):
        PartStitcher().fit(V, broken)


def test_band_one_strip_wide_falls_back_to_loops():
    V, F, rings = tube_mesh()
    V = V.copy()
    V[:, 2] += 0.05 * np.sin(3 * np.arctan2(V[:, 1], V[:, 0]))  # rings no longer planar
    seg = segment_from_curves(len(V), F, PARENTS,
                              {"low": (rings[5], rings[4]), "high": (rings[9], rings[12])})
    with pytest.raises(ValueError, match="part 'low'.*strictly inside"):
        cut_open_band(seg, "low", V, strictly_inside=True)
    with pytest.warns(RuntimeWarning, match="part 'low' is one triangle strip wide"):
        st = PartStitcher().fit(V, seg)
    assert np.abs(st.stitch(true_parts(V, seg))[0] - V).max() < 1e-9
    parts = perturbed_parts(V, seg, np.random.default_rng(4))
    out, curves = st.stitch(parts, return_curves=True)
    mesh = trimesh.Trimesh(out[0], F, process=False)
    assert mesh.is_watertight and mesh.body_count == 1 and np.all(np.isfinite(out))
    assert np.all(np.isin(curves[0]["low"], seg.bands["low"]))


def test_bad_parts_raise_named_errors(tube, stitcher):
    V, _, seg, _ = tube
    parts = true_parts(V, seg)
    with pytest.raises(ValueError, match="missing part"):
        stitcher.stitch({"torso": parts["torso"]})
    wrong = dict(parts, low=parts["low"][:, :-1])
    with pytest.raises(ValueError, match=r"parts\['low'\]"):
        stitcher.stitch(wrong)
    nan = dict(parts, high=parts["high"] * np.nan)
    with pytest.raises(ValueError, match="NaN"):
        stitcher.stitch(nan)
    with pytest.raises(RuntimeError, match="not fitted"):
        PartStitcher().stitch(parts)


def test_disconnected_mesh_refused():
    from sklmotion.segmentation import Segmentation

    V, F, _ = tube_mesh()
    V2 = np.vstack([V, V + 5.0])
    F2 = np.vstack([F, F + len(V)])
    with pytest.raises(ValueError, match="connected.*2 pieces"):
        PartStitcher().fit(V2, Segmentation.whole_body(len(V2), F2))
