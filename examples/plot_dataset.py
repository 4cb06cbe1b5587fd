"""
The synthetic subjects
======================

Two synthetic people doing the same motion, side by side.

Builds the default subject pair (source: 2700 vertices, shorter and stockier, 25 fps;
target: 5000 vertices, taller and slimmer, 50 fps), lets both perform one motion in their
own movement style, and draws them at the same moments of the motion (same phase): one
row per subject, one column per moment.

Run::

    python examples/plot_dataset.py walk.png
    python examples/plot_dataset.py jump.png --kind jump --overwrite
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sklmotion.datasets.body import make_subject_pair
from sklmotion.datasets.motions import MOTION_KINDS
from sklmotion.datasets.transfer import SOURCE_STYLE, TARGET_STYLE, make_motion_pair
from sklmotion.plotting import render_frames


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description="Two synthetic people doing the same motion, side by side.")
    parser.add_argument("out", help="PNG file to write")
    parser.add_argument("--kind", default="walk", choices=MOTION_KINDS)
    parser.add_argument("--moments", type=int, default=7, help="columns (default 7)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--azimuth", type=float, default=-60.0,
                        help="camera azimuth in degrees (0 = front, -90 = the right side)")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    source, target = make_subject_pair(random_state=args.seed)
    pair = make_motion_pair(source, target, args.kind, source_style=SOURCE_STYLE,
                            target_style=TARGET_STYLE, random_state=args.seed)
    t1 = time.perf_counter()
    # Not 0, 0.2, ...: a walk has 2.5 gait cycles, so those would all be the same pose.
    phases = np.linspace(0.04, 0.94, args.moments)
    render_frames([pair.source, pair.target], phases=phases, path=args.out,
                  azimuth=args.azimuth, overwrite=args.overwrite,
                  titles=[f"source ({source.n_vertices} v, {pair.source.fps:g} fps)",
                          f"target ({target.n_vertices} v, {pair.target.fps:g} fps)"])
    t2 = time.perf_counter()
    print(f"{args.kind}: source {pair.source.n_frames} frames, target {pair.target.n_frames} "
          f"frames; built in {t1 - t0:.1f} s, rendered in {t2 - t1:.1f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    main()
