"""
Part correction variants on novel motions
=========================================

Why the part correction (paper 6.1) raised the vertex RMSE on novel motions, measured.

Fits the full transfer (``MotionTransfer(child_placement=False)``: the paper's limb
re-attachment on the overlap bands, which the order of correction and alignment is about)
once on the default synthetic dataset, then swaps in reconstructors with other correction
settings and prints, per novel motion, ``transfer(seq, raw=True)`` and ``transfer(seq)``
against the ground truth: shape RMSE (per-frame rigid alignment, metres) / mean relative
edge-length error.

Tables:

1. End to end: the old order (correct every part, then align the children on the
   *corrected* bands), the current default (children aligned on the predicted bands,
   then corrected), the neighbour count, the options ``keep_bands`` and
   ``prediction_weight``.
2. Per part and motion, against the true part: the prediction, the corrected part, the
   nearest training mesh (rigidly aligned) and an oracle correction whose only
   neighbour is the true mesh (isolates the Poisson rebuild: no drift if it beats the
   prediction).
3. The lever arm: per-vertex error along the left leg (duck) with the leg aligned to the
   truth on all its vertices vs on its hip band only (what stitching does).

Measured (random_state=0; duck, push, upstairs, downstairs, run_to_walk; RMSE m / edge):

=====================================  ======= ======= ======= ======= =======  =============
variant                                duck    push    upst.   downst. r->w     mean
=====================================  ======= ======= ======= ======= =======  =============
raw                                    .0212   .0331   .0262   .0297   .0120    .0244/.0098
old order (align on corrected bands)   .0241   .0338   .0252   .0243   .0112    .0237/.0081
default (align on predicted bands)     .0220   .0336   .0252   .0284   .0117    .0242/.0082
keep_bands                             .0213   .0332   .0255   .0279   .0117    .0239/.0085
prediction_weight=0.5                  .0214   .0333   .0257   .0290   .0118    .0242/.0079
keep_bands, prediction_weight=0.5      .0211   .0331   .0257   .0287   .0118    .0241/.0082
=====================================  ======= ======= ======= ======= =======  =============

The correction raises the shape RMSE on duck and push and lowers it on the other three.
The old order's mean is 0.0005 m below the default's, from downstairs (.0243 against
.0284) and run_to_walk; it is worse on duck and push, equal on upstairs. It has the lowest
mean, keep_bands the next. n_neighbors 1 and 8 change the default row by at most 0.0004 m
(neighbour weighting, the Poisson reference geometry and centroid vs rigid placement
changed it by at most 0.0003 m, measured before the 2026-12-15 change of the synthetic
motions). The
oracle correction beats the prediction on every part (no Poisson drift); the nearest
training mesh has a larger edge error than the prediction in 15 of 25 cells (the
neighbours' local shape is the limit on novel poses); hung from its hip band, the leg's
error grows from 2 mm near the band to 33 mm at the foot (5 mm when
aligned on all its vertices): the lever arm to the foot.

Run: ``python examples/correction_study.py`` (about 2 minutes on one core).
"""

import copy

import numpy as np

from sklmotion.datasets import make_transfer_dataset
from sklmotion.metrics import shape_rmse
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.reconstruct.correction import PartCorrector
from sklmotion.reconstruct.reconstructor import MeshReconstructor, _band_vertices
from sklmotion.segmentation import mesh_edges
from sklmotion.sequence import stack_sequences
from sklmotion.transfer import MotionTransfer


class _CorrectThenAlign(MeshReconstructor):
    """The order used before: correction first, children aligned on corrected bands."""

    def _reconstruct_chunk(self, parts, align=True):
        stitcher = self.stitcher_ if align == self.stitcher_.align_children else \
            self.stitcher_.without_alignment()
        parts = {n: self.correctors_[n].correct(p) for n, p in parts.items()}
        return stitcher.stitch(parts)


def edge_distortion(pred, truth, edges):
    lp = np.linalg.norm(pred[:, edges[:, 0]] - pred[:, edges[:, 1]], axis=-1)
    lt = np.linalg.norm(truth[:, edges[:, 0]] - truth[:, edges[:, 1]], axis=-1)
    return float(np.mean(np.abs(lp - lt) / lt))


def end_to_end(model, data, frames, variants):
    edges, _ = mesh_edges(model.target_faces_)
    seg = model.reconstructor_.segmentation_
    rows = {}
    for label, (cls, params) in variants.items():
        m = copy.copy(model)
        base = model.reconstructor_.get_params()
        m.reconstructor_ = cls(**{**base, **params}).fit(frames, model.target_faces_, seg)
        cells = []
        for pair in data.test:
            truth = pair.target.vertices[pair.correspondence]
            out = m.transfer(pair.source, raw=label == "raw").vertices
            cells.append((shape_rmse(truth, out), edge_distortion(out, truth, edges)))
        rows[label] = cells
        print(f"{label:<40}" + "".join(f"{r:.4f}/{d:.4f} " for r, d in cells)
              + f"| mean {np.mean([c[0] for c in cells]):.4f}/"
                f"{np.mean([c[1] for c in cells]):.4f}", flush=True)
    return rows


