"""asv benchmarks: example-based part correction (``PartCorrector``) per frame.

The default 5000-vertex synthetic subject; training meshes are 350 frames of its five
training motions (70 each, as the paper's 350 dense pairs), in part coordinates (each
part rigidly aligned to its rest shape, as ``BodyPartPCA`` does). The predictions are 32
frames of a novel motion (``duck``), shrunk by 7% about their centroid plus 1 mm noise,
standing in for decoded PCA output. Parametrised by part (``torso`` ~2900 vertices,
``left_arm`` ~450, ``left_leg`` ~760, and ``all`` five parts one after the other), and by
the frames-per-call batch. ``track_ms_per_frame`` reports the best-of-5 per-frame cost
in milliseconds; ``time_fit`` the one-off cost (neighbour tables + Poisson factor).
Also the batched polar decomposition against ``np.linalg.svd`` on (10000, 3, 3).
"""

import timeit

import numpy as np

from sklmotion.reconstruct.correction import PartCorrector
from sklmotion.reconstruct.polar import polar_rotation

N_VERTICES = 5000
N_TRAIN_PER_KIND = 70
N_PRED = 32


def make_part_data(n_vertices: int = N_VERTICES):
    """Part name -> (training meshes, faces, predicted meshes), in part coordinates."""
    from sklmotion.datasets.body import make_subject
    from sklmotion.datasets.motions import NOVEL_KINDS, TRAINING_KINDS, make_motion
    from sklmotion.procrustes import apply_rigid, rigid_align

    subject = make_subject(n_vertices=n_vertices, random_state=0)
    train = np.concatenate([
        make_motion(subject, kind, n_frames=N_TRAIN_PER_KIND, random_state=i).vertices
        for i, kind in enumerate(TRAINING_KINDS)])
    novel = make_motion(subject, NOVEL_KINDS[0], n_frames=N_PRED, random_state=9).vertices
    rng = np.random.default_rng(0)
    data = {}
    for name in subject.segmentation.names:
        idx, faces = subject.segmentation.submesh(name)
        rest = subject.vertices[idx]
        aligned = []
        for frames in (train[:, idx], novel[:, idx]):
            R, t = rigid_align(frames, rest)
            aligned.append(apply_rigid(frames, R, t))
        tr, pr = aligned
        c = pr.mean(axis=1, keepdims=True)
        pred = c + 0.93 * (pr - c) + 0.001 * rng.normal(size=pr.shape)
        data[name] = (tr, faces, pred)
    return data


def _ms_per_frame(func, n_frames: int, repeat: int = 5) -> float:
    return 1e3 * min(timeit.repeat(func, number=1, repeat=repeat)) / n_frames


class PartCorrectionSuite:
    params = (["torso", "left_arm", "left_leg", "all"], [1, 8])
    param_names = ["part", "batch_size"]
    number = 1
    repeat = 5
    warmup_time = 0
    timeout = 600

    def setup_cache(self):
        return make_part_data()

    def setup(self, data, part, batch_size):
        names = list(data) if part == "all" else [part]
        self.inputs = [data[n] for n in names]
        self.correctors = [
            PartCorrector(batch_size=batch_size, warn_degenerate=False).fit(tr, faces)
            for tr, faces, _ in self.inputs]
        self._run()  # warm caches and the lazy factorisation

    def _run(self):
        for pc, (_, _, pred) in zip(self.correctors, self.inputs, strict=True):
            pc.correct(pred)

    def time_correct_32_frames(self, data, part, batch_size):
        self._run()

    def time_fit(self, data, part, batch_size):
        for tr, faces, _ in self.inputs:
            PartCorrector(batch_size=batch_size).fit(tr, faces)

    def track_ms_per_frame(self, data, part, batch_size):
        return _ms_per_frame(self._run, N_PRED)

    track_ms_per_frame.unit = "ms/frame"


class PolarSuite:
    params = [["polar_rotation", "numpy_svd"]]
    param_names = ["method"]

    def setup(self, method):
        from scipy.spatial.transform import Rotation

        rng = np.random.default_rng(0)
        R = Rotation.random(10000, random_state=0).as_matrix()
        self.F = R @ (np.eye(3) + 0.1 * rng.normal(size=(10000, 3, 3)))

    def time_polar_10000(self, method):
        if method == "polar_rotation":
            polar_rotation(self.F)
        else:
            np.linalg.svd(self.F)
