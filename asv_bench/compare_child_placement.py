"""Quick comparison of the ways to place the child parts (body parts and PCA stage).

Run: ``python asv_bench/compare_child_placement.py`` (about a minute on one core).

One synthetic subject; BodyPartPCA (20 coefficients per part) fitted on the training motion
kinds, evaluated on training frames and on the novel kinds. Four ways to get a whole mesh
back from the coefficients:

- ``paper``: parts aligned independently (``part_alignment="rigid"``); each child is then
  placed by rigidly aligning it to the root on their shared overlap band (the rigid step of
  the paper's stitching, before the Poisson merge), overlaps averaged.
- ``placement``: ``child_placement=True``: each child's 6 placement numbers relative to the
  root are their own block and place it directly.
- ``joint``: ``child_placement="joint"``: each child's 9 joint features (rotation in 6-D
  form and joint offset about the fitted pivot, :mod:`sklmotion.limbs`) place it directly.
- ``body frame``: ``part_alignment="none"``: parts kept in the body frame, merged.

Each reconstruction is rigidly aligned to the true (encoder-aligned) frame before the
per-vertex RMSE is measured. To mimic a regressor's errors, the same is repeated with
Gaussian noise added to every non-rigid output column, of ``noise`` times either that
column's standard deviation over the training frames ("column" model) or its block's
common scale, the root of the block's mean variance ("block" model, like a GP fitted per
block on one common scale, as the regressor does).
"""

from __future__ import annotations

import numpy as np

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.motions import NOVEL_KINDS, TRAINING_KINDS, make_motion
from sklmotion.parts import BodyPartPCA
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.rigid import RigidDisplacementEncoder

N_VERTICES = 2700
N_FRAMES = 40
NOISE_LEVELS = (0.0, 0.05, 0.15)


def encoded_frames(subject, kinds, seed):
    X = np.vstack([make_motion(subject, k, n_frames=N_FRAMES, random_state=seed + i).to_X()
                   for i, k in enumerate(kinds)])
    return X


def paper_assembly(est: BodyPartPCA, Z: np.ndarray) -> np.ndarray:
    """Children aligned to the root on their band, then overlaps averaged."""
    seg = est.segmentation_
    parts = est.inverse_transform_parts(Z)
    placed = {seg.root: parts[seg.root]}
    for name in seg.names[1:]:
        parent = seg.parents[name]
        band = seg.bands[name]
        in_child = np.searchsorted(seg.parts[name], band)
        in_parent = np.searchsorted(seg.parts[parent], band)
        R, t = rigid_align(parts[name][:, in_child], placed[parent][:, in_parent])
        placed[name] = apply_rigid(parts[name], R, t)
    return merge(seg, placed, len(Z), est.n_vertices_)


def merge(seg, parts, n_frames, n_vertices):
    out = np.zeros((n_frames, n_vertices, 3))
    counts = np.zeros(n_vertices)
    for name, verts in parts.items():
        out[:, seg.parts[name]] += verts
        counts[seg.parts[name]] += 1
    return out / counts[:, None]


def rmse_after_alignment(mesh: np.ndarray, truth: np.ndarray) -> float:
    aligned = apply_rigid(mesh, *rigid_align(mesh, truth))
    return float(np.sqrt(np.mean(np.sum((aligned - truth) ** 2, axis=-1))))


def main(model: str) -> None:
    subject = make_subject(N_VERTICES, random_state=0)
    seg = subject.segmentation
    encoder = RigidDisplacementEncoder()
    train = encoder.fit_transform(encoded_frames(subject, TRAINING_KINDS, 0))
    tests = {"training kinds": train,
             "novel kinds": encoder.transform(encoded_frames(subject, NOVEL_KINDS, 100))}
    options = {
        "paper": BodyPartPCA(seg, n_components=20, random_state=0),
        "placement": BodyPartPCA(seg, n_components=20, child_placement=True,
                                 random_state=0),
        "joint": BodyPartPCA(seg, n_components=20, child_placement="joint",
                             random_state=0),
        "body frame": BodyPartPCA(seg, n_components=20, part_alignment="none",
                                  random_state=0),
    }
    rng = np.random.default_rng(0)
    print(f"subject {N_VERTICES} vertices, {len(train)} training frames "
          f"({', '.join(TRAINING_KINDS)}), 20 coefficients per part; RMSE in mesh units; "
          f"noise model {model!r}")
    header = "".join(f"{f'{name} n={s:.2f}':>24}" for name in tests for s in NOISE_LEVELS)
    print(f"{'option':>12}{header}")
    for label, est in options.items():
        est.fit(train)
        scale = noise_scales(est, est.transform(train), model)
        row = []
        for data in tests.values():
            truth = data[:, 6:].reshape(len(data), -1, 3)
            Z = est.transform(data)
            for level in NOISE_LEVELS:
                Zn = Z + level * scale * rng.standard_normal(Z.shape)
                if label == "paper":
                    mesh = paper_assembly(est, Zn)
                else:
                    mesh = est.inverse_transform(Zn)[:, 6:].reshape(truth.shape)
                row.append(rmse_after_alignment(mesh, truth))
        print(f"{label:>12}" + "".join(f"{e:>24.4f}" for e in row))


def noise_scales(est: BodyPartPCA, Z_train: np.ndarray, model: str) -> np.ndarray:
    std = Z_train.std(axis=0)
    if model == "block":
        for sl in est.blocks_.values():
            std[sl] = np.sqrt(np.mean(std[sl] ** 2))
    std[est.blocks_["rigid"]] = 0.0
    return std


if __name__ == "__main__":
    for noise_model in ("column", "block"):
        main(noise_model)
