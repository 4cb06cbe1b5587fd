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
import json
import os
import re
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["main", "build_parser", "DemoContext", "DEMO_STEPS", "UsageError", "USER_ERRORS",
           "demo_outputs"]


class UsageError(Exception):
    """A mistake in how the command was called (exit code 2)."""


#: Errors that are the user's to fix (exit code 2, one line): bad arguments, missing or
#: malformed inputs (``SequenceFormatError``, ``ModelFileError`` and the estimators'
#: validation are ``ValueError``\ s), outputs that exist or cannot be written.
USER_ERRORS = (UsageError, ValueError, FileNotFoundError, FileExistsError,
               IsADirectoryError, NotADirectoryError, PermissionError)


@dataclass
class DemoContext:
    """State shared by the demo steps."""

    out: Path
    overwrite: bool = False
    seed: int = 0
    quick: bool = False
    dataset: object = None
    model: object = None
    transferred: dict = field(default_factory=dict)
    written: list[Path] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    def log(self, message: str) -> None:
        print(message, flush=True)


# ---------------------------------------------------------------------------- steps


def _step_build_dataset(ctx: DemoContext) -> None:
    from sklmotion.datasets.motions import NOVEL_KINDS, TRAINING_KINDS
    from sklmotion.datasets.transfer import make_transfer_dataset

    train, test = (("walk",), ("duck",)) if ctx.quick else (TRAINING_KINDS, NOVEL_KINDS)
    ds = make_transfer_dataset(ctx.seed, train_kinds=train, test_kinds=test)
    ctx.dataset = ds
    for split, pairs in (("train", ds.train), ("test", ds.test)):
        counts = ", ".join(f"{p.kind} {p.source.n_frames}/{p.target.n_frames}" for p in pairs)
        ctx.log(f"  {split}: {counts} (source/target frames)")
    ctx.log(f"  source: {ds.source!r}\n  target: {ds.target!r}")


def _pair_record(pair, split: str) -> dict:
    return {
        "kind": pair.kind,
        "split": split,
        "source": f"source/{pair.kind}.npz",
        "target": f"target/{pair.kind}.npz",
        "keyposes": pair.keyposes.tolist(),
        "correspondence": pair.correspondence.tolist(),
        "source_phase": np.round(pair.source.metadata["phase"], 10).tolist(),
        "target_phase": np.round(pair.target.metadata["phase"], 10).tolist(),
    }


def _write_text_atomic(path: Path, text: str, overwrite: bool) -> None:
    from sklmotion.io import atomic_write

    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")), overwrite)


