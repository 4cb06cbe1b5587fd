"""The units of a subject's captures: the power of ten that brings them to metres.

Private module: :func:`unit_scale_for` and :data:`PERSON_HEIGHT` are re-exported by
:mod:`sklmotion.transfer`.
"""

from __future__ import annotations

import numpy as np

from sklmotion.sequence import MeshSequence

__all__ = ["PERSON_HEIGHT", "unit_scale_for", "sequence_height", "scaled_sequence",
           "check_source_size"]


#: Height of the people the defaults were set for, in the captures' units (metres).
PERSON_HEIGHT = 1.7


def unit_scale_for(sequences) -> float:
    """Power of ten that brings a subject's captures to the size of a person in metres.

    The subject's height is the largest extent of the first frame of each sequence
    (median over the sequences); the result is ``10 ** -k`` for the integer ``k``
    nearest ``log10(height / PERSON_HEIGHT)``: 1 for anything 0.54 to 5.4 units tall
    (people in metres are left exactly as they are), 0.01 for centimetres, 0.001 for
    millimetres.

    Examples
    --------
    >>> from sklmotion.datasets import make_subject
    >>> from sklmotion.sequence import MeshSequence
    >>> person = make_subject(800, random_state=0)
    >>> unit_scale_for([MeshSequence(person.vertices, person.faces)])
    1.0
    >>> unit_scale_for([MeshSequence(person.vertices * 1000, person.faces)])  # millimetres
    0.001
    """
    height = float(np.median([sequence_height(seq) for seq in sequences]))
    if not np.isfinite(height) or height <= 0:
        return 1.0
    return float(10.0 ** -np.round(np.log10(height / PERSON_HEIGHT)))


def sequence_height(seq: MeshSequence) -> float:
    """Largest extent of the first frame."""
    return float(np.ptp(np.asarray(seq.vertices[0], dtype=float), axis=0).max())


def scaled_sequence(seq: MeshSequence, scale: float) -> MeshSequence:
    if scale == 1.0:
        return seq
    return MeshSequence(seq.vertices * scale, seq.faces, fps=seq.fps, name=seq.name,
                        metadata=dict(seq.metadata))


def check_source_size(model, sequence: MeshSequence, what: str) -> None:
    """Refuse a source motion 5 or more times larger or smaller than the captures ``model``
    (a fitted :class:`~sklmotion.MotionTransfer`) was trained on: the same person stored
    in another unit (millimetres for a model fitted on metres) passes every mesh check
    and transfers as garbage. ``what`` names the motion in the message.

    The training size is ``source_size_`` (the training frames' largest extent, in model
    units), or for a model saved before it its placement's ``source_height_``; without
    either nothing is checked.
    """
    trained = getattr(model, "source_size_", None) or getattr(
        getattr(model, "placement_", None), "source_height_", None)
    if not trained:
        return
    scale = getattr(model, "source_unit_scale_", 1.0)
    size = sequence_height(sequence)
    ratio = size * scale / trained
    if not 0.2 < ratio < 5:
        raise ValueError(
            f"{what} is {ratio:.3g} times the size of the source captures this model was "
            f"trained on ({size:.4g} units against {trained / scale:.4g}): the same person "
            f"in another unit (e.g. millimetres for a model fitted on metres)? Convert "
            f"captures in other units to those of the training captures")
