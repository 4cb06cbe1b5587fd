"""asv benchmarks: BodyPartPCA fit / transform / inverse_transform per frame.

The default 5000-vertex synthetic subject (``make_subject``) walking for 100 frames, encoded
by ``RigidDisplacementEncoder`` (6 rigid numbers + aligned vertices), then 20 PCA
coefficients for each of its 5 parts. ``time_*`` report the whole 100-frame call;
``track_*_ms_per_frame`` the best-of-5 per-frame cost in milliseconds.
"""

import timeit

from sklmotion.parts import BodyPartPCA

N_VERTICES = 5000
N_FRAMES = 100


def make_encoded_walk(n_vertices: int = N_VERTICES, n_frames: int = N_FRAMES):
    """(encoded frames, segmentation) of the synthetic subject walking."""
    from sklmotion.datasets.body import make_subject
    from sklmotion.datasets.motions import make_motion
    from sklmotion.rigid import RigidDisplacementEncoder

    subject = make_subject(n_vertices=n_vertices, random_state=0)
    X = make_motion(subject, "walk", n_frames=n_frames, random_state=0).to_X()
    return RigidDisplacementEncoder().fit_transform(X), subject.segmentation


def _ms_per_frame(func, n_frames: int, repeat: int = 5) -> float:
    return 1e3 * min(timeit.repeat(func, number=1, repeat=repeat)) / n_frames


class BodyPartPCASuite:
    params = [["rigid", "rigid+placement", "none"]]
    param_names = ["alignment"]
    number = 1
    repeat = 5
    warmup_time = 0
    timeout = 600

    def setup_cache(self):
        return make_encoded_walk()

    def setup(self, data, alignment):
        self.X, self.seg = data
        self.params_ = {"part_alignment": "none" if alignment == "none" else "rigid",
                        "child_placement": alignment == "rigid+placement"}
        self.est = BodyPartPCA(self.seg, n_components=20, random_state=0,
                               **self.params_).fit(self.X)
        self.Z = self.est.transform(self.X)

    def time_fit(self, data, alignment):
        BodyPartPCA(self.seg, n_components=20, random_state=0, **self.params_).fit(self.X)

    def time_transform(self, data, alignment):
        self.est.transform(self.X)

    def time_inverse_transform(self, data, alignment):
        self.est.inverse_transform(self.Z)

    def time_inverse_transform_parts(self, data, alignment):
        self.est.inverse_transform_parts(self.Z)

    def track_transform_ms_per_frame(self, data, alignment):
        return _ms_per_frame(lambda: self.est.transform(self.X), len(self.X))

    track_transform_ms_per_frame.unit = "ms/frame"

    def track_inverse_transform_ms_per_frame(self, data, alignment):
        return _ms_per_frame(lambda: self.est.inverse_transform(self.Z), len(self.X))

    track_inverse_transform_ms_per_frame.unit = "ms/frame"

    def track_inverse_transform_parts_ms_per_frame(self, data, alignment):
        return _ms_per_frame(lambda: self.est.inverse_transform_parts(self.Z), len(self.X))

    track_inverse_transform_parts_ms_per_frame.unit = "ms/frame"


def _sklearn_pca_reference(X, seg) -> tuple[float, float]:
    """Per-frame ms of plain sklearn PCA transform / inverse_transform on the same parts."""
    from sklearn.decomposition import PCA

    V = X[:, 6:].reshape(len(X), -1, 3)
    flats = [V[:, idx].reshape(len(X), -1) for idx in seg.parts.values()]
    pcas = [PCA(20, random_state=0).fit(f) for f in flats]
    coefs = [p.transform(f) for p, f in zip(pcas, flats, strict=True)]
    t = _ms_per_frame(lambda: [p.transform(f) for p, f in zip(pcas, flats, strict=True)],
                      len(X))
    i = _ms_per_frame(lambda: [p.inverse_transform(c) for p, c in zip(pcas, coefs,
                                                                       strict=True)], len(X))
    return t, i


if __name__ == "__main__":  # quick numbers without asv: python asv_bench/benchmarks/bench_parts.py
    data = make_encoded_walk()
    for alignment in BodyPartPCASuite.params[0]:
        suite = BodyPartPCASuite()
        suite.setup(data, alignment)
        t_fit = min(timeit.repeat(lambda s=suite, a=alignment: s.time_fit(data, a), number=1,
                                  repeat=3))
        print(f"{alignment:>16}: fit {1e3 * t_fit:.0f} ms ({N_FRAMES} frames), "
              f"transform {suite.track_transform_ms_per_frame(data, alignment):.3f} ms/frame, "
              f"inverse_transform {suite.track_inverse_transform_ms_per_frame(data, alignment):.3f}"
              f" ms/frame, inverse_transform_parts "
              f"{suite.track_inverse_transform_parts_ms_per_frame(data, alignment):.3f} ms/frame")
    t, i = _sklearn_pca_reference(*data)
    print(f"sklearn PCA alone on the same 5 parts (no alignment, no merge): transform "
          f"{t:.3f} ms/frame, inverse_transform {i:.3f} ms/frame")
