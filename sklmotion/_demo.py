"""``sklmotion demo``: the main job on the built-in data, as a list of steps (see
:mod:`sklmotion.cli`, which re-exports :data:`DEMO_STEPS`, :class:`DemoContext` and
:func:`demo_outputs`)."""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sklmotion._cli_errors import UsageError, as_options, check_can_draw
from sklmotion.sequence import MeshSequence

__all__ = ["DemoContext", "DEMO_STEPS", "demo_outputs", "run_demo"]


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
    from sklmotion._io_mesh import obj_bytes
    from sklmotion.io import atomic_write, save_segmentation, save_sequence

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
        ctx.written.append(save_segmentation(subject.segmentation,
                                             root / f"{who}_segmentation.json", ctx.overwrite))
        rest = root / f"{who}_rest.obj"
        atomic_write(rest, lambda fh, s=subject: fh.write(obj_bytes(s.vertices, s.faces)),
                     ctx.overwrite)
        ctx.written.append(rest)
    fit_spec = {"pairs": [{"source": f"source/{p.kind}.npz", "target": f"target/{p.kind}.npz",
                           "keyposes": p.keyposes.tolist()} for p in ds.train],
                "source_segmentation": "source_segmentation.json",
                "target_segmentation": "target_segmentation.json",
                "source_rest": "source_rest.obj", "target_rest": "target_rest.obj"}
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
    # the mirror images of the training pairs, from the subjects' rest poses; not in the
    # quick demo, whose one walk is its own mirror image but for the phase
    rests = {} if ctx.quick else dict(source_rest=ds.source.vertices,
                                      target_rest=ds.target.vertices)
    ctx.model = MotionTransfer(random_state=ctx.seed, mirror=False if ctx.quick else "auto").fit(
        [p.source for p in ds.train], [p.target for p in ds.train],
        [p.keyposes for p in ds.train], source_segmentation=ds.source.segmentation,
        target_segmentation=ds.target.segmentation, **rests)
    dense = ctx.model.dense_
    ctx.log(f"  {len(dense)} dense frame pairs from {int(dense.is_keypose.sum())} keyposes "
            f"over {len(ds.train)} training pairs"
            f"{' and their mirror images' if ctx.model.mirrored_ else ''}; one Gaussian "
            "process per block "
            f"({', '.join(ctx.model.regressor_.block_names_)})")


def _step_transfer(ctx: DemoContext) -> None:
    from sklmotion.io import save_sequence
    from sklmotion.metrics import shape_rmse, vertex_rmse

    folder = ctx.out / "transfer"
    folder.mkdir(exist_ok=True)
    ctx.log("  motion        shape RMSE raw -> full (m)   placed RMSE (m)   part std (m)   "
            "limb std (deg)")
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
                f"{_mean_std(out.metadata['shape_std']):.4f}         "
                f"{_mean_std(out.metadata['limb_angle_std']):4.1f}   ({rate:.0f} frames/s)")
        ctx.log(_placement_summary(ctx.model, out, truth))
        out.metadata.clear()
        pc2 = save_sequence(out, folder / f"{pair.kind}.pc2", overwrite=ctx.overwrite)
        ctx.written += [pc2, pc2.with_suffix(".obj"),
                        save_sequence(out, folder / f"{pair.kind}.npz", overwrite=ctx.overwrite)]
    ctx.log(f"  shape RMSE: after a rigid alignment per frame; placed RMSE: as placed in the "
            f"world; part std, limb std: the model's own expected deviation of the part "
            f"shapes (RMS over their vertices) and of the limbs' rotations relative to the "
            f"torso, its posterior std calibrated on training motions held out (root mean "
            f"square over parts and frames); skating: mean horizontal speed of the feet while "
            f"the source's feet are in contact; floor: lowest vertex's distance to the ground "
            f"under the true target then. Sequences in {folder}")


def _mean_std(per_part: dict) -> float:
    """Root mean square over parts and frames (NaN without any)."""
    if not per_part:
        return float("nan")
    return float(np.sqrt(np.mean([np.mean(v ** 2) for v in per_part.values()])))


def _placement_summary(model, out, truth) -> str:
    from sklmotion.evaluation import placement_metrics

    # the ground is where the true target's lowest vertex is (the stairs are not flat)
    m = placement_metrics(model, out, truth)
    if not m:
        return "                (placement='integrated': no contact metrics)"
    return (f"                feet skating {m['foot_skating']:.3f} m/s, floor error "
            f"{1000 * m['floor_error']:.0f} mm ({100 * m['contact_share']:.0f}% contact frames)")


def truth_at_source_frames(pair) -> MeshSequence:
    """The true target frame of each source frame of a dataset ``pair``, as a sequence
    at the source's frame rate (its frame ``i`` shows the moment of source frame ``i``,
    so drawn frames are labelled with the source's times)."""
    picked = pair.target[pair.correspondence]
    return MeshSequence(picked.vertices, picked.faces, fps=pair.source.fps,
                        name=picked.name, metadata=picked.metadata)


def _step_transfer_preview(ctx: DemoContext) -> None:
    from sklmotion.plotting import render_frames

    pair = ctx.dataset.test[0]
    out = ctx.transferred[pair.kind]
    truth = truth_at_source_frames(pair)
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
                                       "target_segmentation.json", "source_rest.obj",
                                       "target_rest.obj", "train_pairs.json")]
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
                raise UsageError(f"--out {out}: {as_options(str(exc))}") from None


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    check_can_draw("the demo")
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

