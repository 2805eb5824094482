"""The run directory: where a run writes, atomically file by file."""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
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


def json_text(data: Any) -> str:
    """What `write_json` writes for ``data``: indented strict JSON and a newline."""
    return json.dumps(finite(data), indent=2, allow_nan=False) + "\n"


def write_json(path: Path, data: Any) -> str:
    """Write JSON atomically (`write_text`); its sha256."""
    return write_text(path, json_text(data))


def write_text(path: Path, text: str) -> str:
    """Write ``text`` (UTF-8) atomically (`atomic_path`); its sha256."""
    data = text.encode()
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary file beside ``path`` for the block to write; then flushed to disk,
    renamed onto ``path`` and the folder's entry synced: a reader, or a crash at any
    moment, sees the old file or the whole new one. On an error it is removed.

    The temporary name keeps ``path``'s suffix (matplotlib picks the format by it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}"
    )
    tmp = Path(name)
    try:
        os.fchmod(fd, 0o666 & ~umask())  # as open() makes files (mkstemp: 0600)
        os.close(fd)
        yield tmp
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new entry in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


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
    """One object per line; a line that is not JSON raises ValueError naming the file."""
    rows = []
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: line {number} is not JSON ({exc.msg})") from None
    return rows