def _step_write_dataset(ctx: DemoContext) -> None:
    from sklmotion.io import save_sequence

    ds = ctx.dataset
    root = ctx.out / "dataset"
    for sub in ("source", "target", "blender"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    for pair in ds.train + ds.test:
        for who, seq in (("source", pair.source), ("target", pair.target)):
            ctx.written.append(save_sequence(seq, root / who / f"{pair.kind}.npz",
                                             overwrite=ctx.overwrite))
    walk = ds.pair("walk")
    for who, seq in (("source", walk.source), ("target", walk.target)):
        pc2 = save_sequence(seq, root / "blender" / f"{who}_walk.pc2", overwrite=ctx.overwrite)
        ctx.written += [pc2, pc2.with_suffix(".obj")]
    meta = {
        "random_state": ctx.seed,
        "source": {"name": ds.source.name, "n_vertices": ds.source.n_vertices,
                   "fps": ds.train[0].source.fps},
        "target": {"name": ds.target.name, "n_vertices": ds.target.n_vertices,
                   "fps": ds.train[0].target.fps},
        "pairs": [_pair_record(p, "train") for p in ds.train]
        + [_pair_record(p, "test") for p in ds.test],
    }
    pairs_path = root / "pairs.json"
    _write_text_atomic(pairs_path, json.dumps(meta, indent=1), ctx.overwrite)
    ctx.written.append(pairs_path)
    # The same training data in the format `sklmotion fit` reads (see load_pairs_file).
    for who, subject in (("source", ds.source), ("target", ds.target)):
        seg = subject.segmentation
        seg_spec = {"parents": seg.parents,
                    "curves": {c: [a.tolist(), b.tolist()] for c, (a, b) in seg.loops.items()}}
        seg_path = root / f"{who}_segmentation.json"
        _write_text_atomic(seg_path, json.dumps(seg_spec), ctx.overwrite)
        ctx.written.append(seg_path)
    fit_spec = {"pairs": [{"source": f"source/{p.kind}.npz", "target": f"target/{p.kind}.npz",
                           "keyposes": p.keyposes.tolist()} for p in ds.train],
                "source_segmentation": "source_segmentation.json",
                "target_segmentation": "target_segmentation.json"}
    train_path = root / "train_pairs.json"
    _write_text_atomic(train_path, json.dumps(fit_spec, indent=1), ctx.overwrite)
    ctx.written.append(train_path)
    n_seq = 2 * len(ds.train + ds.test)
    ctx.log(f"  {n_seq} sequences in {root}/source and {root}/target (.npz), keyposes and "
            f"ground truth in {pairs_path.name}, the walk as Blender .pc2 + .obj in "
            f"{root / 'blender'}; `sklmotion fit {train_path}` reads {train_path.name}")


def _step_preview(ctx: DemoContext) -> None:
    from sklmotion.plotting import render_frames

    walk = ctx.dataset.pair("walk")
    path = ctx.out / "preview.png"
    render_frames([walk.source, walk.target], phases=np.linspace(0.04, 0.94, 7), path=path,
                  azimuth=-60.0, overwrite=ctx.overwrite,
                  titles=[f"source walk ({walk.source.fps:g} fps)",
                          f"target walk ({walk.target.fps:g} fps)"])
    ctx.written.append(path)
    ctx.log(f"  {path}")


def _step_fit(ctx: DemoContext) -> None:
    from sklmotion.transfer import MotionTransfer

    ds = ctx.dataset
    ctx.model = MotionTransfer(random_state=ctx.seed).fit(
        [p.source for p in ds.train], [p.target for p in ds.train],
        [p.keyposes for p in ds.train], source_segmentation=ds.source.segmentation,
        target_segmentation=ds.target.segmentation)
    dense = ctx.model.dense_
    ctx.log(f"  {len(dense)} dense frame pairs from {int(dense.is_keypose.sum())} keyposes "
            f"over {len(ds.train)} training pairs; one Gaussian process per block "
            f"({', '.join(ctx.model.regressor_.block_names_)})")


def _step_transfer(ctx: DemoContext) -> None:
    from sklmotion.io import save_sequence
    from sklmotion.metrics import shape_rmse, vertex_rmse

    folder = ctx.out / "transfer"
    folder.mkdir(exist_ok=True)
    ctx.log("  motion        shape RMSE raw -> full (m)   placed RMSE (m)   posterior std")
    ctx.transferred = {}
    for pair in ctx.dataset.test:
        t0 = time.perf_counter()
        out = ctx.model.transfer(pair.source)
        rate = out.n_frames / (time.perf_counter() - t0)
        raw = ctx.model.transfer(pair.source, raw=True)
        truth = pair.target.vertices[pair.correspondence]
        ctx.transferred[pair.kind] = out
        ctx.log(f"  {pair.kind:<13} {shape_rmse(truth, raw.vertices):.4f} -> "
                f"{shape_rmse(truth, out.vertices):.4f}            "
                f"{vertex_rmse(truth, out.vertices):.3f}             "
                f"{out.metadata['posterior_std'].mean():.3f}   ({rate:.0f} frames/s)")
        ctx.log(_placement_summary(ctx.model, out, truth))
        out.metadata.clear()
        pc2 = save_sequence(out, folder / f"{pair.kind}.pc2", overwrite=ctx.overwrite)
        ctx.written += [pc2, pc2.with_suffix(".obj"),
                        save_sequence(out, folder / f"{pair.kind}.npz", overwrite=ctx.overwrite)]
    ctx.log(f"  shape RMSE: after a rigid alignment per frame; placed RMSE: as placed in the "
            f"world; skating: mean horizontal speed of the feet while the source's feet are "
            f"in contact; floor: lowest vertex's distance to the ground under the true target "
            f"then. Sequences in {folder}")


def _placement_summary(model, out, truth) -> str:
    from sklmotion.metrics import floor_error, foot_skating

    gp = getattr(model, "placement_", None)
    if gp is None or "contacts" not in out.metadata:
        return "                (placement='integrated': no contact metrics)"
    contacts = out.metadata["contacts"]
    kw = dict(up_axis=gp.target_up_, floor=gp.target_floor_)
    skate = foot_skating(out.vertices, gp.target_feet_, out.fps, contacts=contacts, **kw)
    # the ground is where the true target's lowest vertex is (the stairs are not flat)
    ground = (np.asarray(truth) @ gp.target_up_).min(axis=1)
    floor = floor_error(out.vertices, contacts.any(axis=1), up_axis=gp.target_up_, floor=ground)
    return (f"                feet skating {skate:.3f} m/s, floor error {1000 * floor:.0f} mm "
            f"({100 * contacts.any(axis=1).mean():.0f}% contact frames)")


def _step_transfer_preview(ctx: DemoContext) -> None:
    from sklmotion.plotting import render_frames

    pair = ctx.dataset.test[0]
    out = ctx.transferred[pair.kind]
    truth = pair.target[pair.correspondence]
    path = ctx.out / "transfer.png"
    frames = np.linspace(0, pair.source.n_frames - 1, 6).round().astype(int)
    render_frames([pair.source, out, truth], frames=frames.tolist(), path=path,
                  azimuth=-60.0, overwrite=ctx.overwrite,
                  titles=[f"source {pair.kind} (input)", "transferred to the target",
                          "target ground truth"])
    ctx.written.append(path)
    ctx.log(f"  {path}")


#: The demo, in order: (title, step). Each step reads and extends the context.
DEMO_STEPS: list[tuple[str, Callable[[DemoContext], None]]] = [
    ("build the default transfer dataset", _step_build_dataset),
    ("write the dataset", _step_write_dataset),
    ("draw a preview", _step_preview),
    ("fit the transfer model on the training pairs", _step_fit),
    ("transfer the novel motions to the target", _step_transfer),
    ("draw the transfer", _step_transfer_preview),
]


def _check_can_draw(what: str) -> None:
    """Refuse, before any work, a picture when matplotlib (the 'plot' extra) is missing."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise UsageError(f"{what} draws pictures, which needs matplotlib (the optional "
                         "'plot' extra): pip install 'sklmotion[plot]'")


def _check_demo_folder(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise UsageError(f"--out {out} exists and is not empty; pass --overwrite to write "
                         "into it (files of the same names are replaced, others kept)")
    if not out.exists() and not out.parent.is_dir():
        raise UsageError(f"--out {out}: its parent folder {out.parent} does not exist")
    writable = out if out.exists() else out.parent
    if not os.access(writable, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: folder {writable} is not writable")


def demo_outputs(out: Path, quick: bool = False) -> list[Path]:
    """Every file ``sklmotion demo --out OUT`` writes (checked before the demo starts)."""
    from sklmotion.datasets.motions import NOVEL_KINDS, TRAINING_KINDS

    train, test = (("walk",), ("duck",)) if quick else (TRAINING_KINDS, NOVEL_KINDS)
    root = out / "dataset"
    paths = [root / who / f"{kind}.npz" for kind in (*train, *test)
             for who in ("source", "target")]
    paths += [root / "blender" / f"{who}_walk{ext}" for who in ("source", "target")
              for ext in (".pc2", ".obj")]
    paths += [root / name for name in ("pairs.json", "source_segmentation.json",
                                       "target_segmentation.json", "train_pairs.json")]
    paths += [out / "transfer" / f"{kind}{ext}" for kind in test
              for ext in (".pc2", ".obj", ".npz")]
    return paths + [out / "preview.png", out / "transfer.png"]


def _check_demo_outputs(out: Path, quick: bool, overwrite: bool) -> None:
    from sklmotion.io import check_file_target

    for path in demo_outputs(out, quick):
        folder = path.parent
        while not folder.exists():
            folder = folder.parent
        if not folder.is_dir():
            raise UsageError(f"--out {out}: {folder} is a file where the demo writes a folder")
        if path.parent.exists():
            try:
                check_file_target(path, overwrite)
            except OSError as exc:
                raise UsageError(f"--out {out}: {_as_options(str(exc))}") from None


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    _check_can_draw("the demo")
    _check_demo_folder(out, args.overwrite)
    _check_demo_outputs(out, args.quick, args.overwrite)
    out.mkdir(exist_ok=True)
    ctx = DemoContext(out=out, overwrite=args.overwrite, seed=args.seed, quick=args.quick)
    start = time.perf_counter()
    for i, (title, step) in enumerate(DEMO_STEPS, 1):
        ctx.log(f"[{i}/{len(DEMO_STEPS)}] {title} ...")
        t0 = time.perf_counter()
        step(ctx)
        ctx.timings[title] = time.perf_counter() - t0
        ctx.log(f"      done in {ctx.timings[title]:.1f} s")
    ctx.log(f"wrote {len(ctx.written)} files under {out} in {time.perf_counter() - start:.1f} s")
    return 0


# ------------------------------------------------------------------- own captures


def _resolve(base: Path, value, what: str) -> Path:
    if not isinstance(value, str) or not value:
        raise UsageError(f"{what} must be a path string; got {value!r}")
    path = Path(value)
    return path if path.is_absolute() else base / path


def _load_segmentation(spec, base: Path, n_vertices: int, faces, where: str):
    """A segmentation from the pairs file: inline dict or a path to a JSON file.

    ``where`` (``"PAIRS.json: source_segmentation"``) starts every error message; the
    segmentation file's path is added when it is one.
    """
    from sklmotion.segmentation import segment_from_curves, segment_from_labels

    if spec is None:
        return None
    if isinstance(spec, str):
        path = _resolve(base, spec, where)
        where = f"{where} {path}"
        try:
            spec = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"{where}: cannot read JSON ({exc})") from None
    if not isinstance(spec, dict) or "parents" not in spec or not (
            "curves" in spec or "labels" in spec):
        raise UsageError(f"{where} needs 'parents' and 'curves' or 'labels'")
    try:
        if "curves" in spec:
            if not isinstance(spec["curves"], dict):
                raise ValueError("'curves' must map each limb to [parent-side loop, "
                                 "child-side loop]")
            curves = {}
            for c, loops in spec["curves"].items():
                if not isinstance(loops, list) or len(loops) != 2:
                    raise ValueError(f"curves[{c!r}] must be [parent-side loop, child-side "
                                     "loop] (two lists of vertex ids)")
                curves[c] = tuple(np.asarray(loop, np.int64) for loop in loops)
            return segment_from_curves(n_vertices, faces, spec["parents"], curves)
        width = {"band_width": spec["band_width"]} if "band_width" in spec else {}
        return segment_from_labels(n_vertices, faces, spec["labels"], spec["parents"],
                                   **width)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{where}: {exc}") from None


def _frame_rate(value, what: str) -> float | None:
    """A frame rate from a JSON file: None, or a positive number."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            np.isfinite(value) and value > 0):
        raise UsageError(f"{what} must be a positive number of frames per second; got "
                         f"{value!r}")
    return float(value)


def _positive_float(text: str) -> float:
    """argparse type of ``--fps``: a positive finite number."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number; got {text!r}")
    return value


def _int_at_least(minimum: int) -> Callable[[str], int]:
    """argparse type: an integer no smaller than ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}; got {value}")
        return value

    return parse


