"""A study's small files: what a study needs to be continued later or elsewhere.

``runner study-files SRC DST`` copies, from every finished run below ``SRC`` (a study's or
a sweep's ``--out``), only the files the aggregate reads and the reuse rule checks:
``config.json``, ``summary.json``, ``timing.json`` and each model's ``curriculum.json``,
``eval.json`` and ``eval_default.json`` (when it has one; no models, checkpoints, metrics
or plots), plus the directory's own ``study_config.json`` / ``sweep_config.json`` and
its aggregate (``study.json``, ``study.md`` and plots). Unfinished runs are left out: a
later ``runner study --out DST`` (or ``runner sweep --out DST``) with the same settings
counts every copied run as finished, runs only the missing ones, and writes the same
aggregate as ``SRC`` had.

JSON files are written compactly (no indentation; the same content): an episode teacher's
``curriculum.json`` holds one entry per training episode, and its indentation was about
half of its bytes. Each copied run gets a ``manifest.json`` of the copies' sha256.

The copy holds ``DST``'s lock and writes every file atomically, each run's
``summary.json`` last (after its manifest). A copy that fails (a full disk) removes the
files it wrote and names the one it was writing: no half-copied run is left that a
later study would take for a finished one.
"""

from __future__ import annotations

import argparse
import errno
import hashlib
import json
from pathlib import Path
from typing import Any

from acl_llm.runner.artifacts import integrity, lock, rundir
from acl_llm.runner.artifacts.rundir import OPTIONAL_SMALL_FILES, SMALL_FILES, SUMMARY
from acl_llm.runner.cli import checks

#: Per finished run: the files kept (relative to the run directory).
RUN_FILES = SMALL_FILES
#: Kept too when a run has them (`RunConfig.default_env_episodes`).
OPTIONAL_RUN_FILES = OPTIONAL_SMALL_FILES
#: At the top of a study or sweep directory (``study.json`` last).
TOP_FILES = (
    "study_config.json",
    "sweep_config.json",
    "study.md",
    "study_returns.png",
    "study_profile.png",
    "study.json",
)


class CopyFailed(RuntimeError):
    """A file could not be written; what this copy wrote is removed."""


def copy_small_files(src: Path, dst: Path) -> dict[str, Any]:
    """Copy the small files of ``src``'s finished runs into ``dst``; what was copied.

    Returns the number of runs, the files and their total bytes. ``dst`` may hold an
    earlier copy (files are overwritten), but not be ``src`` or lie inside it.
    """
    from acl_llm.runner.grid.aggregate import find_runs

    src, dst = Path(src).resolve(), Path(dst).resolve()
    if dst == src or src in dst.parents:
        raise ValueError(f"{dst} is {src} or inside it: copy the small files elsewhere")
    if not src.is_dir():
        raise ValueError(f"{src} is not a directory")
    runs = find_runs(src)
    written: list[Path] = []
    with lock.hold(dst):
        try:
            for run in runs:
                _copy_run(run, dst / run.relative_to(src), written)
            for name in TOP_FILES:
                if (src / name).is_file():
                    _write(dst / name, _content(src / name), written)
        except OSError as exc:
            for path in written:
                path.unlink(missing_ok=True)
            cause = "no space left on device" if exc.errno == errno.ENOSPC else exc.strerror
            raise CopyFailed(
                f"writing {exc.filename or dst} failed: {cause or exc}; the files this "
                f"copy had written in {dst} were removed (nothing there counts as finished)"
            ) from exc
    return {
        "runs": len(runs),
        "files": len(written),
        "bytes": sum(p.stat().st_size for p in written),
    }


def _copy_run(run: Path, target: Path, written: list[Path]) -> None:
    """One finished run's small files, then its manifest, then its summary.json."""
    files = {}
    for name in (*RUN_FILES, *OPTIONAL_RUN_FILES):
        if name != SUMMARY and (run / name).is_file():
            files[name] = _write(target / name, _content(run / name), written)
    summary = _content(run / SUMMARY)
    files[SUMMARY] = hashlib.sha256(summary).hexdigest()
    written.append(target / integrity.MANIFEST)
    integrity.write_manifest(target, files)
    _write(target / SUMMARY, summary, written)


def _content(source: Path) -> bytes:
    """What is copied of ``source``: JSON compactly, anything else as it is."""
    if source.suffix == ".json":
        text = json.dumps(json.loads(source.read_text()), separators=(",", ":"))
        return (text + "\n").encode()
    return source.read_bytes()


def _write(target: Path, data: bytes, written: list[Path]) -> str:
    """``data`` written atomically to ``target``; its sha256. ``target`` joins
    ``written`` first, so a failed write is cleaned up with the rest; an error names
    ``target``, not its temporary file."""
    written.append(target)
    try:
        with rundir.atomic_path(target) as tmp:
            tmp.write_bytes(data)
    except OSError as exc:
        exc.filename = str(target)
        raise
    return hashlib.sha256(data).hexdigest()


def add_parsers(sub: Any) -> None:
    """The ``study-files`` subcommand of ``runner``."""
    p = sub.add_parser(
        "study-files",
        help="copy a study's small files (no models) to continue it later or elsewhere with --out",
    )
    p.add_argument("src", type=Path, help="a study's or sweep's --out")
    p.add_argument("dst", type=Path, help="where to copy them (e.g. docs/studies/NAME)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(run=cmd_study_files, check=checks.check_study_files)


#: What a study's small files may take in the repository (docs/studies/NAME).
COMMIT_LIMIT_MB = 20


def cmd_study_files(args: argparse.Namespace) -> int:
    copied = copy_small_files(args.src, args.dst)
    if copied["bytes"] > COMMIT_LIMIT_MB * 1e6:
        print(f"warning: more than {COMMIT_LIMIT_MB} MB: too much to commit as it is")
    print(
        f"{copied['runs']} finished runs, {copied['files']} files, "
        f"{copied['bytes'] / 1e6:.2f} MB copied to {args.dst}"
    )
    return 0
