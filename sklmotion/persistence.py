"""Saving and loading fitted models: skops files by default, pickles only when trusted.

A pickle (what ``joblib.dump`` writes) is a program: loading one runs whatever code its
author put in it. A model file received from someone else must therefore not be a
pickle. :func:`save_model` writes the `skops <https://skops.readthedocs.io>`_ format
(``skops.io``), a zip of arrays and a JSON description of the objects; :func:`load_model`
rebuilds the objects from it and refuses any type that is not known to be safe, naming
it. Known to be safe (:func:`is_trusted_type`) are the classes defined in sklmotion
(found by importing the named class and checking where it is defined, so classes added
to sklmotion later are trusted without a list to maintain), scikit-learn's estimators
and kernels, SciPy's sparse matrices, NumPy's scalar types, and a few standard
containers; skops itself trusts NumPy arrays and the basic Python types. Functions and
other classes are refused: a skops file that holds, say, a custom kernel function loads
only with ``trust=True``.

joblib/pickle files are still written for a path ending in ``.joblib``, ``.pkl`` or
``.pickle`` and loaded with ``trust=True`` only (the command line's ``--trust-model``).

Every problem raises :class:`ModelFileError` (a ``ValueError``) naming the file:
:class:`UntrustedModelError` for a refusal, plain :class:`ModelFileError` for a file that
is empty, truncated or not a model file at all.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

__all__ = ["save_model", "load_model", "model_untrusted_types", "is_trusted_type",
           "ModelFileError", "UntrustedModelError", "TRUSTED_PACKAGES", "PICKLE_SUFFIXES"]

#: Packages some of whose classes a model file may hold without ``trust=True`` (see
#: :func:`is_trusted_type`).
TRUSTED_PACKAGES = ("sklmotion", "sklearn", "numpy", "scipy")
#: Suffixes :func:`save_model` writes as joblib pickles (anything else: skops).
PICKLE_SUFFIXES = (".joblib", ".pkl", ".pickle")
# Standard-library types with no behaviour on load beyond holding data.
_SAFE_BUILTIN_TYPES = frozenset({
    "builtins.slice", "builtins.range", "builtins.complex", "builtins.frozenset",
    "builtins.bytes", "builtins.bytearray",
    "collections.OrderedDict", "collections.defaultdict",
})
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
# Protocol 2+ pickles start with PROTO (0x80); joblib may compress them (zlib, gzip,
# bz2, xz, lzma, lz4).
_PICKLE_MAGIC = (b"\x80", b"x", b"\x1f\x8b", b"BZh", b"\xfd7zXZ", b"\x5d\x00\x00", b"\x04\"M\x18")


class ModelFileError(ValueError):
    """A model file cannot be read; the message names the file and the problem."""


class UntrustedModelError(ModelFileError):
    """A model file holds types that are not known to be safe to load."""


def _resolve_class(name: str) -> type | None:
    """The class ``name`` names, if it is one defined under that very name."""
    parts = name.split(".")
    for split in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        try:
            for attr in parts[split:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        if isinstance(obj, type) and f"{obj.__module__}.{obj.__qualname__}" == name:
            return obj
        return None
    return None


def is_trusted_type(name: str) -> bool:
    """Whether the skops type name ``name`` (``"module.QualName"``) is safe to rebuild.

    skops rebuilds an object either without calling its ``__init__`` (then sets its
    state) or by calling its class with arguments from the file, so a class is safe
    when neither runs code chosen by the file's author. Trusted are:

    * every class defined in sklmotion (the name must resolve, by importing its module,
      to a class whose own module and qualified name are ``name``; so classes added
      later are trusted without a list to maintain). Their ``__init__`` only stores
      parameters (the scikit-learn convention) or validates data;
    * scikit-learn estimators and Gaussian process kernels (same convention);
    * SciPy sparse matrices and arrays, NumPy scalar types and dtypes;
    * a few standard containers (``slice``, ``OrderedDict``, ...).

    Anything else is refused, including functions and the other classes of these
    packages: ``numpy.memmap`` or ``scipy.io.FortranFile`` called with arguments from
    a file would open (and truncate) a file named by it.

    Examples
    --------
    >>> is_trusted_type("sklmotion.transfer.MotionTransfer")
    True
    >>> is_trusted_type("builtins.eval"), is_trusted_type("os.system")
    (False, False)
    >>> is_trusted_type("numpy.load"), is_trusted_type("numpy.memmap")
    (False, False)
    """
    if name in _SAFE_BUILTIN_TYPES:
        return True
    if name.split(".")[0] not in TRUSTED_PACKAGES:
        return False
    cls = _resolve_class(name)
    if cls is None:
        return False
    package = cls.__module__.split(".")[0]
    if package == "sklmotion":
        return True
    if package == "sklearn":
        from sklearn.base import BaseEstimator
        from sklearn.gaussian_process.kernels import Hyperparameter, Kernel

        return issubclass(cls, (BaseEstimator, Kernel, Hyperparameter))
    if package == "scipy":
        import scipy.sparse

        return issubclass(cls, (scipy.sparse.spmatrix, scipy.sparse.sparray))
    if package == "numpy":
        import numpy as np

        return issubclass(cls, (np.generic, np.dtype))
    return False


def _head(path: Path, n: int = 8) -> bytes:
    with open(path, "rb") as fh:
        return fh.read(n)


def _check_readable(path: Path) -> bytes:
    if not path.exists():
        raise FileNotFoundError(f"model file not found: {path}")
    if path.is_dir():
        raise ModelFileError(f"{path} is a folder, not a model file")
    head = _head(path)
    if not head:
        raise ModelFileError(f"{path} is empty (0 bytes), not a model file")
    return head


def _skops_types(path: Path) -> list[str]:
    """Every type name skops itself does not trust in the skops file ``path``."""
    import skops.io as sio

    head = _check_readable(path)
    if not head.startswith(_ZIP_MAGIC):
        raise ModelFileError(f"{path} is not a skops model file")
    try:
        return sio.get_untrusted_types(file=path)
    except Exception as exc:  # BadZipFile, KeyError, JSON errors from a damaged file
        raise ModelFileError(f"{path}: cannot read the skops model file, it is truncated "
                             f"or damaged ({type(exc).__name__}: {exc})") from None


def model_untrusted_types(path: str | os.PathLike) -> list[str]:
    """The types in the skops file ``path`` that :func:`is_trusted_type` does not trust.

    Raises :class:`ModelFileError` when ``path`` is not a readable skops file.
    """
    return [name for name in _skops_types(Path(path)) if not is_trusted_type(name)]


def save_model(model, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write a fitted model to ``path`` atomically (never a partial file at ``path``).

    Parameters
    ----------
    model : object
        Usually a fitted :class:`~sklmotion.transfer.MotionTransfer`.
    path : str or path-like
        ``*.joblib``, ``*.pkl`` or ``*.pickle``: a joblib pickle (loadable only with
        ``trust=True``); any other name: a skops file (``.skops`` is the convention).
    overwrite : bool, default=False
        Replace an existing file (``FileExistsError`` otherwise).

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from sklmotion.rigid import RigidDisplacementEncoder
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "encoder.skops"
    >>> _ = save_model(RigidDisplacementEncoder(), path)
    >>> load_model(path)
    RigidDisplacementEncoder()
    """
    from sklmotion.io import atomic_write

    path = Path(path)
    if path.suffix.lower() in PICKLE_SUFFIXES:
        import joblib

        return atomic_write(path, lambda fh: joblib.dump(model, fh), overwrite=overwrite)
    import skops.io as sio

    return atomic_write(path, lambda fh: sio.dump(model, fh), overwrite=overwrite)