def _n_jobs(text: str) -> int:
    """argparse type of ``--n-jobs``: a non-zero integer (negative: all cores but some)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value == 0:
        raise argparse.ArgumentTypeError(f"must be a non-zero integer (-1: all cores); got "
                                         f"{text!r}")
    return value


def _up_axis(text: str) -> str:
    """argparse type of ``--up-axis``: ``x``, ``y`` or ``z``, optionally signed."""
    from sklmotion.placement import check_up_axis

    try:
        check_up_axis(text)
    except ValueError:
        raise argparse.ArgumentTypeError("must be x, y or z, optionally signed "
                                         f"(--up-axis=-y); got {text!r}") from None
    return text


def _axis_name(up: np.ndarray) -> str:
    """``+z``, ``-y``, ... for a coordinate axis, else the vector."""
    axis = int(np.argmax(np.abs(up)))
    if np.isclose(abs(up[axis]), 1.0):
        return ("+" if up[axis] > 0 else "-") + "xyz"[axis]
    return np.array2string(np.asarray(up), precision=3)


def _note_assumed_fps(sequence, what: str, remedy: str) -> None:
    """Say on stderr when a sequence's frame rate is the default, not a stored one."""
    if sequence.metadata.get("fps_from") == "default":
        print(f"note: {what} stores no frame rate; assuming {sequence.fps:g} fps ({remedy} "
              "if that is wrong)", file=sys.stderr, flush=True)


