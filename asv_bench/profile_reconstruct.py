"""Where the time of MeshReconstructor.reconstruct goes, per frame (5000-vertex target).

Training: the synthetic 5000-vertex subject's walk and jog, aligned by
RigidDisplacementEncoder. Predictions: its jump decoded by BodyPartPCA (20 components per
part; the default: parts in their own reference placement, children placed at stitching
time). Prints ms per frame and frames per second of each configuration, then manual
timers of the stitching stages and the top of a cProfile of the full pipeline.

Run: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python asv_bench/profile_reconstruct.py``
"""

from __future__ import annotations

import cProfile
import os
import pstats
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "benchmarks"))
from bench_reconstruct import N_VERTICES, make_problem  # noqa: E402


def _ms_per_frame(func, n_frames: int, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best / n_frames


def main() -> None:
    from sklmotion.reconstruct.reconstructor import MeshReconstructor
    from sklmotion.reconstruct.stitching import band_sides_batch, cheapest_closed_curves

    X, F, seg, parts, rigid, pca, codes = make_problem()
    n = len(rigid)
    configs = {
        "raw decode": dict(correction=False, stitching=False, placement=False),
        "+ correction": dict(correction=True, stitching=False, placement=False),
        "+ stitching": dict(correction=True, stitching=True, placement=False),
        "+ placement (all on)": dict(correction=True, stitching=True, placement=True),
        "stitching only": dict(correction=False, stitching=True, placement=False),
    }
    print(f"{N_VERTICES} vertices, {n} predicted frames, {len(X)} training frames")
    fitted = {}
    for name, cfg in configs.items():
        t = time.perf_counter()
        rec = MeshReconstructor(progress=False, **cfg).fit(X, F, seg)
        fit_s = time.perf_counter() - t
        fitted[name] = rec
        ms = _ms_per_frame(lambda rec=rec: rec.reconstruct(parts, rigid=rigid), n)
        print(f"  {name:22s} fit {fit_s:6.2f} s   {ms:7.2f} ms/frame   {1e3 / ms:7.1f} frames/s")
    raw = fitted["raw decode"]
    ms = _ms_per_frame(lambda: raw.reconstruct(pca.inverse_transform_parts(codes)), n)
    print(f"  {'PCA decode + raw':22s}                {ms:7.2f} ms/frame   {1e3 / ms:7.1f} "
          "frames/s")
    rec = fitted["+ placement (all on)"]
    try:
        ms2 = _ms_per_frame(lambda: rec.set_params(n_jobs=2, chunk_size=50).reconstruct(
            parts, rigid=rigid), n)
        print(f"  all on, n_jobs=2 (threads) {ms2:7.2f} ms/frame   {1e3 / ms2:7.1f} frames/s")
    except Exception as exc:  # report and go on to the profile
        print(f"  all on, n_jobs=2 failed: {type(exc).__name__}: {exc}")
    rec.set_params(n_jobs=None, chunk_size=64)

    # Manual timers inside the stitching.
    st = rec.stitcher_
    placed = st.place(parts)
    timers = {}

    def timed(key, func, *a):
        t = time.perf_counter()
        out = func(*a)
        timers[key] = timers.get(key, 0.0) + time.perf_counter() - t
        return out

    timed("align children", st.place, parts)
    stacked = np.concatenate([placed[k] for k in seg.names], axis=1)
    for c, bg in st.bands_.items():
        p_slot, c_slot = st.band_slots_[c]
        costs = np.linalg.norm(stacked[:, p_slot] - stacked[:, c_slot], axis=2) + 1e-6
        loops, _ = timed("seam Dijkstra", cheapest_closed_curves, bg, costs)
        timed("band sides", band_sides_batch, bg, loops)
    t = time.perf_counter()
    st.stitch(parts)
    total = time.perf_counter() - t
    print(f"\nstitching {1e3 * total / n:.2f} ms/frame, of which:")
    for k, v in timers.items():
        print(f"  {k:16s} {1e3 * v / n:6.2f} ms/frame")
    print(f"  (rest: right-hand sides, back substitution, seam system) "
          f"{1e3 * (total - sum(timers.values())) / n:6.2f} ms/frame")

    prof = cProfile.Profile()
    prof.enable()
    rec.reconstruct(parts, rigid=rigid)
    prof.disable()
    print("\ncProfile, all stages on (cumulative):")
    pstats.Stats(prof).sort_stats("tottime").print_stats(14)


if __name__ == "__main__":
    main()
