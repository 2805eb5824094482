"""Checks a command makes of its input before any work: finished runs, parameter files."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from acl_llm.runner.artifacts.rundir import BadFileError, RunDirError, read_json
from acl_llm.runner.cli.errors import resume_command
from acl_llm.runner.experiment.config import UsageError

if TYPE_CHECKING:
    from acl_llm.learners import Learner


def say_if_finished(run_dir: Path) -> bool:
    """True (after saying so) when ``run_dir`` is a finished comparison: nothing to resume."""
    from acl_llm.runner.grid import aggregate

    if not aggregate.is_complete(run_dir):
        if (run_dir / "summary.json").is_file():
            read_json(run_dir / "summary.json")  # a damaged one is named, not rewritten
        return False
    print(
        f"{run_dir} is finished (its summary.json holds both models): nothing to resume, "
        "nothing changed"
    )
    return True


def refuse_unfinished(run_dir: Path) -> None:
    """`RunDirError` when a model of ``run_dir`` has not finished training."""
    from acl_llm.runner.artifacts.report import MODELS
    from acl_llm.runner.experiment.models import DONE

    models = [m for m in MODELS if (run_dir / m).is_dir()]
    if not models:  # one model (runner train), or no model yet
        if (run_dir / DONE).exists() or (run_dir / "model.pt").exists():
            return
        raise RunDirError(f"{run_dir} is not finished: no model has finished training")
    missing = [m for m in MODELS if not (run_dir / m / DONE).exists()]
    if missing:
        raise RunDirError(
            f"{run_dir} is not finished ({' and '.join(missing)} not trained "
            f"to the end); continue it with: {resume_command(run_dir)}"
        )


def params_file(path: Path, flag: str = "--params") -> dict[str, Any]:
    """The JSON object of environment parameters in ``path``."""
    try:
        values = json.loads(Path(path).read_text())
    except OSError as exc:
        raise UsageError(f"{flag} {path}: cannot read it ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{flag} {path}: not valid JSON: {exc}") from None
    if not isinstance(values, dict):
        raise UsageError(
            f"{flag} {path}: expected a JSON object of parameters, got {type(values).__name__}"
        )
    return values


#: What a learner file that cannot be read raises from torch (a cut or garbled zip
#: archive: miniz's RuntimeError, an OSError without a path, EOFError, ...).
LOAD_ERRORS = (RuntimeError, OSError, EOFError, zipfile.BadZipFile, ValueError)


def torch_file_problem(path: Path) -> str | None:
    """What is wrong with the torch file ``path`` as a file (None: nothing found).

    torch writes a zip archive with a checksum per member; a truncated file lacks the
    archive's directory at its end, a garbled one fails a checksum."""
    try:
        size = path.stat().st_size
        if size == 0:
            return "it is empty (0 bytes)"
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except zipfile.BadZipFile:
        return f"it is truncated or not a torch file ({size} bytes, no complete zip archive)"
    except OSError as exc:
        return f"it cannot be read ({exc.strerror or exc})"
    except (zipfile.LargeZipFile, RuntimeError, EOFError, ValueError) as exc:
        return f"it is damaged ({' '.join(str(exc).split())[:120]})"
    return None if bad is None else f"it is damaged (part {bad} fails its checksum)"


def load_learner(learner: Learner, path: Path) -> None:
    """``learner.load(path)``; a file torch cannot read is refused naming it."""
    try:
        learner.load(path)
    except LOAD_ERRORS as exc:
        if type(exc).__module__.startswith("acl_llm"):
            raise  # our own errors name their file already
        raise BadFileError(f"{path}: cannot be loaded: {unreadable(path, exc)}") from exc


def unreadable(path: Path, exc: BaseException) -> str:
    """Why the torch file ``path`` did not load (``exc``: what torch raised)."""
    found = torch_file_problem(path)
    if found is not None:
        return found
    text = " ".join(str(exc).split())[:200]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@contextmanager
def naming_damaged_files(run_dir: Path) -> Iterator[None]:
    """Turn an error torch raised on loading a file of ``run_dir`` (its text names no
    file) into `BadFileError` naming the damaged file, when one is found."""
    try:
        yield
    except LOAD_ERRORS as exc:
        found = None
        if not type(exc).__module__.startswith("acl_llm"):
            found = next(
                (
                    (path, problem)
                    for path in run_torch_files(run_dir)
                    if path.is_file() and (problem := torch_file_problem(path)) is not None
                ),
                None,
            )
        if found is None:
            raise
        raise BadFileError(f"{found[0]}: cannot be loaded: {found[1]}") from exc


def run_torch_files(run_dir: Path) -> list[Path]:
    """The torch files a resume of ``run_dir`` loads: finished models' ``model.pt``,
    the others' checkpoint files (each model's ``checkpoint/ckpt-*/``)."""
    from acl_llm.runner.artifacts.report import MODELS
    from acl_llm.runner.experiment.models import DONE

    files = []
    for model in MODELS:
        folder = run_dir / model
        if (folder / DONE).exists():
            files.append(folder / "model.pt")
        files += sorted((folder / "checkpoint").glob("ckpt-*/*.pt"))
    return files