_PAIRS_FILE_KEYS = ("pairs", "source_fps", "target_fps", "source_segmentation",
                    "target_segmentation")
_PAIR_KEYS = ("source", "target", "keyposes", "source_fps", "target_fps")


def _check_keys(spec: dict, known: tuple[str, ...], where: str) -> None:
    """Refuse keys a pairs file does not use: a misspelt one would be ignored silently
    (a misspelt segmentation key would fit without parts)."""
    unknown = [key for key in spec if key not in known]
    if unknown:
        import difflib

        close = difflib.get_close_matches(unknown[0], known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"{where}: unknown key {unknown[0]!r}{hint}; the keys are "
                         f"{', '.join(known)}")


def load_pairs_file(path: str | os.PathLike) -> dict:
    """Read a training description for ``sklmotion fit``.

    The JSON file holds ``{"pairs": [{"source": PATH, "target": PATH, "keyposes":
    [[i_s, i_t], ...]}, ...], "source_segmentation": SEG, "target_segmentation": SEG}``.
    Paths (sequence folders of OBJ/PLY/OFF frames, ``.npz``, ``.pc2``) are relative to
    the file. Keyposes are frame indices counted from 0 in the loaded order: in a folder
    the first file (natural order) is frame 0 whatever number its name carries.
    ``"source_fps"`` and ``"target_fps"`` (optional, at the top level for all pairs or in
    a pair for its own sequences) give the frame rates of captures that store none (frame
    folders without ``sequence.json``; otherwise 25 is assumed) and override stored ones.
    ``SEG`` (optional, both or neither) is a path to a JSON file or an inline object:
    ``{"parents": {"torso": null, "left_arm": "torso", ...}, "curves": {"left_arm":
    [[parent-side loop vertex ids], [child-side loop vertex ids]], ...}}``
    or ``{"parents": ..., "labels": [part name per vertex], "band_width": 2}``.
    Other keys are refused (a misspelt key would otherwise be ignored).

    Returns
    -------
    dict with ``source``, ``target`` (lists of MeshSequence), ``keyposes`` and the two
    segmentations (None when not given).
    """
    from sklmotion.io import load_sequence

    path = Path(path)
    try:
        spec = json.loads(path.read_text())
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path} is not valid JSON: {exc}") from None
    pairs = spec.get("pairs") if isinstance(spec, dict) else None
    if not isinstance(pairs, list) or not pairs:
        raise UsageError(f"{path}: needs a non-empty list 'pairs' of "
                         "{source, target, keyposes} objects")
    _check_keys(spec, _PAIRS_FILE_KEYS, str(path))
    base = path.parent
    out = {"source": [], "target": [], "keyposes": []}
    default_fps = {who: _frame_rate(spec.get(f"{who}_fps"), f"{path}: {who}_fps")
                   for who in ("source", "target")}
    for k, pair in enumerate(pairs):
        if not isinstance(pair, dict) or not {"source", "target", "keyposes"} <= set(pair):
            raise UsageError(f"{path}: pairs[{k}] needs 'source', 'target' and 'keyposes'")
        _check_keys(pair, _PAIR_KEYS, f"{path}: pairs[{k}]")
        for who in ("source", "target"):
            fps = _frame_rate(pair.get(f"{who}_fps"), f"{path}: pairs[{k}].{who}_fps")
            seq = load_sequence(_resolve(base, pair[who], f"{path}: pairs[{k}].{who}"),
                                fps=default_fps[who] if fps is None else fps)
            first = out[who][0] if out[who] else seq
            if seq.n_vertices != first.n_vertices:
                raise UsageError(
                    f"{path}: pairs[{k}].{who} {pair[who]} has {seq.n_vertices} vertices, "
                    f"pairs[0].{who} {pairs[0][who]} has {first.n_vertices}: every {who} "
                    "capture must be one mesh of the same person")
            out[who].append(seq)
        keys = np.asarray(pair["keyposes"])
        if keys.ndim != 2 or keys.shape[1] != 2 or not np.issubdtype(keys.dtype, np.integer):
            raise UsageError(f"{path}: pairs[{k}].keyposes must be a list of [source frame, "
                             "target frame] integer pairs")
        for column, who in enumerate(("source", "target")):
            n_frames = out[who][-1].n_frames
            outside = np.flatnonzero((keys[:, column] < 0) | (keys[:, column] >= n_frames))
            if outside.size:
                j = int(outside[0])
                raise UsageError(
                    f"{path}: pairs[{k}].keyposes[{j}] {keys[j].tolist()}: {who} frame "
                    f"{keys[j, column]} is out of range; {pair[who]} has {n_frames} frames "
                    f"(0 to {n_frames - 1}: frames count from 0, the first file is 0 "
                    "whatever its number)")
        out["keyposes"].append(keys)
    given = [who for who in ("source", "target") if spec.get(f"{who}_segmentation") is not None]
    if len(given) == 1:
        other = "target" if given == ["source"] else "source"
        raise UsageError(f"{path}: {given[0]}_segmentation is given but not "
                         f"{other}_segmentation; give both, or neither (whole-body transfer)")
    for who in ("source", "target"):
        first = out[who][0]
        out[f"{who}_segmentation"] = _load_segmentation(
            spec.get(f"{who}_segmentation"), base, first.n_vertices, first.faces,
            f"{path}: {who}_segmentation")
    return out


