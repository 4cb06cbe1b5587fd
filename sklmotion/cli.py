"""The ``sklmotion`` command line.

``sklmotion demo --out DIR`` runs the main job on the built-in data, as a list of steps
(:data:`DEMO_STEPS`): build the default transfer dataset, write it under ``DIR/dataset``
(one ``.npz`` per subject and motion, the pairs' keyposes and ground truth in
``pairs.json``, the walk of both subjects as Blender ``.pc2`` + ``.obj``), save a
preview picture ``DIR/preview.png``, fit a :class:`~sklmotion.transfer.MotionTransfer`
on the training pairs, transfer every novel source motion to the target subject
(``DIR/transfer/<kind>.pc2`` + ``.obj`` and ``.npz``), report its error against the
ground truth (raw output vs corrected and stitched) and draw ``DIR/transfer.png``.

For your own captures:

- ``sklmotion fit PAIRS.json --model MODEL.skops``: fit a transfer model from a JSON file
  listing the training pairs (see :func:`load_pairs_file`) and save it in the skops
  format (:mod:`sklmotion.persistence`; a ``.joblib`` name writes a pickle).
- ``sklmotion transfer MODEL.skops INPUT --out OUTPUT [--preview PNG]``: transfer a
  source motion (a folder of OBJ/PLY/OFF frames, ``.npz`` or ``.pc2``) and write the
  target's sequence (folder of frames, ``.npz`` or ``.pc2`` + ``.obj``, by suffix). A
  model holding types not known to be safe, or a pickle, is refused unless
  ``--trust-model`` is given: loading a pickle runs whatever code its author put in it.

Every command checks all its outputs (folders exist and are writable, nothing replaced
without ``--overwrite``, no output on an input) before it computes anything.

Exit codes: 0 success; 2 a user error, reported on one line (bad arguments, a missing
or malformed input, an untrusted model, an output that exists or cannot be written: see
:data:`USER_ERRORS`); 1 an internal error, also on one line (``SKLMOTION_DEBUG=1`` shows
the traceback); 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sklmotion._cli_checks import (
    axis_name,
    check_outputs,
    check_source_mesh,
    int_at_least,
    n_jobs_count,
    non_negative_float,
    note_assumed_fps,
    note_unit_scale,
    positive_float,
    source_fps_from_model,
    up_axis_name,
)
from sklmotion._cli_errors import USER_ERRORS, UsageError, check_can_draw
from sklmotion._demo import DEMO_STEPS, DemoContext, demo_outputs, run_demo
from sklmotion._pairs_file import load_pairs_file
from sklmotion.mirror import SYMMETRY_TOLERANCE

__all__ = ["main", "build_parser", "DemoContext", "DEMO_STEPS", "UsageError", "USER_ERRORS",
           "demo_outputs", "load_pairs_file"]


# ------------------------------------------------------------------- own captures


def mirror_summary(model, data: dict, pairs: str) -> str:
    """Whether the fitted ``model`` learnt its training pairs' mirror images, and from
    what poses (``data``: :func:`load_pairs_file`'s, of the pairs file ``pairs``)."""
    poses = model.mirror_poses_

    def found_on(who: str) -> str:
        pose = poses[who]
        if pose["sequence"] is None:
            where = "its rest pose"
        else:
            seq = data[who][pose["sequence"]]
            where = f"frame {pose['frame']} of {seq.metadata.get('source', seq.name)!r}"
        if not np.isfinite(pose["asymmetry"]):
            return f"{who}: {where}, which no plane swapping its sides fits"
        return f"{who}: {where}, {pose['asymmetry']:.2%} of its size from its mirror image"

    add = (f"\"source_rest\" and \"target_rest\" in {pairs}, each subject's mesh in a "
           "symmetric rest pose, add their mirror images")
    if model.mirrored_:
        return ("mirrored: their left-right mirror images are learnt too, mapped on ("
                + "; ".join(found_on(w) for w in ("source", "target")) + ")")
    if data["source_segmentation"] is None:
        return ("not mirrored: the mirror images help models of body parts only (give "
                "the segmentations)")
    if data["source_rest"] is None:
        far = [w for w in ("source", "target") if w in poses]
        return (f"not mirrored: no training frame is a symmetric pose (the nearest, "
                f"{found_on(far[-1])}; at most {SYMMETRY_TOLERANCE:.0%}); {add}")
    return "not mirrored (see the warning above)"


def run_fit(args: argparse.Namespace) -> int:
    from sklmotion.persistence import PICKLE_SUFFIXES, save_model
    from sklmotion.transfer import MotionTransfer

    model_path = Path(args.model)
    check_outputs([("--model", model_path, "file")], [Path(args.pairs)], args.overwrite)
    data = load_pairs_file(args.pairs)
    for who in ("source", "target"):
        for seq in data[who]:
            note_assumed_fps(seq, f"{who} {seq.metadata['source']}",
                              f"give \"{who}_fps\" in {args.pairs}")
    print(f"fitting on {len(data['source'])} training pairs (source "
          f"{data['source'][0].fps:g} fps, target {data['target'][0].fps:g} fps) ...",
          flush=True)
    t0 = time.perf_counter()
    model = MotionTransfer(n_components=args.n_components, random_state=args.seed,
                           n_jobs=args.n_jobs, keypose_tolerance=args.keypose_tolerance,
                           up_axis=args.up_axis).fit(
        data["source"], data["target"], data["keyposes"],
        source_segmentation=data["source_segmentation"],
        target_segmentation=data["target_segmentation"],
        source_rest=data["source_rest"], target_rest=data["target_rest"])
    print(f"  {len(model.dense_)} dense frame pairs, fitted in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    note_unit_scale(model)
    mirrored = mirror_summary(model, data, args.pairs)
    print(f"  training pairs {mirrored}", flush=True)
    placement = model.placement_
    if placement is not None:
        how = "given" if args.up_axis is not None else "found from the training frames; " \
            "--up-axis to set it"
        print(f"  up axis: source {axis_name(placement.source_up_)}, target "
              f"{axis_name(placement.target_up_)} ({how})", flush=True)
        print(f"  placed in the world along the path of the {placement.root_point_}, "
              f"started by the {placement.start_point_} (the points the training pairs "
              f"agree on best)", flush=True)
    save_model(model, model_path, overwrite=args.overwrite)
    pickled = model_path.suffix.lower() in PICKLE_SUFFIXES
    print(f"wrote {model_path}" + (" (a joblib pickle: `sklmotion transfer` loads it only "
                                   "with --trust-model; .skops is the safe format)"
                                   if pickled else ""))
    return 0


def run_transfer(args: argparse.Namespace) -> int:
    from sklmotion._uncertainty import uncertainty_summary
    from sklmotion.io import load_sequence, save_sequence
    from sklmotion.persistence import load_model
    from sklmotion.transfer import MotionTransfer

    outputs = [("--out", Path(args.out), "sequence")]
    if args.preview:
        check_can_draw("--preview")
        if Path(args.preview).suffix.lower() != ".png":
            raise UsageError(f"--preview {args.preview}: the preview is a PNG image; give a "
                             "name ending in .png")
        outputs.append(("--preview", Path(args.preview), "file"))
    check_outputs(outputs, [Path(args.model), Path(args.input)], args.overwrite,
                   args.format)
    model = load_model(args.model, trust=args.trust_model)
    if not isinstance(model, MotionTransfer):
        raise UsageError(f"{args.model} holds a {type(model).__name__}, not a MotionTransfer")
    if args.contact_window is not None:
        if model.placement_ is None:
            raise UsageError(f"--contact-window: {args.model} places the target by "
                             "integrated displacements (placement='integrated'), which "
                             "has no foot contacts")
        # set as an attribute: models saved before the parameter have none to set
        model.placement_.contact_window = args.contact_window
    source = load_sequence(args.input, fps=args.fps)
    check_source_mesh(source, model, args.input, args.model)
    source_fps_from_model(source, model, args.input)
    out = model.transfer(source, raw=args.raw)
    std = out.metadata.pop("posterior_std")
    blocks = out.metadata.pop("blocks")
    written = save_sequence(out, args.out, overwrite=args.overwrite, format=args.format)
    print(f"wrote {written}: {out.n_frames} frames of the target mesh "
          f"({out.n_vertices} vertices) at {out.fps:g} fps")
    contacts = out.metadata.get("contacts")
    if contacts is not None and len(contacts):
        print(f"a source foot stands in {100 * np.mean(contacts.any(axis=1)):.0f}% of the "
              "frames; the target's feet are planted there")
    print(uncertainty_summary(out, "the output's units"))
    print("posterior std of every block, feature units (max over frames): " + ", ".join(
        f"{b} {w:.3g}" for b, w in zip(blocks, std.max(axis=0), strict=True)))
    if args.preview:
        from sklmotion.evaluation import vertex_deviation
        from sklmotion.plotting import default_value_range, render_frames

        placement = model.placement_  # the up axes the model found or was given
        ups = None if placement is None else [placement.source_up_, placement.target_up_,
                                              placement.target_up_]
        deviation = vertex_deviation(model, out)
        scale = default_value_range(deviation)
        top = scale[1]
        render_frames([source, out, out], frames=6, path=args.preview,
                      overwrite=args.overwrite, up_axis=ups, values=[None, None, deviation],
                      value_range=scale,
                      titles=["input (source)", "transferred (target)",
                              f"expected deviation 0-{top:.2g}"])
        print(f"wrote {args.preview}: input, output and the model's expected deviation of "
              f"each vertex relative to the torso (yellow: {top:.3g} or more)")
    return 0


def _read_topology(path: str) -> tuple[int, np.ndarray]:
    """Vertex count and triangles of a mesh file or of any sequence (its first frame)."""
    from sklmotion.io import MESH_SUFFIXES, load_sequence, read_mesh

    if Path(path).is_file() and Path(path).suffix.lower() in MESH_SUFFIXES:
        vertices, faces = read_mesh(path)
        return len(vertices), faces
    sequence = load_sequence(path)
    return sequence.n_vertices, sequence.faces


def run_segment(args: argparse.Namespace) -> int:
    from sklmotion.io import read_labels, save_segmentation
    from sklmotion.segmentation import parents_from_labels, segment_from_labels

    out = Path(args.out)
    check_outputs([("--out", out, "file")], [Path(args.mesh), Path(args.labels)],
                   args.overwrite)
    n_vertices, faces = _read_topology(args.mesh)
    names = None if args.names is None else [n.strip() for n in args.names.split(",")]
    try:
        labels = read_labels(args.labels, key=args.key)
        parents = parents_from_labels(n_vertices, faces, labels, root=args.root, names=names)
        if labels.dtype.kind != "U":  # ids -> names: the order of the tree does not matter
            labels = np.asarray(names)[labels]
        width = {} if args.band_width is None else {"band_width": args.band_width}
        seg = segment_from_labels(n_vertices, faces, labels, parents, **width)
    except ValueError as exc:
        message = str(exc)
        if not message.startswith(str(args.labels)):
            message = f"{args.labels}: {message}"
        raise UsageError(f"{message} (mesh {args.mesh}, {n_vertices} vertices)") from None
    root = seg.root
    how = "given" if args.root else "the largest part; --root to change it"
    print(f"{args.mesh}: {n_vertices} vertices, {len(seg.names)} parts; root {root} ({how})")
    for name in seg.names:
        if name == root:
            continue
        a, b = seg.loops[name]
        print(f"  {name} (parent {seg.parents[name]}): {len(seg.parts[name])} vertices, band "
              f"{len(seg.bands[name])} vertices between loops of {len(a)} and {len(b)}")
    save_segmentation(seg, out, overwrite=args.overwrite)
    print(f"wrote {out}: give it as \"source_segmentation\" or \"target_segmentation\" in "
          "the pairs file of 'sklmotion fit'")
    return 0


def _read_frame_map(path: str | None, source, truth) -> np.ndarray:
    """The target frame of every source frame: from a .npy/.txt file, or by frame rate."""
    if path is None:  # the same motion, both captures started together
        t = np.arange(source.n_frames) * (truth.fps / source.fps)
        return np.clip(t, 0, truth.n_frames - 1)
    try:
        m = np.load(path) if str(path).endswith(".npy") else np.loadtxt(path, ndmin=1)
        m = np.asarray(m, dtype=float).ravel()
    except (OSError, ValueError, TypeError) as exc:
        raise UsageError(f"--frame-map {path}: cannot read it ({exc})") from None
    if len(m) != source.n_frames:
        raise UsageError(f"--frame-map {path}: {len(m)} entries; it needs one target frame "
                         f"per source frame ({source.metadata.get('source', 'the input')} "
                         f"has {source.n_frames})")
    last = truth.n_frames - 1
    outside = np.flatnonzero(~((m >= 0) & (m <= last)))  # NaN is outside too
    if outside.size:
        i = int(outside[0])
        near = np.all((m[outside] > -1) & (m[outside] < last + 1))  # NaN is not near
        hint = (f"; {outside.size} entries lie less than a frame outside, as when the "
                f"capture stops just before the map ends: clip the map to [0, {last}]"
                if near else "")
        raise UsageError(f"--frame-map {path}: entry {i} is {m[i]:g}, not a frame of the "
                         f"truth ({truth.n_frames} frames: 0 to {last}){hint}")
    return m


def run_inspect(args: argparse.Namespace) -> int:
    from sklmotion.evaluation import error_budget
    from sklmotion.io import load_sequence
    from sklmotion.persistence import load_model
    from sklmotion.transfer import MotionTransfer

    model = load_model(args.model, trust=args.trust_model)
    if not isinstance(model, MotionTransfer):
        raise UsageError(f"{args.model} holds a {type(model).__name__}, not a MotionTransfer")
    source = load_sequence(args.input, fps=args.fps)
    check_source_mesh(source, model, args.input, args.model)
    truth = load_sequence(args.truth, fps=args.truth_fps)
    source_fps_from_model(source, model, args.input)
    if truth.metadata.get("fps_from") == "default":  # the target's training frame rate
        truth.fps = model.target_fps_
        print(f"note: {args.truth} stores no frame rate; assuming {truth.fps:g} fps, the "
              "target's in the model's training captures (give --truth-fps if that is "
              "wrong)", file=sys.stderr, flush=True)
    n_target = model.target_parts_.n_vertices_
    if truth.n_vertices != n_target or not np.array_equal(truth.faces, model.target_faces_):
        raise UsageError(f"{args.truth}: the truth is not on the target mesh of {args.model} "
                         f"({truth.n_vertices} vertices and {len(truth.faces)} faces; the "
                         f"target has {n_target} and {len(model.target_faces_)})")
    frame_map = _read_frame_map(args.frame_map, source, truth)
    budget = error_budget(model, source, truth, frame_map)
    print(f"error budget of {args.input} -> {args.truth} ({source.n_frames} frames); "
          "share: part of the corrected output's squared shape error that goes away")
    print(budget.to_table(args.scale, args.unit))
    share = budget.placement_share
    print("limb placement share: " + ("- (the output is the truth)" if np.isnan(share)
                                      else f"{100 * share:.0f}%"))
    if args.frame_map is None:
        print(f"frame map: by the frame rates ({source.fps:g} -> {truth.fps:g} fps; the "
              f"input lasts {source.duration:.2f} s, the truth {truth.duration:.2f} s), so "
              "any difference in timing between the two performances counts as error; "
              "--frame-map gives the true correspondence")
    return 0


# ----------------------------------------------------------------------------- parser


_PAIRS_FILE_HELP = """\
the pairs file (paths relative to it; other keys are refused):
  {"pairs": [{"source": "dan/walk/", "target": "thomas/walk/",
              "keyposes": [[3, 11], [20, 47]]}, ...],
   "source_fps": 25, "target_fps": 50,
   "source_segmentation": "dan_parts.json",
   "target_segmentation": "thomas_parts.json",
   "source_rest": "dan/rest.obj", "target_rest": "thomas/rest.obj"}
  source, target   a folder of OBJ/PLY/OFF frames, .npz or .pc2 (+ .obj)
  keyposes         [source frame, target frame] pairs, frames counted from 0 in
                   natural file order (walk_0001.obj is frame 0)
  *_fps            frame rates of folders of frames, which store none (default
                   25); also allowed inside a pair, for its own sequences
  *_segmentation   body parts of each subject, both or neither: a file written by
                   'sklmotion segment' from painted labels, or an inline object
  *_rest           optional, both or neither: each subject's mesh in a symmetric
                   rest pose (T or A), for the training pairs' mirror images
The up axis is found from the training frames (--up-axis to set it)."""


def build_parser() -> argparse.ArgumentParser:
    from sklmotion import __version__

    parser = argparse.ArgumentParser(
        prog="sklmotion",
        description="Transfer captured surface motion (4D mesh sequences) between subjects.")
    parser.add_argument("--version", action="version", version=f"sklmotion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    demo = sub.add_parser(
        "demo", help="build the built-in two-subject dataset, write it and a preview",
        description="Build the default transfer dataset (two synthetic subjects, five paired "
                    "training motions, five novel test motions), write it under --out and "
                    "save a preview picture.")
    demo.add_argument("--out", required=True, help="output folder (created if missing)")
    demo.add_argument("--overwrite", action="store_true",
                      help="write into a non-empty folder, replacing files of the same names")
    demo.add_argument("--seed", type=int_at_least(0), default=0,
                      help="random_state of the dataset")
    demo.add_argument("--quick", action="store_true",
                      help="only the walk (training) and duck (test) pairs: a fast check")
    demo.set_defaults(func=run_demo)

    fit = sub.add_parser(
        "fit", help="fit a transfer model on your own paired captures",
        description="Fit a MotionTransfer model from a JSON file of training pairs "
                    "(see sklmotion.cli.load_pairs_file) and save it in the skops format.",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_PAIRS_FILE_HELP)
    fit.add_argument("pairs", help="JSON file listing the training pairs and keyposes")
    fit.add_argument("--model", required=True,
                     help="where to write the model: a .skops file (safe to share); a "
                          ".joblib/.pkl name writes a pickle instead, which loads only with "
                          "--trust-model")
    fit.add_argument("--n-components", type=int_at_least(1), default=40,
                     help="PCA coefficients per body part (default 40)")
    fit.add_argument("--keypose-tolerance", type=int_at_least(0), default=2,
                     help="frames a clicked keypose may be off; each is moved within that "
                          "to where the motions match best (default 2; 0: exact keyposes)")
    fit.add_argument("--up-axis", type=up_axis_name,
                     help="up direction of both subjects' captures: x, y or z, optionally "
                          "signed (write --up-axis=-y); default: found from the training "
                          "frames (the axis the bodies are tallest along) and printed")
    fit.add_argument("--seed", type=int_at_least(0), default=0, help="random_state")
    fit.add_argument("--n-jobs", type=n_jobs_count, default=None,
                     help="parallel jobs (-1: all cores)")
    fit.add_argument("--overwrite", action="store_true", help="replace an existing model")
    fit.set_defaults(func=run_fit)

    tr = sub.add_parser(
        "transfer", help="transfer a source motion to the target subject",
        description="Apply a fitted model to a motion of the source subject and write the "
                    "target's sequence (format from the --out suffix: .npz, or .pc2 with "
                    "an .obj beside it; any other path is a folder of .obj frames, or of "
                    "--format ply/off frames).")
    tr.add_argument("model", help="model written by 'sklmotion fit' (.skops)")
    tr.add_argument("input", help="source motion: folder of OBJ/PLY/OFF frames, .npz or .pc2")
    tr.add_argument("--out", required=True, help="output sequence path")
    tr.add_argument("--format", choices=("obj", "ply", "off", "npz", "pc2"),
                    help="output format (default: from the --out suffix; a folder gets "
                         ".obj frames)")
    tr.add_argument("--fps", type=positive_float,
                    help="frame rate of the input, for captures that store none (frame "
                         "folders without sequence.json; default: the frame rate of the "
                         "model's training source motions) or to override it; the output "
                         "has the input's frame rate")
    tr.add_argument("--preview", help="also draw input and output frames into this .png")
    tr.add_argument("--raw", action="store_true",
                    help="skip part correction and stitching (the paper's raw output)")
    tr.add_argument("--contact-window", type=non_negative_float, metavar="SECONDS",
                    help="also count a source foot as standing when its average speed "
                         "over up to this many seconds is slow (default: the model's, "
                         "0: frame to frame). For captures whose whole body shifts a "
                         "little in every frame: their standing feet look fast from one "
                         "frame to the next, so the target's feet skate; 0.2 holds them "
                         "through 2 mm of such jitter")
    tr.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    tr.add_argument("--trust-model", action="store_true",
                    help="load a model holding types not known to be safe, or a joblib/"
                         "pickle file. Loading such a file runs any code its author put in "
                         "it: only for files from a source you trust")
    tr.set_defaults(func=run_transfer)

    seg = sub.add_parser(
        "segment", help="body parts from painted per-vertex labels, for 'sklmotion fit'",
        description="Build a subject's segmentation (part tree, overlap bands around each "
                    "joint) from painted part labels and write the JSON file 'sklmotion "
                    "fit' reads as source_segmentation or target_segmentation. The part "
                    "tree is read from which painted parts touch, rooted at the largest "
                    "part (--root to change it).")
    seg.add_argument("mesh", help="the subject's mesh: an OBJ/PLY/OFF file (e.g. its rest "
                                  "pose) or one of its captures (folder of frames, .npz, "
                                  ".pc2); only the vertex numbering and triangles are used")
    seg.add_argument("labels", help="part label per vertex (or per triangle), in vertex "
                     "order: a text file (names or integer ids, one per line or separated "
                     "by spaces or commas), .json list, .npy array or .npz array (--key)")
    seg.add_argument("--out", required=True, help="segmentation file to write (.json)")
    seg.add_argument("--names", help="comma-separated part names of integer labels 0, 1, "
                     "...: both subjects' parts are matched by name (torso,left_arm,...)")
    seg.add_argument("--root", help="root part of the tree (default: the part painted on "
                     "the most vertices, the torso of a body)")
    seg.add_argument("--band-width", type=positive_float,
                     help="edge rings each overlap band reaches into each side of the "
                          "painted boundary (default 3)")
    seg.add_argument("--key", help="array of an .npz label file holding the labels")
    seg.add_argument("--overwrite", action="store_true", help="replace an existing file")
    seg.set_defaults(func=run_segment)

    ins = sub.add_parser(
        "inspect", help="error budget: which stage a transfer's error comes from",
        description="Transfer a source motion whose true target motion you have, and print "
                    "the error with each predicted block (rigid, each part, each limb's "
                    "placement) replaced by its true value, the representation floor and "
                    "the raw and corrected errors (sklmotion.evaluation.error_budget).")
    ins.add_argument("model", help="model written by 'sklmotion fit' (.skops)")
    ins.add_argument("input", help="source motion (folder of frames, .npz or .pc2)")
    ins.add_argument("truth", help="the same motion captured on the target subject")
    ins.add_argument("--fps", type=positive_float,
                     help="frame rate of the input, when it stores none (default: the "
                          "frame rate of the model's training source motions)")
    ins.add_argument("--truth-fps", type=positive_float,
                     help="frame rate of the truth, when it stores none (default: the "
                          "target's frame rate in the model's training captures)")
    ins.add_argument("--frame-map", help=".npy or text file: the (fractional) target frame "
                     "of every source frame; default: by the two frame rates")
    ins.add_argument("--scale", type=float, default=1.0,
                     help="multiply errors by this for printing (e.g. 1000 for m -> mm)")
    ins.add_argument("--unit", default="", help="unit label of the printed errors")
    ins.add_argument("--trust-model", action="store_true",
                     help="load a model holding types not known to be safe, or a joblib/"
                          "pickle file (as for 'transfer'): only for files from a source "
                          "you trust")
    ins.set_defaults(func=run_inspect)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``sklmotion`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help/--version (0) or a usage error (2)
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        with warnings.catch_warnings():  # restores the warning display on the way out
            warnings.showwarning = _warning_printer(args.command)
            return args.func(args)
    except USER_ERRORS as exc:
        print(f"sklmotion {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sklmotion {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("SKLMOTION_DEBUG"):
            raise
        print(f"sklmotion {args.command}: internal error: {type(exc).__name__}: "
              f"{_one_line(exc)} (set SKLMOTION_DEBUG=1 for the traceback; please report "
              "it)", file=sys.stderr)
        return 1


def _warning_printer(command: str) -> Callable:
    """A ``warnings.showwarning`` for the command line: each warning once, on one line
    (``sklmotion transfer: warning: DegenerateTriangleWarning: ...``), without the
    module path and source line Python shows."""
    shown: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = f"sklmotion {command}: warning: {category.__name__}: {_one_line(message)}"
        if text not in shown:
            shown.add(text)
            print(text, file=sys.stderr if file is None else file, flush=True)

    return show


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
