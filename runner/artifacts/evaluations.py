"""Later evaluations of a finished run: each in a folder of its own, never over the run.

A finished run is immutable: ``runner evaluate RUN`` writes into
``RUN/evaluations/<name>/`` (a UTC timestamp unless named) or a ``--out`` outside the
run's own files. Such a folder holds `RECORD` (what was evaluated, with which test set),
the models' ``eval.json`` and a ``summary.json``, but no ``config.json``: no reader of
runs (`grid.aggregate`, studies, ``study-files``) takes it for a run, and they skip every
`FOLDER` below a run besides.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from acl_llm.runner.artifacts.rundir import RunDirError, check_names

#: The folder of a run's later evaluations.
FOLDER = "evaluations"
#: What an evaluation folder records of its evaluation (instead of a run's config.json).
RECORD = "evaluation.json"


def folder(run_dir: Path, out: Path | None, name: str | None, now: datetime | None = None) -> Path:
    """Where an evaluation of ``run_dir`` goes: ``out``, else ``run_dir/FOLDER/name``
    (``name`` defaults to the UTC time, with a counter when that folder exists).

    Refuses (`RunDirError`) an ``out`` that is the run directory or lies among its own
    files, and a ``name`` that is not one plain folder name.
    """
    if out is not None and name is not None:
        raise RunDirError("give --out or --name, not both")
    if out is not None:
        run, target = Path(run_dir).resolve(), Path(out).resolve()
        inside = target == run or run in target.parents
        if inside and run / FOLDER not in target.parents:
            raise RunDirError(
                f"--out {out} would write over the files of the finished run {run_dir}: "
                f"leave out --out (the evaluation goes to {Path(run_dir) / FOLDER}/NAME/) "
                "or name a folder outside the run"
            )
        check_names(Path(out))
        return Path(out)
    base = Path(run_dir) / FOLDER
    if name is not None:
        if name in ("", ".", "..") or "/" in name or "\0" in name:
            raise RunDirError(f"--name {name!r}: expected one folder name (no '/')")
        check_names(base / name, "--name")
        return base / name
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")
    candidate, n = base / stamp, 1
    while candidate.exists():
        n += 1
        candidate = base / f"{stamp}-{n}"
    return candidate


def inside_evaluations(path: Path, root: Path) -> bool:
    """True when ``path`` lies in an evaluations folder below ``root``."""
    return FOLDER in Path(path).relative_to(root).parts
