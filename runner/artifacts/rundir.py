"""The run directory: where a run writes, atomically file by file."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from acl_llm.runner.artifacts import lock


class RunDirError(ValueError):
    """The output directory cannot be used."""


def prepare(out: Path, *, force: bool) -> Path:
    """Check that ``out`` can be written (refusing a non-empty one unless ``force``).

    Nothing is left behind: call `create` once every other check has passed.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunDirError(f"--out {out} exists and is not a directory")
    if out.is_dir():
        lock.check_free(out)
    if out.is_dir() and any(p.name != lock.LOCKFILE for p in out.iterdir()) and not force:
        raise RunDirError(f"--out {out} is not empty (use --force to write into it)")
    parent = out if out.exists() else _existing_parent(out)
    if not parent.is_dir():
        raise RunDirError(f"--out {out}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunDirError(f"--out {out}: {parent} is not writable")
    _probe(out, parent)
    return out


def _probe(out: Path, parent: Path) -> None:
    """Create and remove a folder in ``parent``: `os.access` says yes to root even
    where nothing can be created (``/proc``, ``/sys``, read-only mounts)."""
    try:
        probe = tempfile.mkdtemp(prefix=".runner-probe-", dir=parent)
    except OSError as exc:
        raise RunDirError(
            f"--out {out} cannot be written: creating a folder in {parent} "
            f"failed ({exc.strerror or exc})"
        ) from None
    os.rmdir(probe)


def _existing_parent(path: Path) -> Path:
    for parent in path.absolute().parents:
        if parent.exists():
            return parent
    return Path("/")


def create(out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    return out


def finite(data: Any) -> Any:
    """``data`` with every NaN or infinite float replaced by None (strict JSON)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: finite(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [finite(v) for v in data]
    return data


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically: a temporary file in the same folder, then a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~umask())  # as open() makes files (mkstemp: 0600)
        with os.fdopen(fd, "w") as fh:
            json.dump(finite(data), fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def umask() -> int:
    """This process's umask, read without changing it (no window for other threads)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def append_jsonl(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("a") as fh:
        for row in rows:
            fh.write(json.dumps(finite(row), allow_nan=False) + "\n")


def read_json(path: Path) -> Any:
    return json.loads(Path(path).read_text())


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