def _as_options(message: str) -> str:
    """An error of :mod:`sklmotion.io` in the command line's words (options, not keywords)."""
    message = message.replace("pass overwrite=True", "pass --overwrite")
    return re.sub(r"format='(\w+)'", r"--format \1", message)


def _check_outputs(outputs: list[tuple[str, Path, str]], inputs: list[Path],
                   overwrite: bool, sequence_format: str | None = None) -> None:
    """Refuse, before any work, every output that could not be written.

    ``outputs`` are ``(option, path, kind)`` with kind ``"sequence"`` (a folder, .npz or
    .pc2 + .obj, as :func:`~sklmotion.io.save_sequence` writes in ``sequence_format``) or
    ``"file"``. An output may not be one of the ``inputs`` nor another output, even with
    ``--overwrite``.
    """
    from sklmotion.io import check_file_target, check_sequence_target

    claimed: dict[Path, str] = {p.resolve(): "an input" for p in inputs}
    for option, path, kind in outputs:
        try:
            if kind == "sequence":
                written = check_sequence_target(path, overwrite, sequence_format)
                files = [written] + ([written.with_suffix(".obj")]
                                     if written.suffix.lower() == ".pc2" else [])
            else:
                files = [check_file_target(path, overwrite)]
        except (OSError, ValueError) as exc:
            raise UsageError(f"{option} {path}: {_as_options(str(exc))}") from None
        for file in files:
            other = claimed.get(file.resolve())
            if other is not None:
                raise UsageError(f"{option} {path} would write {file}, which is {other}; "
                                 "give another path")
            claimed[file.resolve()] = f"the output of {option}"


