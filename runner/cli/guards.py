"""Checks a command makes of its input before any work: finished runs, parameter files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from acl_llm.runner.artifacts.rundir import RunDirError, read_json
from acl_llm.runner.cli.errors import resume_command
from acl_llm.runner.experiment.config import UsageError

if TYPE_CHECKING:
    pass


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