def load_model(path: str | os.PathLike, trust: bool = False):
    """Load a model written by :func:`save_model` (or by ``joblib.dump``).

    Parameters
    ----------
    path : str or path-like
        A skops file, or with ``trust=True`` a joblib/pickle file (the format is read
        from the file's first bytes, not its name).
    trust : bool, default=False
        Load types that are not known to be safe, and pickles. **Only for files whose
        author you trust**: a pickle runs arbitrary code while it loads.

    Returns
    -------
    object

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    UntrustedModelError
        Without ``trust``: a pickle, or a skops file holding types not trusted (named).
    ModelFileError
        An empty, truncated or damaged file, or not a model file.
    """
    path = Path(path)
    head = _check_readable(path)
    if head.startswith(_ZIP_MAGIC):
        import skops.io as sio

        listed = _skops_types(path)
        untrusted = [name for name in listed if not is_trusted_type(name)]
        if untrusted and not trust:
            raise UntrustedModelError(
                f"{path} holds types that are not known to be safe to load: "
                f"{', '.join(untrusted)}; loading them can run code from the file. Pass "
                "trust=True (--trust-model) only if you trust where the file came from")
        try:
            return sio.load(path, trusted=listed)
        except Exception as exc:
            raise ModelFileError(f"{path}: cannot load the skops model file ({type(exc).__name__}"
                                 f": {exc})") from None
    if not head.startswith(_PICKLE_MAGIC):
        raise ModelFileError(
            f"{path} is not a model file (neither skops nor joblib/pickle; it starts with "
            f"{head!r})")
    if not trust:
        raise UntrustedModelError(
            f"{path} is a joblib/pickle file: loading it runs any code its author put in it. "
            "Re-save the model as .skops, or pass trust=True (--trust-model) only if you "
            "trust where the file came from")
    import joblib

    try:
        return joblib.load(path)
    except Exception as exc:  # EOFError, UnpicklingError, ValueError from a damaged file
        raise ModelFileError(f"{path}: cannot load the joblib/pickle model file, it is "
                             f"truncated or damaged ({type(exc).__name__}: {exc})") from None