def run_fit(args: argparse.Namespace) -> int:
    from sklmotion.persistence import PICKLE_SUFFIXES, save_model
    from sklmotion.transfer import MotionTransfer

    model_path = Path(args.model)
    _check_outputs([("--model", model_path, "file")], [Path(args.pairs)], args.overwrite)
    data = load_pairs_file(args.pairs)
    for who in ("source", "target"):
        for seq in data[who]:
            _note_assumed_fps(seq, f"{who} {seq.metadata['source']}",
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
        target_segmentation=data["target_segmentation"])
    print(f"  {len(model.dense_)} dense frame pairs, fitted in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    placement = model.placement_
    if placement is not None:
        how = "given" if args.up_axis is not None else "found from the training frames; " \
            "--up-axis to set it"
        print(f"  up axis: source {_axis_name(placement.source_up_)}, target "
              f"{_axis_name(placement.target_up_)} ({how})", flush=True)
    save_model(model, model_path, overwrite=args.overwrite)
    pickled = model_path.suffix.lower() in PICKLE_SUFFIXES
    print(f"wrote {model_path}" + (" (a joblib pickle: `sklmotion transfer` loads it only "
                                   "with --trust-model; .skops is the safe format)"
                                   if pickled else ""))
    return 0


def run_transfer(args: argparse.Namespace) -> int:
    from sklmotion.io import load_sequence, save_sequence
    from sklmotion.persistence import load_model
    from sklmotion.transfer import MotionTransfer

    outputs = [("--out", Path(args.out), "sequence")]
    if args.preview:
        _check_can_draw("--preview")
        if Path(args.preview).suffix.lower() != ".png":
            raise UsageError(f"--preview {args.preview}: the preview is a PNG image; give a "
                             "name ending in .png")
        outputs.append(("--preview", Path(args.preview), "file"))
    _check_outputs(outputs, [Path(args.model), Path(args.input)], args.overwrite,
                   args.format)
    model = load_model(args.model, trust=args.trust_model)
    if not isinstance(model, MotionTransfer):
        raise UsageError(f"{args.model} holds a {type(model).__name__}, not a MotionTransfer")
    source = load_sequence(args.input, fps=args.fps)
    _note_assumed_fps(source, args.input, "give --fps")
    out = model.transfer(source, raw=args.raw)
    std = out.metadata.pop("posterior_std")
    blocks = out.metadata.pop("blocks")
    written = save_sequence(out, args.out, overwrite=args.overwrite, format=args.format)
    print(f"wrote {written}: {out.n_frames} frames of the target mesh "
          f"({out.n_vertices} vertices) at {out.fps:g} fps")
    worst = std.max(axis=0)
    print("posterior std (max over frames): " + ", ".join(
        f"{b} {w:.3g}" for b, w in zip(blocks, worst, strict=True)))
    if args.preview:
        from sklmotion.plotting import render_frames

        render_frames([source, out], frames=6, path=args.preview, overwrite=args.overwrite,
                      titles=["input (source)", "transferred (target)"])
        print(f"wrote {args.preview}")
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
        raise UsageError(f"--frame-map {path}: entry {i} is {m[i]:g}, not a frame of the "
                         f"truth ({truth.n_frames} frames: 0 to {last})")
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
    truth = load_sequence(args.truth, fps=args.truth_fps)
    _note_assumed_fps(source, args.input, "give --fps")
    _note_assumed_fps(truth, args.truth, "give --truth-fps")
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
    print(f"limb placement share: {100 * budget.placement_share:.0f}%")
    if args.frame_map is None:
        print(f"frame map: by the frame rates ({source.fps:g} -> {truth.fps:g} fps; the "
              f"input lasts {source.duration:.2f} s, the truth {truth.duration:.2f} s), so "
              "any difference in timing between the two performances counts as error; "
              "--frame-map gives the true correspondence")
    return 0


# ----------------------------------------------------------------------------- parser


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
    demo.add_argument("--seed", type=_int_at_least(0), default=0,
                      help="random_state of the dataset")
    demo.add_argument("--quick", action="store_true",
                      help="only the walk (training) and duck (test) pairs: a fast check")
    demo.set_defaults(func=run_demo)

    fit = sub.add_parser(
        "fit", help="fit a transfer model on your own paired captures",
        description="Fit a MotionTransfer model from a JSON file of training pairs "
                    "(see sklmotion.cli.load_pairs_file) and save it in the skops format.")
    fit.add_argument("pairs", help="JSON file listing the training pairs and keyposes")
    fit.add_argument("--model", required=True,
                     help="where to write the model: a .skops file (safe to share); a "
                          ".joblib/.pkl name writes a pickle instead, which loads only with "
                          "--trust-model")
    fit.add_argument("--n-components", type=_int_at_least(1), default=20,
                     help="PCA coefficients per body part (default 20)")
    fit.add_argument("--keypose-tolerance", type=_int_at_least(0), default=2,
                     help="frames a clicked keypose may be off; each is moved within that "
                          "to where the motions match best (default 2; 0: exact keyposes)")
    fit.add_argument("--up-axis", type=_up_axis,
                     help="up direction of both subjects' captures: x, y or z, optionally "
                          "signed (write --up-axis=-y); default: found from the training "
                          "frames (the axis the bodies are tallest along) and printed")
    fit.add_argument("--seed", type=_int_at_least(0), default=0, help="random_state")
    fit.add_argument("--n-jobs", type=_n_jobs, default=None,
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
    tr.add_argument("--fps", type=_positive_float,
                    help="frame rate of the input, for captures that store none (frame "
                         "folders without sequence.json; default 25) or to override it; "
                         "the output has the input's frame rate")
    tr.add_argument("--preview", help="also draw input and output frames into this .png")
    tr.add_argument("--raw", action="store_true",
                    help="skip part correction and stitching (the paper's raw output)")
    tr.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    tr.add_argument("--trust-model", action="store_true",
                    help="load a model holding types not known to be safe, or a joblib/"
                         "pickle file. Loading such a file runs any code its author put in "
                         "it: only for files from a source you trust")
    tr.set_defaults(func=run_transfer)

    ins = sub.add_parser(
        "inspect", help="error budget: which stage a transfer's error comes from",
        description="Transfer a source motion whose true target motion you have, and print "
                    "the error with each predicted block (rigid, each part, each limb's "
                    "placement) replaced by its true value, the representation floor and "
                    "the raw and corrected errors (sklmotion.evaluation.error_budget).")
    ins.add_argument("model", help="model written by 'sklmotion fit' (.skops)")
    ins.add_argument("input", help="source motion (folder of frames, .npz or .pc2)")
    ins.add_argument("truth", help="the same motion captured on the target subject")
    ins.add_argument("--fps", type=_positive_float,
                     help="frame rate of the input, when it stores none (default 25)")
    ins.add_argument("--truth-fps", type=_positive_float,
                     help="frame rate of the truth, when it stores none (default 25)")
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
