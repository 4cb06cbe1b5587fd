"""asv benchmarks: MeshReconstructor.reconstruct per frame, stage by stage.

The default 5000-vertex synthetic target: training = its walk and jog (60 frames each,
aligned by RigidDisplacementEncoder); predictions = its jump (100 frames) encoded and
decoded by BodyPartPCA (20 components per part), so the parts come back in their own
reference placements as in the paper. Configurations: raw decode (overlap average),
+ correction, + stitching, + placement (everything on). ``track_*`` report the best of
3 runs in milliseconds per frame; ``time_*`` the whole 100-frame call.
"""

import timeit

import numpy as np

from sklmotion.reconstruct.reconstructor import MeshReconstructor

N_VERTICES = 5000
N_TEST = 100
STAGES = {
    "raw": dict(correction=False, stitching=False, placement=False),
    "correction": dict(correction=True, stitching=False, placement=False),
    "correction+stitching": dict(correction=True, stitching=True, placement=False),
    "all": dict(correction=True, stitching=True, placement=True),
}


def make_problem(n_vertices: int = N_VERTICES, n_test: int = N_TEST):
    """``(X_train, faces, segmentation, parts, rigid, fitted BodyPartPCA, part codes)``."""
    from sklmotion.datasets.body import make_subject
    from sklmotion.datasets.motions import make_motion
    from sklmotion.parts import BodyPartPCA
    from sklmotion.rigid import RigidDisplacementEncoder

    subject = make_subject(n_vertices=n_vertices, random_state=0)
    seg = subject.segmentation
    train = np.vstack([make_motion(subject, k, n_frames=60, random_state=i).to_X()
                       for i, k in enumerate(("walk", "jog"))])
    test = make_motion(subject, "jump", n_frames=n_test, random_state=5).to_X()
    enc = RigidDisplacementEncoder().fit(train, sequence_lengths=[60, 60])
    Z_train = enc.transform(train, sequence_lengths=[60, 60])
    Z_test = enc.transform(test)
    pca = BodyPartPCA(segmentation=seg, n_components=20, random_state=0).fit(Z_train)
    codes = pca.transform(Z_test)
    parts = pca.inverse_transform_parts(codes)
    return Z_train[:, 6:], subject.faces, seg, parts, Z_test[:, :6], pca, codes


def _ms_per_frame(func, n_frames: int, repeat: int = 3) -> float:
    return 1e3 * min(timeit.repeat(func, number=1, repeat=repeat)) / n_frames


class ReconstructSuite:
    params = [list(STAGES)]
    param_names = ["stages"]
    number = 1
    repeat = 3
    warmup_time = 0
    timeout = 900

    def setup_cache(self):
        return make_problem()

    def setup(self, problem, stages):
        X, F, seg, parts, rigid = problem[:5]
        self.parts, self.rigid = parts, rigid
        self.rec = MeshReconstructor(progress=False, **STAGES[stages]).fit(X, F, seg)
        self.rec.reconstruct({n: p[:1] for n, p in parts.items()})  # build lazy solvers

    def time_reconstruct(self, problem, stages):
        self.rec.reconstruct(self.parts, rigid=self.rigid)

    def track_ms_per_frame(self, problem, stages):
        return _ms_per_frame(lambda: self.rec.reconstruct(self.parts, rigid=self.rigid),
                             len(self.rigid))

    track_ms_per_frame.unit = "ms/frame"


class FitSuite:
    number = 1
    repeat = 3
    timeout = 900

    def setup_cache(self):
        return make_problem(n_test=2)

    def time_fit_all_stages(self, problem):
        X, F, seg = problem[:3]
        MeshReconstructor().fit(X, F, seg)


class DecodeSuite:
    """Raw decode from the regressed codes: BodyPartPCA inverse + overlap average."""

    number = 1
    repeat = 3
    timeout = 900

    def setup_cache(self):
        return make_problem()

    def setup(self, problem):
        X, F, seg, parts, rigid, self.pca, self.codes = problem
        self.rec = MeshReconstructor(progress=False, **STAGES["raw"]).fit(X, F, seg)

    def _decode(self):
        return self.rec.reconstruct(self.pca.inverse_transform_parts(self.codes))

    def track_decode_raw_ms_per_frame(self, problem):
        return _ms_per_frame(self._decode, len(self.codes))

    track_decode_raw_ms_per_frame.unit = "ms/frame"


if __name__ == "__main__":  # quick numbers: python asv_bench/benchmarks/bench_reconstruct.py
    problem = make_problem()
    for stages in STAGES:
        suite = ReconstructSuite()
        suite.setup(problem, stages)
        ms = suite.track_ms_per_frame(problem, stages)
        print(f"{stages:22s} {ms:8.2f} ms/frame  {1e3 / ms:8.1f} frames/s")
    decode = DecodeSuite()
    decode.setup(problem)
    ms = decode.track_decode_raw_ms_per_frame(problem)
    print(f"{'PCA decode + raw':22s} {ms:8.2f} ms/frame  {1e3 / ms:8.1f} frames/s")