def part_table(model, data):
    rec, seg = model.reconstructor_, model.reconstructor_.segmentation_
    print("\nper part vs the true part: RMSE / edge error; nn1 = nearest training mesh; "
          "oracle = corrected with the truth as only neighbour (every 4th frame)")
    for pair in data.test:
        Y = model.predict_features(pair.source)
        parts = model.target_parts_.inverse_transform_parts(Y)
        truth = model.target_rigid_.transform(pair.target.to_X()[pair.correspondence])
        truth = truth[:, 6:].reshape(len(Y), -1, 3)
        for name in seg.names:
            idx, faces = seg.submesh(name)
            e, _ = mesh_edges(faces)
            c = rec.correctors_[name]
            P, T = parts[name], truth[:, idx]
            d, nb, R, t = c._kneighbors(P)
            nn1 = np.einsum("bij,bvj->bvi", R[:, 0], c.training_vertices_[nb[:, 0]]) \
                + t[:, 0, None]
            oracle = np.stack([PartCorrector(n_neighbors=1).fit(T[i:i + 1], faces)
                               .correct(P[i:i + 1])[0] for i in range(0, len(P), 4)])
            cells = [(P, T), (c.correct(P), T), (nn1, T), (oracle, T[::4]), (P[::4], T[::4])]
            txt = "  ".join(f"{lab} {shape_rmse(b, a):.4f}/{edge_distortion(a, b, e):.4f}"
                            for lab, (a, b) in zip(("pred", "corr", "nn1", "oracle",
                                                    "pred@oracle"), cells, strict=True))
            print(f"{pair.kind:<12}{name:<10} {txt}", flush=True)


def lever_arm(model, data, kind="duck", name="left_leg"):
    rec, seg = model.reconstructor_, model.reconstructor_.segmentation_
    pair = data.pair(kind)
    Y = model.predict_features(pair.source)
    P = model.target_parts_.inverse_transform_parts(Y)[name]
    idx, _ = seg.submesh(name)
    T = model.target_rigid_.transform(pair.target.to_X()[pair.correspondence])
    T = T[:, 6:].reshape(len(Y), -1, 3)[:, idx]
    c = rec.correctors_[name]
    C = c.correct(P)
    band = _band_vertices(seg, name)
    dist = np.linalg.norm(c.reference_vertices_ - c.reference_vertices_[band].mean(0), axis=1)
    edges = np.quantile(dist, np.linspace(0, 1, 7))

    def err(X, on):
        al = apply_rigid(X, *rigid_align(X[:, on], T[:, on]))
        return np.sqrt(np.mean(np.sum((al - T) ** 2, -1), axis=0))

    every = np.arange(len(idx))
    cols = [err(P, every), err(C, every), err(P, band), err(C, band)]
    print(f"\n{kind} {name}: per-vertex RMS error (m) by distance from the hip band")
    print(f"{'distance (m)':<14}{'whole: pred':>12}{'corr':>8}{'band: pred':>12}{'corr':>8}")
    for i in range(6):
        m = (dist >= edges[i]) & (dist <= edges[i + 1])
        print(f"{edges[i]:.2f}-{edges[i + 1]:.2f}     " + "".join(
            f"{v[m].mean():>10.4f}" for v in cols))


def main(random_state: int = 0) -> dict:
    data = make_transfer_dataset(random_state)
    model = MotionTransfer(child_placement=False, random_state=random_state).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    X, lengths = stack_sequences([p.target for p in data.train])
    frames = model.target_rigid_.transform(X, sequence_lengths=lengths)[:, 6:]
    variants = {
        "raw": (MeshReconstructor, {}),
        "old order (align on corrected bands)": (_CorrectThenAlign, {}),
        "default (align on predicted bands)": (MeshReconstructor, {}),
        "n_neighbors=1": (MeshReconstructor, {"n_neighbors": 1}),
        "n_neighbors=8": (MeshReconstructor, {"n_neighbors": 8}),
        "keep_bands": (MeshReconstructor, {"keep_bands": True}),
        "prediction_weight=0.5": (MeshReconstructor, {"prediction_weight": 0.5}),
        "keep_bands, prediction_weight=0.25": (MeshReconstructor, {"keep_bands": True,
                                                                   "prediction_weight": 0.25}),
        "keep_bands, prediction_weight=0.5": (MeshReconstructor, {"keep_bands": True,
                                                                  "prediction_weight": 0.5}),
    }
    print("shape RMSE (m) / mean relative edge-length error, per novel motion:",
          ", ".join(p.kind for p in data.test))
    rows = end_to_end(model, data, frames, variants)
    part_table(model, data)
    lever_arm(model, data)
    return rows


if __name__ == "__main__":
    main()
