"""Realistic transfer benchmark: sklmotion against a whole-body ridge peer and the PCA floor.

Run::

    python asv_bench/realistic_transfer.py DATA_DIR [--direction AB|BA|both]
        [--motions dance_arms,wash] [--params '{"child_placement": true}']
        [--keyposes clicked|dense|K] [--json OUT.jsonl]

``DATA_DIR`` is one pair of subjects of a realistic development set built outside the
repository (the project never ships it): ``dataset.json`` describing the pair,
``sequences/{A,B}_<motion>.npz`` (``vertices`` (frames, V, 3) in metres, ``faces``,
``fps``), ``correspondence/<motion>.npz`` (``a_frame_of_b``, ``b_frame_of_a``: exact
fractional frames), ``subjects/{A,B}_parts.npz`` (``part_names``, ``core``: a painted part
label per vertex). ``dataset.json`` lists the training pairs, each with the keyposes a
person clicked (``A_frame``, ``B_frame``), and the unseen test motions.

Protocol, what a user would do: each subject's training motions as
:class:`~sklmotion.MeshSequence`, a segmentation from the painted labels
(:func:`~sklmotion.segmentation.segment_from_labels`, ``--band-width`` rings, by default
its own), the clicked
keyposes, ``MotionTransfer(random_state=0, **params).fit(...)``, then ``transfer`` of every
unseen motion. Scores per unseen motion, in millimetres:

- ``shape``: vertex RMSE after rigidly aligning each transferred frame onto its true frame;
- ``placed``: vertex RMSE as placed in the world (start offset and travel included), and
  ``pl/sh`` its ratio to ``shape``;
- ``skate``: mean horizontal speed of the target's feet over the source's contact frames
  (:func:`~sklmotion.metrics.foot_skating`, m/s); ``floor``: the lowest transferred
  vertex's height against the lowest true vertex's, in the compared contact frames
  (:func:`~sklmotion.metrics.floor_error`);
- ``exp/act``: how honest the model's uncertainty is: its expected deviation of the
  vertices relative to the torso (:func:`~sklmotion.evaluation.vertex_deviation`) over
  their actual error once the output's torso is aligned onto the truth's (1: right).

Direction AB: for target frame ``j`` the source frame is ``round(a_frame_of_b[j])``, and
the transferred frame of that source frame is compared with ``B[j]``. Direction BA: the
transferred frame ``j`` is compared with ``A`` linearly interpolated at ``a_frame_of_b[j]``.

Peers measured the same way: every frame rigidly aligned to the subject's first training
frame, PCA (20 components) per subject, a ridge from source to target coefficients on the
*ground-truth* frame pairs of the training motions (an advantage sklmotion, trained on
clicked keyposes, does not get); and the whole-body PCA floor (true target coefficients
decoded). The goal column is ``min(0.7 * ridge, 1.3 * floor)``; ``ok`` says whether
sklmotion's shape RMSE meets it.
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

PARENTS = {"torso": None, "left_arm": "torso", "right_arm": "torso",
           "left_leg": "torso", "right_leg": "torso"}
N_PEER_COMPONENTS = 20


def _package_band_width() -> float:
    from sklmotion.segmentation import segment_from_labels

    return inspect.signature(segment_from_labels).parameters["band_width"].default


DEFAULT_BAND_WIDTH = _package_band_width()


def kabsch(P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """``P`` moved rigidly (rotation + translation) onto ``G`` in the least-squares sense."""
    pc, gc = P.mean(0), G.mean(0)
    U, _, Vt = np.linalg.svd((P - pc).T @ (G - gc))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return (P - pc) @ (U @ D @ Vt) + gc


def rmse(P: np.ndarray, G: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((P - G) ** 2, axis=-1))))


def shape_rmse(P: np.ndarray, G: np.ndarray) -> float:
    return rmse(np.stack([kabsch(p, g) for p, g in zip(P, G, strict=True)]), G)


class RealisticPair:
    """One pair of subjects of the development set, loaded lazily."""

    def __init__(self, root):
        self.root = Path(root)
        info_file = self.root / "dataset.json"
        if not info_file.is_file():
            raise SystemExit(f"{info_file} not found: DATA_DIR must be a folder holding "
                             "dataset.json, sequences/, correspondence/ and subjects/")
        self.info = json.loads(info_file.read_text())
        self.train = [p["motion"] for p in self.info["training_pairs"]]
        self.test = [t["motion"] for t in self.info["test_motions"]]
        self.fps = {s: float(self.info["subjects"][s]["fps"]) for s in "AB"}
        self._sequences = {}

    def sequence(self, subject: str, motion: str):
        from sklmotion import MeshSequence

        key = (subject, motion)
        if key not in self._sequences:
            d = np.load(self.root / "sequences" / f"{subject}_{motion}.npz")
            self._sequences[key] = MeshSequence(
                d["vertices"].astype(np.float64), d["faces"].astype(np.int64),
                fps=self.fps[subject], name=f"{subject}_{motion}")
        return self._sequences[key]

    def correspondence(self, motion: str):
        return np.load(self.root / "correspondence" / f"{motion}.npz")

    def rest(self, subject: str):
        """The subject's rest mesh's vertices (the pose it was rigged in: symmetric), or
        None when the set has none."""
        from sklmotion.io import read_mesh

        path = self.root / "subjects" / f"{subject}_rest.obj"
        return read_mesh(path)[0] if path.is_file() else None

    def segmentation(self, subject: str, band_width: float):
        from sklmotion.segmentation import segment_from_labels

        p = np.load(self.root / "subjects" / f"{subject}_parts.npz")
        labels = np.array([str(n) for n in p["part_names"]])[p["core"].astype(int)]
        faces = self.sequence(subject, self.train[0]).faces
        return segment_from_labels(len(labels), faces, labels, PARENTS, band_width=band_width)

    def keyposes(self, motion: str, forward: bool, how: str) -> np.ndarray:
        """(source frame, target frame) keyposes of one training pair."""
        n_a = self.sequence("A", motion).n_frames
        n_b = self.sequence("B", motion).n_frames
        c = self.correspondence(motion)
        if how == "clicked":
            pair = next(p for p in self.info["training_pairs"] if p["motion"] == motion)
            k = np.array([[kp["A_frame"], kp["B_frame"]] for kp in pair["keyposes"]])
        elif how == "dense":
            k = np.stack([np.clip(np.round(c["a_frame_of_b"]).astype(int), 0, n_a - 1),
                          np.arange(n_b)], 1)
        else:
            valid = np.flatnonzero(c["a_valid"])
            a = valid[np.linspace(0, len(valid) - 1, int(how)).round().astype(int)]
            k = np.stack([a, np.clip(np.round(c["b_frame_of_a"][a]).astype(int), 0, n_b - 1)],
                         1)
        if not forward:
            k = k[:, ::-1].copy()
        keep = [0]  # strictly increasing in both, as a person clicks them
        for i in range(1, len(k)):
            if k[i, 0] > k[keep[-1], 0] and k[i, 1] > k[keep[-1], 1]:
                keep.append(i)
        return k[keep]

    def source_frame_of_output(self, motion: str, forward: bool) -> np.ndarray:
        """Per compared frame, the transferred frame it is (AB: rounded source frame)."""
        n_a = self.sequence("A", motion).n_frames
        c = self.correspondence(motion)
        if forward:
            return np.clip(np.round(c["a_frame_of_b"]).astype(int), 0, n_a - 1)
        return np.arange(self.sequence("B", motion).n_frames)

    def truth(self, motion: str, forward: bool) -> np.ndarray:
        """The true output vertices each compared frame is scored against."""
        A, B = self.sequence("A", motion), self.sequence("B", motion)
        if forward:
            return B.vertices
        t = np.clip(self.correspondence(motion)["a_frame_of_b"], 0, A.n_frames - 1)
        f0 = np.floor(t).astype(int)
        f1 = np.minimum(f0 + 1, A.n_frames - 1)
        w = (t - f0)[:, None, None]
        return (1 - w) * A.vertices[f0] + w * A.vertices[f1]


def frame_map(data: RealisticPair, motion: str, forward: bool) -> np.ndarray:
    """The true target frame (fractional) of every source frame, clipped to the clip."""
    c = data.correspondence(motion)
    if forward:
        m, n = c["b_frame_of_a"], data.sequence("B", motion).n_frames
    else:
        m, n = c["a_frame_of_b"], data.sequence("A", motion).n_frames
    return np.clip(m, 0, n - 1)


def roles(direction: str) -> tuple[str, str, bool]:
    forward = direction == "AB"
    return ("A", "B", True) if forward else ("B", "A", False)


def fit_sklmotion(data: RealisticPair, direction: str, keyposes: str, params: dict,
                  band_width: float, rest: bool = True):
    from sklmotion import MotionTransfer

    S, T, forward = roles(direction)
    model = MotionTransfer(**{"random_state": 0, **params})
    rests = {f"{who}_rest": data.rest(subject)
             for who, subject in (("source", S), ("target", T))} if rest else {}
    model.fit([data.sequence(S, m) for m in data.train],
              [data.sequence(T, m) for m in data.train],
              [data.keyposes(m, forward, keyposes) for m in data.train],
              source_segmentation=data.segmentation(S, band_width),
              target_segmentation=data.segmentation(T, band_width),
              **({} if any(r is None for r in rests.values()) else rests))
    return model


def score_sklmotion(data, model, direction: str, motions) -> dict:
    S, _, forward = roles(direction)
    scores = {}
    for m in motions:
        t0 = time.perf_counter()
        out = model.transfer(data.sequence(S, m))
        seconds = time.perf_counter() - t0
        rows = data.source_frame_of_output(m, forward)
        P = out.vertices[rows]
        G = data.truth(m, forward)
        scores[m] = {"shape_mm": 1000 * shape_rmse(P, G), "placed_mm": 1000 * rmse(P, G),
                     "frames_per_s": out.n_frames / seconds,
                     **placement_scores(model, out, rows, G),
                     "expected_over_actual": expected_over_actual(model, out, rows, G)}
    return scores


def expected_over_actual(model, out, rows, G) -> float:
    """The model's expected deviation of the vertices relative to the torso
    (:func:`sklmotion.evaluation.vertex_deviation`) over their actual error once the
    output's torso is aligned onto the truth's, RMS over vertices and frames."""
    from sklmotion.evaluation import vertex_deviation
    from sklmotion.procrustes import apply_rigid, rigid_align

    seg = model.target_parts_.segmentation_
    torso = seg.parts[seg.root]
    P = out.vertices[rows]
    R, t = rigid_align(P[:, torso], G[:, torso])
    actual = np.sqrt(np.mean(np.sum((apply_rigid(P, R, t) - G) ** 2, axis=2)))
    expected = np.sqrt(np.mean(vertex_deviation(model, out)[rows] ** 2))
    return float(expected / actual)


def placement_scores(model, out, rows, G) -> dict:
    """Feet skating (m/s) over the source's contacts, and the floor error (mm): the
    lowest transferred vertex against the lowest true one in the compared contact frames
    (:func:`sklmotion.evaluation.placement_metrics`)."""
    from sklmotion.evaluation import placement_metrics

    p = placement_metrics(model, out, G, frames=rows)
    return {"skating_m_s": p["foot_skating"], "floor_mm": 1000 * p["floor_error"]} if p else {}


def score_peers(data: RealisticPair, direction: str, motions) -> dict:
    """Whole-body ridge on ground-truth pairs and the whole-body PCA floor, shape RMSE."""
    from sklearn.decomposition import PCA
    from sklearn.linear_model import Ridge

    S, T, forward = roles(direction)
    refs = {s: data.sequence(s, data.train[0]).vertices[0] for s in "AB"}

    def frame_pairs(m):
        a = np.stack([kabsch(v, refs["A"]) for v in data.sequence("A", m).vertices])
        b = np.stack([kabsch(v, refs["B"]) for v in data.sequence("B", m).vertices])
        ia = np.clip(np.round(data.correspondence(m)["a_frame_of_b"]).astype(int), 0,
                     len(a) - 1)
        return (a[ia], b) if forward else (b, a[ia])

    train = [frame_pairs(m) for m in data.train]
    Xs = np.concatenate([x for x, _ in train]).reshape(-1, refs[S].size)
    Xt = np.concatenate([y for _, y in train]).reshape(-1, refs[T].size)
    ps = PCA(N_PEER_COMPONENTS, random_state=0).fit(Xs)
    pt = PCA(N_PEER_COMPONENTS, random_state=0).fit(Xt)
    sx, sy = ps.transform(Xs).std(), pt.transform(Xt).std()
    ridge = Ridge(alpha=1e-3).fit(ps.transform(Xs) / sx, pt.transform(Xt) / sy)
    scores = {}
    for m in motions:
        x, g = frame_pairs(m)
        n = len(x)
        pred = pt.inverse_transform(ridge.predict(ps.transform(x.reshape(n, -1)) / sx) * sy)
        rec = pt.inverse_transform(pt.transform(g.reshape(n, -1)))
        scores[m] = {"ridge_mm": 1000 * shape_rmse(pred.reshape(g.shape), g),
                     "floor_mm": 1000 * shape_rmse(rec.reshape(g.shape), g)}
    return scores


def print_table(direction: str, motions, ours: dict, peers: dict | None, out=sys.stdout):
    cols = ["shape", "placed", "pl/sh", "skate", "floor", "exp/act"] + \
        (["ridge", "floor", "goal", "ok"] if peers else [])
    print(f"\n{direction}  (mm; skate: feet skating in m/s, 'none' without two consecutive "
          f"contact frames; floor: lowest vertex against the true one in contact frames; "
          f"exp/act: the model's expected deviation over the actual error, relative to "
          f"the torso; then the peers: ridge, PCA floor)", file=out)
    print(f"{'motion':<14}" + "".join(f"{c:>9}" for c in cols), file=out)
    n_ok = n_placed = 0
    for m in motions:
        s = ours[m]
        ratio = s["placed_mm"] / s["shape_mm"]
        n_placed += ratio <= 2
        skate = s.get("skating_m_s", np.nan)
        # NaN: no foot of the source in contact in two consecutive frames, nothing planted
        cells = [f"{s['shape_mm']:9.1f}", f"{s['placed_mm']:9.1f}", f"{ratio:9.2f}",
                 f"{skate:9.3f}" if np.isfinite(skate) else f"{'none':>9}",
                 f"{s.get('floor_mm', np.nan):9.1f}",
                 f"{s.get('expected_over_actual', np.nan):9.2f}"]
        if peers:
            p = peers[m]
            goal = min(0.7 * p["ridge_mm"], 1.3 * p["floor_mm"])
            ok = s["shape_mm"] <= goal
            n_ok += ok
            cells += [f"{p['ridge_mm']:9.1f}", f"{p['floor_mm']:9.1f}", f"{goal:9.1f}",
                      f"{'yes' if ok else 'no':>9}"]
        print(f"{m:<14}" + "".join(cells), file=out)
    if peers:
        print(f"goal met on {n_ok} of {len(motions)} motions", file=out)
    print(f"placed within 2x shape on {n_placed} of {len(motions)} motions", file=out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", metavar="DATA_DIR", help="one pair of the development set")
    ap.add_argument("--direction", choices=["AB", "BA", "both"], default="both")
    ap.add_argument("--motions", default="",
                    help="comma-separated unseen motions to score (default: all)")
    ap.add_argument("--keyposes", default="clicked", help="clicked, dense or a number")
    ap.add_argument("--params", default="{}", help="MotionTransfer parameters as JSON")
    ap.add_argument("--band-width", type=float, default=DEFAULT_BAND_WIDTH,
                    help="overlap band width of the segmentations, in edge rings (default: "
                         f"segment_from_labels' own, {DEFAULT_BAND_WIDTH:g}); the development "
                         "set's scoring protocol (score.py) uses 1")
    ap.add_argument("--no-peers", action="store_true", help="skip the ridge and the floor")
    ap.add_argument("--no-rest", action="store_true",
                    help="do not give the subjects' rest meshes to fit (no mirrored "
                         "training pairs; as score.py fits)")
    ap.add_argument("--budget", action="store_true",
                    help="also print sklmotion.evaluation.error_budget per motion")
    ap.add_argument("--json", metavar="OUT", help="also append one JSON line per direction")
    ap.add_argument("--quiet", action="store_true", help="hide warnings")
    args = ap.parse_args(argv)
    if args.quiet:
        warnings.simplefilter("ignore")
    data = RealisticPair(args.data)
    motions = [m for m in args.motions.split(",") if m] or data.test
    unknown = sorted(set(motions) - set(data.test))
    if unknown:
        ap.error(f"--motions: {unknown} are not unseen motions of {args.data} "
                 f"(choose from {data.test})")
    try:
        params = json.loads(args.params)
    except json.JSONDecodeError as exc:
        ap.error(f"--params is not valid JSON: {exc}")
    if not isinstance(params, dict):
        ap.error("--params must be a JSON object of MotionTransfer parameters")
    for direction in (["AB", "BA"] if args.direction == "both" else [args.direction]):
        t0 = time.perf_counter()
        model = fit_sklmotion(data, direction, args.keyposes, params, args.band_width,
                              rest=not args.no_rest)
        fit_s = time.perf_counter() - t0
        ours = score_sklmotion(data, model, direction, motions)
        peers = None if args.no_peers else score_peers(data, direction, motions)
        print_table(direction, motions, ours, peers)
        print(f"fit {fit_s:.1f} s, params {json.dumps(params)}, keyposes {args.keyposes}")
        budgets = {}
        if args.budget:
            from sklmotion.evaluation import error_budget

            S, T, forward = roles(direction)
            for m in motions:
                b = error_budget(model, data.sequence(S, m), data.sequence(T, m),
                                 frame_map(data, m, forward))
                budgets[m] = {"placement_share": round(b.placement_share, 3),
                              **{r["name"]: round(1000 * r["shape"], 1) for r in b.rows}}
                print(f"\nerror budget, {direction} {m} (frame per source frame):")
                print(b.to_table(1000, "mm"))
        if args.json:
            row = {"data": str(args.data), "direction": direction, "params": params,
                   "keyposes": args.keyposes, "fit_s": round(fit_s, 1),
                   "motions": {m: {k: round(v, 1) for k, v in
                                   {**ours[m], **(peers[m] if peers else {})}.items()}
                               for m in motions}}
            if budgets:
                row["budgets"] = budgets
            with open(args.json, "a") as f:
                f.write(json.dumps(row) + "\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
