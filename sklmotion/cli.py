"""The ``sklmotion`` command line.

``sklmotion demo --out DIR`` runs the main job on the built-in data, as a list of steps
(:data:`DEMO_STEPS`): build the default transfer dataset, write it under ``DIR/dataset``
(one ``.npz`` per subject and motion, the pairs' keyposes and ground truth in
``pairs.json``, the walk of both subjects as Blender ``.pc2`` + ``.obj``) and save a
preview picture ``DIR/preview.png``. Later steps (the transfer itself) append to the list.

Exit codes: 0 success, 1 a failure while running, 2 a usage error (bad arguments, an
output folder that is not empty without ``--overwrite``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["main", "build_parser", "DemoContext", "DEMO_STEPS", "UsageError"]


class UsageError(Exception):
    """A mistake in how the command was called (exit code 2)."""


@dataclass
class DemoContext:
    """State shared by the demo steps."""

    out: Path
    overwrite: bool = False
    seed: int = 0
    quick: bool = False
    dataset: object = None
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
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass --overwrite to replace it")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
    n_seq = 2 * len(ds.train + ds.test)
    ctx.log(f"  {n_seq} sequences in {root}/source and {root}/target (.npz), keyposes and "
            f"ground truth in {pairs_path.name}, the walk as Blender .pc2 + .obj in "
            f"{root / 'blender'}")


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


#: The demo, in order: (title, step). Each step reads and extends the context.
DEMO_STEPS: list[tuple[str, Callable[[DemoContext], None]]] = [
    ("build the default transfer dataset", _step_build_dataset),
    ("write the dataset", _step_write_dataset),
    ("draw a preview", _step_preview),
]


def _check_output(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise UsageError(f"--out {out} exists and is not empty; pass --overwrite to write "
                         "into it (files of the same names are replaced, others kept)")
    if not out.exists() and not out.parent.exists():
        raise UsageError(f"--out {out}: its parent folder {out.parent} does not exist")


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    _check_output(out, args.overwrite)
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
    demo.add_argument("--seed", type=int, default=0, help="random_state of the dataset")
    demo.add_argument("--quick", action="store_true",
                      help="only the walk (training) and duck (test) pairs: a fast check")
    demo.set_defaults(func=run_demo)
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
        return args.func(args)
    except UsageError as exc:
        print(f"sklmotion {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"sklmotion {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
