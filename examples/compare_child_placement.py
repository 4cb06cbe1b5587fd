"""
Placing the limbs relative to the torso
=======================================

Compare the ways of placing the limbs relative to the torso, end to end.

The paper aligns every body part independently and re-attaches each limb
to the torso on its overlap band at stitching time (``child_placement=False``); a small
error in the predicted band then tilts the whole limb. The alternatives offered by
``BodyPartPCA`` / ``MotionTransfer``:

- ``child_placement="joint"`` (the default): each limb's placement relative to the torso
  is its own regressed block, a rotation about the limb's joint centre and the joint's
  offset, learnt as a correction of the source limb's rotation and mixed with the band's
  placement by weights chosen on held-out training motions (``limb_band_weight="auto"``),
  the joint then moved to where the limb's predicted band lies on the torso's
  (``limb_offset="band"``); ``limb_band_weight=0`` keeps the regressed rotation alone,
  ``limb_offset="regressed"`` the regressed joint offset;
- ``child_placement=True``: each limb's rigid placement relative to the torso is its own
  regressed 6-number block (translation and rotation vector);
- ``part_alignment="none"``: parts are kept in the body frame (no per-part alignment).

The script fits the full transfer (DTW densification, GPs, correction and stitching) with
each option on the default dataset and prints, per novel motion, the shape error of the
transferred target mesh against the ground truth (RMSE per vertex after a rigid alignment
per frame, metres), for the raw output and the full reconstruction.

Run: ``python examples/compare_child_placement.py``
"""

import time

import numpy as np

from sklmotion.datasets import make_transfer_dataset
from sklmotion.metrics import shape_rmse
from sklmotion.transfer import MotionTransfer

OPTIONS = {
    "joint (default)": {},
    "joint, no band mix": {"limb_band_weight": 0.0},
    "joint, regressed offset": {"limb_offset": "regressed"},
    "paper (band)": {"child_placement": False},
    "placement block": {"child_placement": True},
    "body frame": {"part_alignment": "none"},
}


def main(random_state: int = 0) -> dict:
    data = make_transfer_dataset(random_state)
    results = {}
    for label, options in OPTIONS.items():
        t0 = time.perf_counter()
        model = MotionTransfer(random_state=random_state, **options).fit(
            [p.source for p in data.train], [p.target for p in data.train],
            [p.keyposes for p in data.train],
            source_segmentation=data.source.segmentation,
            target_segmentation=data.target.segmentation)
        fit_time = time.perf_counter() - t0
        rows = {}
        for pair in data.test:
            truth = pair.target.vertices[pair.correspondence]
            raw = model.transfer(pair.source, raw=True).vertices
            full = model.transfer(pair.source).vertices
            rows[pair.kind] = (shape_rmse(truth, raw), shape_rmse(truth, full))
        results[label] = rows
        print(f"{label}: fitted in {fit_time:.1f} s", flush=True)
    kinds = [p.kind for p in data.test]
    print("\nshape RMSE (m), raw / full reconstruction")
    print(f"{'motion':<13}" + "".join(f"{label:>24}" for label in OPTIONS))
    for kind in kinds:
        cells = "".join(f"{r[kind][0]:>12.4f} /{r[kind][1]:>8.4f}  " for r in results.values())
        print(f"{kind:<13}{cells}")
    means = "".join(
        f"{np.mean([v[0] for v in r.values()]):>12.4f} /"
        f"{np.mean([v[1] for v in r.values()]):>8.4f}  " for r in results.values())
    print(f"{'mean':<13}{means}")
    return results


if __name__ == "__main__":
    main()
