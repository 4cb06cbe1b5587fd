"""asv benchmarks: generating the synthetic data (``sklmotion.datasets``) and drawing it.

``make_subject`` for each default subject (source 2700 vertices, target 5000 vertices),
``make_motion`` for a few kinds on both subjects at their dataset frame rates (25 and
50 fps, default lengths of ~70 and ~160 frames), the whole default benchmark
``make_transfer_dataset`` (with and without generating the subjects), and rendering one
5000-vertex frame to PNG.
"""

import io

from sklmotion.datasets.body import (
    SOURCE_PROPORTIONS,
    TARGET_PROPORTIONS,
    make_subject,
    make_subject_pair,
)
from sklmotion.datasets.motions import make_motion
from sklmotion.datasets.transfer import SOURCE_STYLE, TARGET_STYLE, make_transfer_dataset

SUBJECTS = {
    "source": (2700, SOURCE_PROPORTIONS, SOURCE_STYLE, 25.0),
    "target": (5000, TARGET_PROPORTIONS, TARGET_STYLE, 50.0),
}


class MakeSubject:
    params = [list(SUBJECTS)]
    param_names = ["subject"]
    number = 1
    repeat = 3
    timeout = 300

    def time_make_subject(self, who):
        n, proportions, _, _ = SUBJECTS[who]
        make_subject(n, proportions, name=who, random_state=0)


class MakeMotion:
    params = (["walk", "long_jump", "run_to_walk"], list(SUBJECTS))
    param_names = ["kind", "subject"]
    number = 1
    repeat = 5
    timeout = 300

    def setup_cache(self):
        return make_subject_pair(random_state=0)

    def time_make_motion(self, pair, kind, who):
        subject = pair[0] if who == "source" else pair[1]
        _, _, style, fps = SUBJECTS[who]
        make_motion(subject, kind, fps=fps, style=style, random_state=0)


class TransferDataset:
    number = 1
    repeat = 3
    timeout = 600

    def setup_cache(self):
        return make_subject_pair(random_state=0)

    def time_make_transfer_dataset(self, pair):
        make_transfer_dataset(0)

    def time_make_transfer_dataset_given_subjects(self, pair):
        make_transfer_dataset(0, subjects=pair)

    def track_training_source_frames(self, pair):
        ds = make_transfer_dataset(0, subjects=pair, test_kinds=())
        return sum(p.source.n_frames for p in ds.train)

    track_training_source_frames.unit = "frames"


class RenderFrame:
    number = 1
    repeat = 5
    timeout = 300

    def setup_cache(self):
        return make_subject_pair(random_state=0)

    def setup(self, pair):
        from sklmotion.plotting import render_frames

        self.render = render_frames
        self.seq = make_motion(pair[1], "walk", n_frames=2, random_state=0)
        self.render(self.seq, frames=[0]).savefig(io.BytesIO(), format="png")  # fonts, caches

    def time_render_one_5000_vertex_frame_png(self, pair):
        fig = self.render(self.seq, frames=[1])
        fig.savefig(io.BytesIO(), format="png")
