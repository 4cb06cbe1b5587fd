"""One parameter check for every sklmotion estimator.

scikit-learn has the same idea (``_parameter_constraints`` with ``Interval`` and
``StrOptions``), but ``sklearn.utils._param_validation`` is private and its maintainers
keep the right to change it without deprecation, so sklmotion has its own small version.
An estimator lists its rules in a class attribute and calls :func:`check_params` at the
start of ``fit``::

    _param_rules = {"n_neighbors": [Interval(numbers.Integral, 1, None)],
                    "placement": [Options("rigid", "none")],
                    "progress": [None, Bool()]}

Each parameter must satisfy one of its rules. Booleans are never integers or floats
here (``n_neighbors=True`` is refused, although ``isinstance(True, int)``).
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["Bool", "InstanceOf", "Interval", "InvalidParameterError", "Options",
           "check_params"]


class InvalidParameterError(ValueError, TypeError):
    """A constructor parameter has a value or type the estimator does not accept.

    Subclasses both ``ValueError`` and ``TypeError``, as scikit-learn's error of the
    same name does, so callers catching either keep working.
    """


def _is_bool(value) -> bool:
    return isinstance(value, bool | np.bool_)


class Interval:
    """Numbers of one kind between two bounds (None: unbounded on that side).

    Parameters
    ----------
    kind : numbers.Integral or numbers.Real
        Integral accepts Python and numpy integers; Real also accepts floats.
    left, right : number or None
    closed : {"both", "left", "right", "neither"}, default="both"
        Which bounds belong to the interval.
    """

    def __init__(self, kind, left=None, right=None, closed: str = "both"):
        self.kind, self.left, self.right, self.closed = kind, left, right, closed

    def accepts(self, value) -> bool:
        if _is_bool(value) or not isinstance(value, self.kind):
            return False
        if self.kind is numbers.Real and not np.isfinite(value) and \
                (self.left is not None or self.right is not None):
            return False
        left_in = self.closed in ("both", "left")
        right_in = self.closed in ("both", "right")
        if self.left is not None and not (value >= self.left if left_in else value > self.left):
            return False
        return self.right is None or (value <= self.right if right_in else value < self.right)

    def __str__(self) -> str:
        noun = "an int" if self.kind is numbers.Integral else "a float"
        left_in = self.closed in ("both", "left")
        right_in = self.closed in ("both", "right")
        if self.left is not None and self.right is not None:
            return (f"{noun} in {'[' if left_in else '('}{self.left}, {self.right}"
                    f"{']' if right_in else ')'}")
        if self.left is not None:
            return f"{noun} {'>=' if left_in else '>'} {self.left}"
        if self.right is not None:
            return f"{noun} {'<=' if right_in else '<'} {self.right}"
        return noun


class Options:
    """One of a few allowed values (compared by type and value: ``1`` is not ``True``)."""

    def __init__(self, *values):
        self.values = values

    def accepts(self, value) -> bool:
        return any(type(value) is type(v) and value == v for v in self.values) or \
            any(isinstance(value, str) and isinstance(v, str) and value == v
                for v in self.values)

    def __str__(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


class Bool:
    """``True`` or ``False`` (Python or numpy booleans), not 0 or 1."""

    def accepts(self, value) -> bool:
        return _is_bool(value)

    def __str__(self) -> str:
        return "a bool"


class InstanceOf:
    """An instance of a type (or tuple of types), described in messages by ``name``."""

    def __init__(self, types, name: str):
        self.types, self.name = types, name

    def accepts(self, value) -> bool:
        return isinstance(value, self.types)

    def __str__(self) -> str:
        return self.name


class _Callable:
    def accepts(self, value) -> bool:
        return callable(value)

    def __str__(self) -> str:
        return "a callable"


def _as_rule(rule):
    if rule is None:
        return Options(None)
    if rule is callable:
        return _Callable()
    return rule


def _describe(rules) -> str:
    words = ["None" if r is None else str(_as_rule(r)) for r in rules]
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def check_params(estimator, rules: dict | None = None) -> None:
    """Raise :class:`InvalidParameterError` for a parameter that breaks all its rules.

    Parameters
    ----------
    estimator : object
        Its attributes are the parameters to check.
    rules : dict of str to list, optional
        Parameter name -> accepted rules (``Interval``, ``Options``, ``Bool``,
        ``InstanceOf``, ``None`` for None, the builtin ``callable`` for any callable).
        Default: the estimator's ``_param_rules`` class attribute.

    Raises
    ------
    InvalidParameterError
        Naming the estimator, the parameter, what it accepts and the value given.
    """
    rules = type(estimator)._param_rules if rules is None else rules
    for name, accepted in rules.items():
        value = getattr(estimator, name)
        if not any(_as_rule(rule).accepts(value) for rule in accepted):
            raise InvalidParameterError(
                f"{type(estimator).__name__}: {name} must be {_describe(accepted)}; "
                f"got {value!r}")
