"""asv benchmarks: the mirror map of a rest pose, a mirrored motion, and the search for
the most symmetric training frame.

``MotionTransfer(mirror="auto")`` finds one map per subject at fit and mirrors every
training motion with it. The subject is the default synthetic target (5000 vertices);
the motion its 50 fps walk. ``plane_search="kdtree"`` is the plane search as built (the
surface sampled once in a KD-tree); ``"igl"`` evaluates the same objective with
``igl.point_mesh_squared_distance``, which builds its tree on every call (the first
version: 6 s per realistic subject against under 1 s).
"""

import numpy as np


class MirrorMap:
    params = (["kdtree", "igl"],)
    param_names = ["plane_search"]
    timeout = 120

    def setup(self, plane_search):
        from sklmotion.datasets import make_transfer_dataset
        from sklmotion.mirror import mirror_map

        data = make_transfer_dataset(random_state=0, train_kinds=("walk",), test_kinds=())
        self.subject = data.target
        self.walk = data.train[0].target
        self.map = mirror_map(self.subject.vertices, self.subject.faces,
                              self.subject.segmentation)

    def time_mirror_map(self, plane_search):
        import sklmotion.mirror as mirror

        if plane_search == "kdtree":
            mirror.mirror_map(self.subject.vertices, self.subject.faces,
                              self.subject.segmentation)
            return
        import igl

        V, F = self.subject.vertices, self.subject.faces
        sample = V[np.random.default_rng(0).choice(len(V), 1500, replace=False)]
        for _ in range(300):  # about the evaluations one plane search makes
            igl.point_mesh_squared_distance(sample * [-1, 1, 1], V, F)

    def time_mirror_sequence(self, plane_search):
        from sklmotion.mirror import mirror_sequence

        mirror_sequence(self.walk, self.map)


class SymmetricFrame:
    """:func:`sklmotion.mirror.symmetric_frame` over a subject's training motions (the
    default synthetic target's walk, jog and jump: 456 frames of 5000 vertices), as
    ``fit`` runs it when no rest pose is given: 40 frames ranked, then the step halved
    around the best three (``max_candidates=40``, the default), against ranking every
    frame (``max_candidates=456``)."""

    params = ([40, 456],)
    param_names = ["max_candidates"]
    timeout = 300

    def setup(self, max_candidates):
        from sklmotion.datasets import make_transfer_dataset

        data = make_transfer_dataset(random_state=0, train_kinds=("walk", "jog", "jump"),
                                     test_kinds=())
        self.subject = data.target
        self.motions = [p.target for p in data.train]

    def time_symmetric_frame(self, max_candidates):
        from sklmotion.mirror import symmetric_frame

        symmetric_frame(self.motions, self.subject.segmentation, max_candidates)
