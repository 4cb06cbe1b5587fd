"""Atomic writes and overwrite protection (part of :mod:`sklmotion.io`).

A file is written into a temporary file beside it and moved into place with
:func:`os.replace`; a sequence folder is written into a temporary folder and swapped in.
An existing target is only replaced when asked, and a folder only when it holds nothing
but the files a sequence save writes. What killed saves left behind is removed by the next
save to the same place.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from pathlib import Path

#: Name of the sidecar file holding ``fps`` and ``name`` in a sequence folder.
SIDECAR_NAME = "sequence.json"
# The frame files a sequence folder save writes: with the sidecar, the only files an
# overwrite or a cleanup ever deletes.
_FRAME_FILE = re.compile(r"frame_\d+\.(obj|ply|off)")
# Temporary files of saves older than this are leftovers of killed runs (see
# clean_stale_temps); newer ones may belong to a save in progress.
RUN_STARTED = time.time()


def default_mode(directory: bool = False) -> int:
    """Permissions a plain ``open()``/``mkdir()`` would give under the current umask.

    ``tempfile`` creates private (0600/0700) files and folders; outputs renamed into place
    must not stay private.
    """
    mask = os.umask(0)
    os.umask(mask)
    return (0o777 if directory else 0o666) & ~mask


def atomic_write(path: str | os.PathLike, write, overwrite: bool = False) -> Path:
    """Write a file atomically: ``write(binary_file)`` into a temporary file beside
    ``path``, flushed to disk, then renamed over ``path``.

    Refuses to replace an existing file unless ``overwrite`` (``FileExistsError``); on
    any failure the temporary file is removed and ``path`` is left as it was.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "note.txt"
    >>> atomic_write(target, lambda fh: fh.write(b"hello")).read_text()
    'hello'
    """
    target = Path(path)
    write_all_atomic([(target, write)], overwrite)
    return target


def write_bytes_atomic(target: Path, data: bytes, overwrite: bool) -> None:
    """Write ``data`` to a temporary file next to ``target``, then ``os.replace`` it."""
    write_all_atomic([(target, data)], overwrite)


def write_all_atomic(items: list, overwrite: bool) -> None:
    """Write each ``(target, bytes or writer)`` to a temporary file beside it, then move
    all into place.

    Every target is checked and every temporary file written before the first rename, so
    a refusal or a failed write leaves no target touched and no temporary file behind.
    """
    for target, _ in items:
        check_file_target(target, overwrite)
    for target, _ in items:
        clean_stale_temps(target)
    temps: list[str] = []
    try:
        for target, data in items:
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.",
                                       suffix=".tmp")
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:
                if callable(data):
                    data(fh)
                else:
                    fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, default_mode())
        for (target, _), tmp in zip(items, temps, strict=True):
            os.replace(tmp, target)
    except BaseException:
        for tmp in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise


def _check_parent_writable(target: Path) -> None:
    """Raise unless the folder that would hold ``target`` exists and is writable."""
    parent = target.parent
    if not parent.exists():
        raise FileNotFoundError(f"folder {parent} does not exist (writing {target})")
    if not parent.is_dir():
        raise NotADirectoryError(f"{parent} is a file, not a folder (writing {target})")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"folder {parent} is not writable (writing {target})")


def check_file_target(path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Raise the error that writing the file ``path`` would raise, before any work.

    Raises
    ------
    FileNotFoundError
        The folder of ``path`` does not exist.
    NotADirectoryError
        The "folder" of ``path`` is a file.
    PermissionError
        The folder of ``path`` is not writable.
    IsADirectoryError
        ``path`` is a folder.
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    """
    target = Path(path)
    _check_parent_writable(target)
    if target.is_dir():
        raise IsADirectoryError(f"{target} is a folder; refusing to replace it with a file")
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target} exists; pass overwrite=True to replace it")
    return target


def _temp_name_pattern(target: Path) -> re.Pattern:
    # tempfile.mkstemp/mkdtemp names: prefix + 8 characters of [a-z0-9_] + suffix.
    return re.compile(rf"\.{re.escape(target.name)}\.[a-z0-9_]{{8}}\.(tmp|old)")


def clean_stale_temps(target: Path) -> None:
    """Remove what saves to ``target`` killed in earlier runs left beside it.

    Saves write ``.<name>.<8 characters>.tmp`` (the file or folder being written) and,
    while a folder is swapped, ``.<name>.<8 characters>.old`` (the previous folder).
    Only entries last modified before this process started are touched, so a save
    running concurrently in another process keeps its files, and a temporary folder is
    only deleted while it holds nothing but files this module writes. A stale ``.old``
    folder is the only copy of the previous sequence if the kill came between the two
    renames of a swap (``target`` missing): it is moved back instead of deleted.
    """
    pattern = _temp_name_pattern(target)
    try:
        stale = [entry for entry in target.parent.iterdir() if pattern.fullmatch(entry.name)
                 and not entry.is_symlink() and entry.stat().st_mtime < RUN_STARTED]
    except OSError:
        return
    stale.sort(key=lambda entry: entry.stat().st_mtime, reverse=True)
    for entry in stale:
        try:
            if entry.name.endswith(".old") and entry.is_dir() and not target.exists():
                os.replace(entry, target)  # the interrupted swap's previous sequence
            elif entry.is_dir():
                ours, foreign = _owned_entries(entry)
                if not foreign:
                    for item in ours:
                        item.unlink()
                    entry.rmdir()
            else:
                entry.unlink()
        except OSError:  # removed meanwhile by another process, or not ours to remove
            continue


def _owned_entries(folder: Path) -> tuple[list[Path], list[Path]]:
    """Split a folder's entries into files this module writes and everything else."""
    ours, foreign = [], []
    for entry in folder.iterdir():
        if entry.is_file() and (entry.name == SIDECAR_NAME or _FRAME_FILE.fullmatch(entry.name)):
            ours.append(entry)
        else:
            foreign.append(entry)
    return ours, foreign


def check_folder_target(folder: Path, overwrite: bool) -> bool:
    """Raise what saving a sequence folder at ``folder`` would raise; True if it holds
    a previous sequence to replace."""
    _check_parent_writable(folder)
    if folder.exists() and not folder.is_dir():
        raise FileExistsError(f"{folder} exists and is not a folder")
    existing = folder.is_dir() and any(folder.iterdir())
    if existing:
        if not overwrite:
            raise FileExistsError(f"{folder} exists and is not empty; pass overwrite=True "
                                  "to replace the sequence in it")
        _, foreign = _owned_entries(folder)
        if foreign:
            raise FileExistsError(
                f"{folder} holds files save_sequence did not write ({foreign[0].name}, ...); "
                "refusing to delete them: choose another folder")
    return existing


def swap_folder(new: Path, folder: Path) -> None:
    """Move ``new`` into place of ``folder`` (holding only our files), then delete the old."""
    old = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".old"))
    os.rmdir(old)
    os.replace(folder, old)
    try:
        os.replace(new, folder)
    except BaseException:
        os.replace(old, folder)
        raise
    ours, foreign = _owned_entries(old)
    for entry in ours:
        entry.unlink()
    if not foreign:
        old.rmdir()
