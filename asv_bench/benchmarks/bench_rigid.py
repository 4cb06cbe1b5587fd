"""asv benchmarks: RigidDisplacementEncoder transform / inverse_transform per frame.

The default 5000-vertex synthetic subject walking for 100 frames
(``sklmotion.datasets`` ``make_subject`` + ``make_motion``). ``time_*`` report the whole
100-frame call; ``track_*_ms_per_frame`` report the median per-frame cost in milliseconds.
"""

import timeit

import numpy as np

from sklmotion.rigid import RigidDisplacementEncoder

N_VERTICES = 5000
N_FRAMES = 100


def make_walk(n_vertices: int = N_VERTICES, n_frames: int = N_FRAMES) -> np.ndarray:
    """Flattened frames of the synthetic subject walking (rows = frames)."""
    from sklmotion.datasets.body import make_subject
    from sklmotion.datasets.motions import make_motion

    subject = make_subject(n_vertices=n_vertices, random_state=0)
    return make_motion(subject, "walk", n_frames=n_frames, random_state=0).to_X()


def _ms_per_frame(func, n_frames: int, repeat: int = 5) -> float:
    return 1e3 * min(timeit.repeat(func, number=1, repeat=repeat)) / n_frames


class RigidEncoderSuite:
    params = [["first", "procrustes_mean"]]
    param_names = ["reference"]
    number = 1
    repeat = 5
    warmup_time = 0
    timeout = 600

    def setup_cache(self):
        return make_walk()

    def setup(self, X, reference):
        self.X = X
        self.lengths = [N_FRAMES // 2, N_FRAMES - N_FRAMES // 2]
        self.encoder = RigidDisplacementEncoder(reference=reference).fit(X)
        self.Z = self.encoder.transform(X, sequence_lengths=self.lengths)
        self.R0, self.T0 = self.encoder.initial_placements(X, sequence_lengths=self.lengths)

    def time_fit(self, X, reference):
        RigidDisplacementEncoder(reference=reference).fit(X)

    def time_transform(self, X, reference):
        self.encoder.transform(X, sequence_lengths=self.lengths)

    def time_inverse_transform(self, X, reference):
        self.encoder.inverse_transform(self.Z, sequence_lengths=self.lengths,
                                       initial_rotation=self.R0, initial_translation=self.T0)

    def track_transform_ms_per_frame(self, X, reference):
        return _ms_per_frame(lambda: self.encoder.transform(X, sequence_lengths=self.lengths),
                             len(X))

    track_transform_ms_per_frame.unit = "ms/frame"

    def track_inverse_transform_ms_per_frame(self, X, reference):
        return _ms_per_frame(
            lambda: self.encoder.inverse_transform(
                self.Z, sequence_lengths=self.lengths, initial_rotation=self.R0,
                initial_translation=self.T0),
            len(X))

    track_inverse_transform_ms_per_frame.unit = "ms/frame"


if __name__ == "__main__":  # quick numbers without asv: python asv_bench/benchmarks/bench_rigid.py
    X = make_walk()
    for reference in RigidEncoderSuite.params[0]:
        suite = RigidEncoderSuite()
        suite.setup(X, reference)
        t_fit = min(timeit.repeat(lambda r=reference: RigidDisplacementEncoder(r).fit(X),
                                  number=1, repeat=3))
        print(f"reference={reference}: fit {1e3 * t_fit:.1f} ms ({N_FRAMES} frames), "
              f"transform {suite.track_transform_ms_per_frame(X, reference):.3f} ms/frame, "
              f"inverse_transform {suite.track_inverse_transform_ms_per_frame(X, reference):.3f}"
              " ms/frame")
