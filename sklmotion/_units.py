"""The units of a subject's captures: the power of ten that brings them to metres.

Private module: :func:`unit_scale_for` and :data:`PERSON_HEIGHT` are re-exported by
:mod:`sklmotion.transfer`.
"""

from __future__ import annotations

import numpy as np

from sklmotion.sequence import MeshSequence

__all__ = ["PERSON_HEIGHT", "unit_scale_for", "sequence_height", "scaled_sequence"]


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
