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

from acl_llm.runner.artifacts.rundir import SUMMARY, read_json, write_json

#: A run's record of its files, beside its summary.json.
MANIFEST = "manifest.json"
#: A study's (sweep's, benchmark's) record of its top files, beside its study.json: what
#: ``runner benchmark --from`` checks a part against.
STUDY_MANIFEST = "study_manifest.json"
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


def write_manifest(out: Path, files: Mapping[str, str], name: str = MANIFEST) -> None:
    """``out/manifest.json`` (or ``out/name``): ``files`` (name -> sha256), sorted."""
    write_json(Path(out) / name, {"files": dict(sorted(files.items()))})


def verify_study(path: Path) -> None:
    """Check a study.json (or any top file of a study) against the `STUDY_MANIFEST`
    beside it; `IntegrityError` when there is none, it does not record the file, or the
    file differs from its sha256 there."""
    path = Path(path)
    files = read_manifest(path.parent, STUDY_MANIFEST)
    where = path.parent / STUDY_MANIFEST
    if files is None:
        raise IntegrityError(
            f"{path}: no {STUDY_MANIFEST} beside it records its sha256 (runner study, "
            "sweep and benchmark write one with their study.json), so nothing shows it is "
            "the file they wrote; refusing to read it"
        )
    if path.name not in files:
        raise IntegrityError(f"{path} is not recorded in {where}")
    verify(path.parent, {path.name: files[path.name]}, where)


def read_manifest(out: Path, name: str = MANIFEST) -> dict[str, str] | None:
    """The files ``out/manifest.json`` (or ``out/name``) records; None without one;
    `IntegrityError` when it cannot be read."""
    path = Path(out) / name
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


def verify_run(out: Path, names: Iterable[str], *, recorded: bool = False) -> None:
    """Check those of the files ``names`` that ``out``'s manifest records;
    `IntegrityError` on a mismatch (and, with ``recorded``, for a file there that the
    manifest does not record). A run without a manifest: nothing to check while it is
    unfinished (no summary.json yet); a finished one must predate manifests
    (`written_with_manifests` finds nothing), else `IntegrityError`."""
    out = Path(out)
    files = read_manifest(out)
    if files is None:
        if (out / SUMMARY).exists() and (evidence := written_with_manifests(out)):
            raise IntegrityError(
                f"{out} has no {MANIFEST}, yet {evidence}: it was written by a runner that "
                "writes manifests, so its manifest was removed; its files are not read "
                "unchecked (a run is taken for one written before manifests only when "
                "nothing in it carries a record written since)"
            )
        return
    wanted = set(names)
    if recorded:
        extra = sorted(n for n in wanted if n not in files and (out / n).is_file())
        if extra:
            raise IntegrityError(f"{out / extra[0]} is not recorded in {out / MANIFEST}")
    verify(out, {k: v for k, v in files.items() if k in wanted}, out / MANIFEST)


def written_with_manifests(out: Path) -> str | None:
    """What in run directory ``out`` shows that a runner writing manifests wrote it,
    or None when nothing does (a run from before manifests, December 2026): a model's
    done.json recording its files or its config's sha256 (written since the same
    version), a checkpoint's manifest, or summary.json's machine record (written since
    machines are recorded)."""
    out = Path(out)
    for done in (out / "done.json", *sorted(out.glob("*/done.json"))):
        try:
            data = read_json(done) if done.is_file() else None
        except ValueError:
            return f"{done} is not what a runner before manifests wrote (not JSON)"
        if isinstance(data, dict) and {"files", "config_sha256"} & data.keys():
            return f"{done} records the sha256 of its files or config"
    found = sorted(out.glob("**/checkpoint/ckpt-*/" + MANIFEST))
    if found:
        return f"{found[0]} exists"
    try:
        summary = read_json(out / SUMMARY)
    except (OSError, ValueError):
        return None
    if isinstance(summary, dict) and "machine" in summary:
        return f"{out / SUMMARY} records the machine it was made on"
    return None
