"""
A training motion and its mirror image
======================================

What ``MotionTransfer(mirror="auto")`` adds to the training pairs: the same motion
performed the other way round, the left arm doing what the right one did. The mirror
maps are found on each subject's rest pose, as here, or without one on its most
symmetric training frame (:func:`sklmotion.mirror.symmetric_frame`).

Builds the default subject pair, finds each subject's symmetry plane and mirror map on
its rest pose (:func:`sklmotion.mirror.mirror_map`: every part mapped onto its partner,
the left arm onto the right one), mirrors one motion of the source subject
(:func:`sklmotion.mirror.mirror_sequence`) and draws the motion above its mirror image.
It prints how far each rest pose is from its own mirror image, the figure the model
checks before it mirrors (at most 1% of the body's size), and how far mirroring twice
lands from the motion itself.

Run::

    python examples/plot_mirror.py mirror.png
    python examples/plot_mirror.py mirror.png --kind jump --overwrite
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sklmotion.datasets.body import make_subject_pair
from sklmotion.datasets.motions import MOTION_KINDS
from sklmotion.datasets.transfer import SOURCE_STYLE, TARGET_STYLE, make_motion_pair
from sklmotion.mirror import mirror_frames, mirror_map, mirror_sequence
from sklmotion.plotting import render_frames


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="A training motion and its mirror image.")
    parser.add_argument("out", help="PNG file to write")
    parser.add_argument("--kind", default="bend_pick_up", choices=MOTION_KINDS)
    parser.add_argument("--moments", type=int, default=6, help="columns (default 6)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    source, target = make_subject_pair(random_state=args.seed)
    pair = make_motion_pair(source, target, args.kind, source_style=SOURCE_STYLE,
                            target_style=TARGET_STYLE, random_state=args.seed)
    for subject in (source, target):
        m = mirror_map(subject.vertices, subject.faces, subject.segmentation)
        size = np.ptp(subject.vertices, axis=0).max()
        print(f"{subject.name}: symmetry plane normal {np.round(m.normal, 3)}, rest pose "
              f"{1000 * m.residual:.1f} mm from its mirror image ({m.residual / size:.2%} "
              f"of its size); parts {m.partners}")
    m = mirror_map(source.vertices, source.faces, source.segmentation)
    mirrored = mirror_sequence(pair.source, m)
    twice = mirror_frames(mirrored.vertices, m)
    back = np.sqrt(np.mean(np.sum((twice - pair.source.vertices) ** 2, axis=-1)))
    print(f"mirrored twice: {1000 * back:.1f} mm from the motion (RMS; the map's "
          "interpolation)")
    t1 = time.perf_counter()
    # the same frames of both (a mirror image keeps the timing, not the metadata)
    frames = np.linspace(0, pair.source.n_frames - 1, args.moments).round().astype(int)
    render_frames([pair.source, mirrored], frames=[frames, frames], path=args.out,
                  azimuth=-30.0,
                  overwrite=args.overwrite,
                  titles=[f"source {args.kind}", f"{args.kind}, mirrored"])
    t2 = time.perf_counter()
    print(f"mirror maps and the mirrored motion in {t1 - t0:.1f} s, rendered in "
          f"{t2 - t1:.1f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    main()
