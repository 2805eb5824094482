"""Errors of learner files, importable without torch (the CLI maps them to exit code 2)."""

from __future__ import annotations


class LearnerFileError(ValueError):
    """A learner file (``model.pt``, a checkpoint's ``learner.pt`` or ``run.pt``) that
    cannot be read: its message names the file and what is wrong with it."""


class UnsafeFile(LearnerFileError):
    """A file holding more than tensors and plain data: refused, not unpickled."""


class DamagedFile(LearnerFileError):
    """A file that is empty, truncated, garbled or not a torch file at all."""
