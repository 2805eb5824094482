"""sha256 records of written files, and their checks when the files are read back.

What marks a thing complete records the sha256 of each file it stands for: a
checkpoint's ``manifest.json``, a model's ``done.json``, a run's ``manifest.json``
(written just before its ``summary.json``). A reader checks the files it uses against
that record (`verify`); a file changed or damaged since it was written raises
`IntegrityError`, naming it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from acl_llm.runner.artifacts.rundir import read_json, write_json

#: A run's record of its files, beside its summary.json.
MANIFEST = "manifest.json"
#: What of a run directory its manifest leaves out: TensorBoard's event files
#: (appended to, and purged on resume, by their writer), checkpoints (removed once a
#: model is done; each has its own manifest), later evaluations (their own folders) and
#: a grid's ``timing.json`` (the executor's wall time, written after the run is done).
UNRECORDED = ("tb", "checkpoint", "evaluations", "timing.json")


class IntegrityError(ValueError):
    """A file differs from the sha256 recorded when it was written, or is missing."""


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def record(folder: Path, names: Iterable[str]) -> dict[str, str]:
    """``{name: sha256}`` of the files ``names`` (relative to ``folder``)."""
    return {name: sha256_file(Path(folder) / name) for name in names}


def verify(folder: Path, files: Mapping[str, str], where: Path) -> None:
    """Check each of ``files`` (name relative to ``folder`` -> sha256) as recorded in
    ``where``; `IntegrityError` naming the first one that is missing or differs."""
    for name, expected in files.items():
        path = Path(folder) / name
        if not path.is_file():
            raise IntegrityError(f"{path} is missing (recorded in {where})")
        if sha256_file(path) != expected:
            raise IntegrityError(
                f"{path} does not match the sha256 recorded in {where}: it was changed "
                "or damaged after it was written"
            )


def run_files(out: Path) -> list[str]:
    """The files of run directory ``out`` its manifest records (see `UNRECORDED`;
    hidden files, such as the lock and temporary files, are left out too)."""
    names = []
    for path in sorted(Path(out).rglob("*")):
        rel = path.relative_to(out)
        if rel.parts[0] in UNRECORDED or any(p.startswith(".") for p in rel.parts):
            continue
        if path.is_file() and rel.as_posix() != MANIFEST:
            names.append(rel.as_posix())
    return names


def write_manifest(out: Path, files: Mapping[str, str]) -> None:
    """``out/manifest.json``: ``files`` (name -> sha256), sorted."""
    write_json(Path(out) / MANIFEST, {"files": dict(sorted(files.items()))})


def read_manifest(out: Path) -> dict[str, str] | None:
    """The files ``out/manifest.json`` records; None without one (a run written before
    manifests existed); `IntegrityError` when it cannot be read."""
    path = Path(out) / MANIFEST
    if not path.exists():
        return None
    try:
        data: Any = read_json(path)
        files = data["files"]
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in files.items()):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        raise IntegrityError(f"{path} cannot be read as a manifest") from None
    return dict(files)


def verify_run(out: Path, names: Iterable[str]) -> None:
    """Check those of the files ``names`` that ``out``'s manifest records (nothing
    without a manifest: a run written before them); `IntegrityError` on a mismatch."""
    files = read_manifest(out)
    if files is not None:
        wanted = set(names)
        verify(out, {k: v for k, v in files.items() if k in wanted}, Path(out) / MANIFEST)
