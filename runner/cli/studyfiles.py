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
half of its bytes.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

from acl_llm.runner.grid.aggregate import find_runs

#: Per finished run: the files kept (relative to the run directory).
RUN_FILES = (
    "config.json",
    "summary.json",
    "timing.json",
    "model1/curriculum.json",
    "model2/curriculum.json",
    "model1/eval.json",
    "model2/eval.json",
)
#: Kept too when a run has them (`RunConfig.default_env_episodes`).
OPTIONAL_RUN_FILES = ("model1/eval_default.json", "model2/eval_default.json")
#: At the top of a study or sweep directory.
TOP_FILES = (
    "study_config.json",
    "sweep_config.json",
    "study.json",
    "study.md",
    "study_returns.png",
    "study_profile.png",
)


def copy_small_files(src: Path, dst: Path) -> dict[str, Any]:
    """Copy the small files of ``src``'s finished runs into ``dst``; what was copied.

    Returns the number of runs, the files and their total bytes. ``dst`` may hold an
    earlier copy (files are overwritten), but not be ``src`` or lie inside it.
    """
    src, dst = Path(src).resolve(), Path(dst).resolve()
    if dst == src or src in dst.parents:
        raise ValueError(f"{dst} is {src} or inside it: copy the small files elsewhere")
    if not src.is_dir():
        raise ValueError(f"{src} is not a directory")
    files = [src / name for name in TOP_FILES if (src / name).is_file()]
    runs = find_runs(src)
    for run in runs:
        files += [
            run / name for name in (*RUN_FILES, *OPTIONAL_RUN_FILES) if (run / name).is_file()
        ]
    size = 0
    for path in files:
        target = dst / path.relative_to(src)
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".json":
            text = json.dumps(json.loads(path.read_text()), separators=(",", ":"))
            target.write_text(text + "\n")
        else:
            shutil.copy2(path, target)
        size += target.stat().st_size
    return {"runs": len(runs), "files": len(files), "bytes": size}


def add_parsers(sub: Any) -> None:
    """The ``study-files`` subcommand of ``runner``."""
    p = sub.add_parser(
        "study-files",
        help="copy a study's small files (no models) to continue it later or elsewhere with --out",
    )
    p.add_argument("src", type=Path, help="a study's or sweep's --out")
    p.add_argument("dst", type=Path, help="where to copy them (e.g. docs/studies/NAME)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(run=cmd_study_files)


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
