"""Learner files that load with ``torch.load(weights_only=True)``: tensors and plain data.

numpy arrays are stored as tensors and numpy scalars as Python numbers, so loading a
file never unpickles arbitrary objects (a foreign run directory cannot run code). A file
that cannot be read raises a `LearnerFileError` naming it and saying why: `UnsafeFile`
for objects other than tensors and plain data, `DamagedFile` for an empty, truncated or
garbled file (torch's files are zip archives: their directory and CRCs are checked first).
"""

from __future__ import annotations

import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .errors import DamagedFile, LearnerFileError, UnsafeFile

__all__ = ["DamagedFile", "LearnerFileError", "UnsafeFile", "load", "save"]


def to_torch(data: Any) -> Any:
    """``data`` with every numpy array a tensor and every numpy scalar a Python number."""
    if isinstance(data, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(data))
    if isinstance(data, np.generic):
        return data.item()
    if isinstance(data, dict):
        return {k: to_torch(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return type(data)(to_torch(v) for v in data)
    return data


def to_numpy(data: Any) -> Any:
    """The inverse of `to_torch`: every tensor a numpy array."""
    if isinstance(data, torch.Tensor):
        return data.numpy()
    if isinstance(data, dict):
        return {k: to_numpy(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return type(data)(to_numpy(v) for v in data)
    return data


def save(state: dict[str, Any], path: Path) -> None:
    torch.save(to_torch(state), path)


#: The first bytes of a zip archive's first entry (torch's format).
_ZIP_MAGIC = b"PK\x03\x04"


def check_archive(path: Path) -> None:
    """Raise `DamagedFile` unless ``path`` is a whole zip archive whose members all pass
    their CRC check (what `torch.save` writes); OSError when it cannot be read at all."""
    with open(path, "rb") as fh:
        head = fh.read(len(_ZIP_MAGIC))
    if not head:
        raise DamagedFile(f"{path}: damaged learner file: it is empty (0 bytes)")
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except (zipfile.BadZipFile, EOFError, OSError, ValueError):
        what = (
            "truncated or damaged: its zip archive is broken"
            if head == _ZIP_MAGIC
            else "not a torch file (no zip archive)"
        )
        raise DamagedFile(f"{path}: damaged learner file: {what}") from None
    if bad is not None:
        raise DamagedFile(
            f"{path}: damaged learner file: its part {bad!r} fails its CRC check "
            "(bytes changed after it was written)"
        )


def load(path: Path) -> dict[str, Any]:
    """What `save` wrote, tensors as tensors; `UnsafeFile` for anything else, `DamagedFile`
    for a file torch cannot read (each names ``path``)."""
    check_archive(path)
    try:
        state = torch.load(path, weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(exc))
        if found:
            raise UnsafeFile(
                f"{path}: refused to load: it holds objects other than tensors and "
                f"plain data (it names {found.group(1)})"
            ) from None
        raise DamagedFile(f"{path}: damaged learner file: its data cannot be decoded") from None
    except (RuntimeError, OSError, EOFError, KeyError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else ""
        raise DamagedFile(
            f"{path}: damaged learner file: torch cannot read it "
            f"({type(exc).__name__}{': ' + first if first else ''})"
        ) from None
    if not isinstance(state, dict):
        raise LearnerFileError(f"{path}: not a learner file (holds a {type(state).__name__})")
    return state
