"""Learner files that load with ``torch.load(weights_only=True)``: tensors and plain data.

numpy arrays are stored as tensors and numpy scalars as Python numbers, so loading a
file never unpickles arbitrary objects (a foreign run directory cannot run code).
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import torch


class UnsafeFile(ValueError):
    """A file holding more than tensors and plain data: refused, not unpickled."""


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


def load(path: Path) -> dict[str, Any]:
    """What `save` wrote, tensors as tensors; `UnsafeFile` for anything else."""
    try:
        return torch.load(path, weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise UnsafeFile(
            f"{path}: refused to load: it holds objects other than tensors and "
            f"plain data ({first[:200]})"
        ) from None
