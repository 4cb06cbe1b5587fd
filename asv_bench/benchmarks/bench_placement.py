"""asv benchmarks: placing transferred frames in the world (GroundedPlacement), and whole
transfers with everything on.

The default synthetic transfer set (2700-vertex source at 25 fps, 5000-vertex target at
50 fps). ``GroundedPlacement`` is fitted on the exact frame correspondences of the five
training pairs and places the true target shapes of the novel motions (root poses, up
and heading, contacts, the sparse planting solve). ``MotionTransfer`` is the default
model fitted on the clicked keyposes; ``track_transfer_frames_per_s`` is the frame rate
of ``transfer`` over the novel motions (the issue's goal: 30 frames/s or more on one
core), ``track_placement_ms_per_frame`` the placement's own share.
"""

import time

import numpy as np


def _training_rows(pairs):
    offsets_s = np.cumsum([0] + [p.source.n_frames for p in pairs])[:-1]
    offsets_t = np.cumsum([0] + [p.target.n_frames for p in pairs])[:-1]
    rs = np.concatenate([o + np.arange(p.source.n_frames)
                         for o, p in zip(offsets_s, pairs, strict=True)])
    rt = np.concatenate([o + p.correspondence for o, p in zip(offsets_t, pairs, strict=True)])
    groups = np.concatenate([np.full(p.source.n_frames, k) for k, p in enumerate(pairs)])
    return rs, rt, groups


def fit_placement(data):
    from sklmotion.placement import GroundedPlacement

    pairs = data.train
    Vs = np.concatenate([p.source.vertices for p in pairs])
    Vt = np.concatenate([p.target.vertices for p in pairs])
    rs, rt, groups = _training_rows(pairs)
    seg_s, seg_t = data.source.segmentation, data.target.segmentation
    return GroundedPlacement().fit(
        Vs, Vt, source_faces=data.source.faces, target_faces=data.target.faces,
        source_reference=Vs[0] - Vs[0].mean(0), target_reference=Vt[0] - Vt[0].mean(0),
        source_rows=rs, target_rows=rt, groups=groups, fps=pairs[0].source.fps,
        source_root=seg_s.parts[seg_s.root], target_root=seg_t.parts[seg_t.root],
        source_attachments=[seg_s.bands[c] for c in seg_s.children(seg_s.root)],
        target_attachments=[seg_t.bands[c] for c in seg_t.children(seg_t.root)])


class PlacementSuite:
    number = 1
    repeat = 3
    warmup_time = 0
    timeout = 900

    def setup_cache(self):
        from sklmotion.datasets.transfer import make_transfer_dataset
        from sklmotion.transfer import MotionTransfer

        data = make_transfer_dataset(0)
        model = MotionTransfer(random_state=0).fit(
            [p.source for p in data.train], [p.target for p in data.train],
            [p.keyposes for p in data.train], source_segmentation=data.source.segmentation,
            target_segmentation=data.target.segmentation)
        return data, fit_placement(data), model

    def _place_all(self, placement, data):
        frames = 0
        for pair in data.test:
            shapes = pair.target.vertices[pair.correspondence]
            placement.place(pair.source.vertices, shapes, pair.source.fps)
            frames += len(shapes)
        return frames

    def time_place_novel_motions(self, cache):
        data, placement, _ = cache
        self._place_all(placement, data)

    def track_placement_ms_per_frame(self, cache):
        data, placement, _ = cache
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            frames = self._place_all(placement, data)
            best = min(best, (time.perf_counter() - t0) / frames)
        return 1e3 * best

    track_placement_ms_per_frame.unit = "ms/frame"

    def track_transfer_frames_per_s(self, cache):
        data, _, model = cache
        best = 0.0
        for _ in range(2):
            t0 = time.perf_counter()
            frames = sum(model.transfer(p.source).n_frames for p in data.test)
            best = max(best, frames / (time.perf_counter() - t0))
        return best

    track_transfer_frames_per_s.unit = "frames/s"
