"""The command line's argument types and its checks of inputs and outputs, made before
any work: argparse types of the numeric and axis options, the notes on assumed frame
rates and units, the source motion checked against the model, every output checked to
be writable. Private module, used by :mod:`sklmotion.cli`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sklmotion._cli_errors import UsageError, as_options

__all__ = ["positive_float", "non_negative_float", "int_at_least", "n_jobs_count",
           "up_axis_name", "axis_name", "note_assumed_fps", "source_fps_from_model",
           "check_source_units", "check_source_mesh", "check_outputs", "note_unit_scale"]


def positive_float(text: str) -> float:
    """argparse type of ``--fps``: a positive finite number."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number; got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number, zero or more."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a number, zero or more; got {text!r}")
    return value


def int_at_least(minimum: int) -> Callable[[str], int]:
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


def n_jobs_count(text: str) -> int:
    """argparse type of ``--n-jobs``: a non-zero integer (negative: all cores but some)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value == 0:
        raise argparse.ArgumentTypeError(f"must be a non-zero integer (-1: all cores); got "
                                         f"{text!r}")
    return value


def up_axis_name(text: str) -> str:
    """argparse type of ``--up-axis``: ``x``, ``y`` or ``z``, optionally signed."""
    from sklmotion.placement import check_up_axis

    try:
        check_up_axis(text)
    except ValueError:
        raise argparse.ArgumentTypeError("must be x, y or z, optionally signed "
                                         f"(--up-axis=-y); got {text!r}") from None
    return text


def axis_name(up: np.ndarray) -> str:
    """``+z``, ``-y``, ... for a coordinate axis, else the vector."""
    axis = int(np.argmax(np.abs(up)))
    if np.isclose(abs(up[axis]), 1.0):
        return ("+" if up[axis] > 0 else "-") + "xyz"[axis]
    return np.array2string(np.asarray(up), precision=3)


def note_assumed_fps(sequence, what: str, remedy: str) -> None:
    """Say on stderr when a sequence's frame rate is the default, not a stored one."""
    if sequence.metadata.get("fps_from") == "default":
        print(f"note: {what} stores no frame rate; assuming {sequence.fps:g} fps ({remedy} "
              "if that is wrong)", file=sys.stderr, flush=True)


def source_fps_from_model(source, model, what: str) -> None:
    """A source motion storing no frame rate is taken at the rate of the model's training
    source motions (the travel is placed per frame, so the rate changes the motion), and
    the command says so."""
    if source.metadata.get("fps_from") != "default":
        return
    fps = getattr(model, "source_fps_", None)  # models fitted before it was recorded
    if fps is None:
        note_assumed_fps(source, what, "give --fps")
        return
    source.fps = float(fps)
    print(f"note: {what} stores no frame rate; assuming {source.fps:g} fps, the source's in "
          "the model's training captures (give --fps if that is wrong)", file=sys.stderr,
          flush=True)


def check_source_units(source, model, what: str) -> None:
    """The model's own size check (:func:`sklmotion._units.check_source_size`), naming the
    input file."""
    from sklmotion._units import check_source_size

    try:
        check_source_size(model, source, what)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_source_mesh(source, model, what: str, model_path: str) -> None:
    """Refuse, naming the input, a motion that is not on the model's source mesh; a
    capture of the target subject is said to be one (a model transfers one way)."""
    n_source = getattr(model, "n_source_vertices_", None)
    if n_source is None or source.n_vertices == n_source:
        check_source_units(source, model, what)
        return  # the model's own check compares the connectivity too
    if source.n_vertices == model.target_parts_.n_vertices_ and np.array_equal(
            source.faces, model.target_faces_):
        raise UsageError(f"{what} is a motion of the target subject of {model_path} (its "
                         f"mesh, {source.n_vertices} vertices): give a motion of the source "
                         f"subject ({n_source} vertices); a model transfers one way, fit "
                         "another with source and target swapped for the other")
    raise UsageError(f"{what} has {source.n_vertices} vertices; the source subject of "
                     f"{model_path} has {n_source} (a capture of another person?)")


def check_outputs(outputs: list[tuple[str, Path, str]], inputs: list[Path],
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
            raise UsageError(f"{option} {path}: {as_options(str(exc))}") from None
        for file in files:
            other = claimed.get(file.resolve())
            if other is not None:
                raise UsageError(f"{option} {path} would write {file}, which is {other}; "
                                 "give another path")
            claimed[file.resolve()] = f"the output of {option}"


_UNIT_NAMES = {1e-3: "millimetres", 1e-2: "centimetres", 1e-1: "decimetres"}


def note_unit_scale(model) -> None:
    """Say how the model brought each subject's captures to metres, when it did."""
    for who in ("source", "target"):
        scale = getattr(model, f"{who}_unit_scale_", 1.0)
        if scale != 1.0:
            unit = next((n for s, n in _UNIT_NAMES.items() if np.isclose(scale, s)),
                        "another unit")
            print(f"  {who} captures read as {unit}: the model works on them times "
                  f"{scale:g} (a person in metres); outputs are in the target captures' "
                  "units", flush=True)
