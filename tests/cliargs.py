"""Command lines of the tests written as one string: ``split_argv("--preset smoke --quiet")``."""

from __future__ import annotations


def split_argv(text: str) -> list[str]:
    """The arguments of ``text``, split at whitespace (no quoting: none contains spaces)."""
    return text.split()
