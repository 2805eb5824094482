"""Multi-seed studies: one comparison per (teacher, seed), then statistics over seeds.

``runner study`` plans one `Job` per teacher and seed, each a normal `compare` run
directory under ``OUT/runs/<teacher>/seed-<n>/``, runs the ones not finished yet, and
hands every planned run to `aggregate.aggregate` for ``study.json`` / ``study.md``.

Restarting: the same command again reuses every run whose ``config.json`` equals the
planned config (once validated: a field added since takes its default) and whose
``summary.json`` is complete; an unfinished run is wiped and redone; a run made with
other settings stops the study unless ``force`` (then redone).

Where batching plugs in: a `Backend` receives all pending jobs at once. The default runs
them one after the other; `process_pool` spreads them over processes. A backend that
trains several seeds in one process can group jobs by `Job.batch_key` (same config but
the seed) and write the same run directories.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import shutil
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from pydantic import BaseModel, ConfigDict, Field

from acl_llm.envs import get_family

from . import aggregate, lock, rundir
from .compare import check_teacher, compare
from .config import RunConfig, resolve, same_settings
from .errors import UsageError
from .progress import CellBar

log = logging.getLogger(__name__)

#: Marks a directory as a study's (written first; a restart looks for it).
STUDY_CONFIG = "study_config.json"


class StudyConfig(BaseModel):
    """What a study runs: every teacher against one baseline, on every seed."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    preset: str
    teachers: tuple[str, ...] = Field(min_length=1)
    baseline: str = "random"
    seeds: tuple[int, ...] = Field(min_length=1)
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="RunConfig fields set on top of the preset"
    )
    teacher_options: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="teacher name -> its options"
    )
    baseline_options: dict[str, Any] = Field(default_factory=dict)


@dataclass(frozen=True)
class Job:
    """One comparison of a study: its config and run directory."""

    teacher: str
    seed: int
    config: RunConfig
    out: Path

    @property
    def batch_key(self) -> str:
        """Jobs with the same key differ only in their seed (what batching can share)."""
        return json.dumps(self.config.model_dump(mode="json", exclude={"seed"}), sort_keys=True)


#: Runs the pending jobs (each writes its run directory); ``quiet`` hides progress bars.
Backend = Callable[[Sequence[Job], bool], None]


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-4"`` -> (0, 1, 2, 3, 4); ``"0,3,7"`` and ``"0-2,9"`` work too."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi if sep else lo)
        except ValueError:
            raise UsageError(f"--seeds {text!r}: expected e.g. 0-4 or 0,3,7") from None
        if first < 0 or last < first:
            raise UsageError(f"--seeds {text!r}: {part!r} is not a range of seeds >= 0")
        seeds.extend(range(first, last + 1))
    if len(set(seeds)) != len(seeds):
        raise UsageError(f"--seeds {text!r} names a seed twice")
    return tuple(seeds)


def plan(study: StudyConfig, out: Path) -> list[Job]:
    """Every (teacher, seed) job, validated: a bad option fails before anything runs."""
    jobs = []
    for teacher in study.teachers:
        for seed in study.seeds:
            config = resolve(
                study.preset,
                {
                    **study.overrides,
                    "teacher": teacher,
                    "teacher_options": study.teacher_options.get(teacher, {}),
                    "baseline": study.baseline,
                    "baseline_options": study.baseline_options,
                    "seed": seed,
                },
            )
            jobs.append(Job(teacher, seed, config, Path(out) / "runs" / teacher / f"seed-{seed}"))
    unknown = set(study.teacher_options) - set(study.teachers)
    if unknown:
        raise UsageError(f"options given for teacher(s) not in the study: {sorted(unknown)}")
    family = get_family(jobs[0].config.env)
    for job in {j.teacher: j for j in jobs}.values():
        check_teacher(family, job.teacher, job.config.teacher_options)
        if study.baseline != "random":
            check_teacher(family, study.baseline, job.config.baseline_options)
    return jobs


def is_done(job: Job, *, force: bool = False) -> bool:
    """True when ``job``'s run can be reused; a run of other settings raises unless ``force``."""
    config_path = job.out / "config.json"
    if not config_path.exists():
        return False
    if not same_settings(rundir.read_json(config_path), job.config):
        if not force:
            raise rundir.RunDirError(
                f"{job.out} was run with other settings than this study plans; use another "
                f"--out, or --force to redo it"
            )
        return False
    return aggregate.is_complete(job.out)


def check_out(out: Path, marker: str, kind: str, *, force: bool = False) -> None:
    """Refuse an ``out`` that is not empty and holds no ``kind`` (no ``marker`` file in it)."""
    busy = out.is_dir() and any(p.name != lock.LOCKFILE for p in out.iterdir())
    if busy and not (out / marker).exists() and not force:
        raise rundir.RunDirError(
            f"--out {out} is not empty and holds no {kind} (use --force to write into it)"
        )


def unfinished(jobs: Sequence[Job], *, force: bool = False) -> list[Job]:
    """The jobs whose runs cannot be reused (see `is_done`)."""
    return [job for job in jobs if not is_done(job, force=force)]


def run_job(job: Job, quiet: bool = True, threads: int = 1) -> None:
    """Run one comparison from scratch into ``job.out`` and time it (``timing.json``)."""
    torch.set_num_threads(threads)
    if job.out.exists():
        lock.check_free(job.out)  # not a cell another process is resuming
        shutil.rmtree(job.out)
    started = time.perf_counter()
    compare(job.config, rundir.create(job.out), quiet=quiet)
    rundir.write_json(job.out / "timing.json", {"wall_seconds": time.perf_counter() - started})


def run_sequential(jobs: Sequence[Job], quiet: bool) -> None:
    """The default backend: one job after the other, in this process."""
    with CellBar(len(jobs), desc="study runs", quiet=quiet) as cells:
        for i, job in enumerate(jobs, 1):
            log.info(
                "study run %d/%d: %s seed %d -> %s", i, len(jobs), job.teacher, job.seed, job.out
            )
            with cells.track():
                run_job(job, quiet, torch.get_num_threads())


def process_pool(workers: int, threads: int = 1) -> Backend:
    """A backend running jobs in ``workers`` fresh processes of ``threads`` torch threads."""

    def backend(jobs: Sequence[Job], quiet: bool) -> None:
        ctx = multiprocessing.get_context("spawn")
        with (
            ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool,
            CellBar(len(jobs), desc="study runs", quiet=quiet) as cells,
        ):
            futures = {pool.submit(run_job, job, True, threads): job for job in jobs}
            try:
                for n, future in enumerate(futures, 1):
                    with cells.track():
                        future.result()  # re-raises a failed run's error
                    job = futures[future]
                    log.info(
                        "study run %d/%d done: %s seed %d", n, len(jobs), job.teacher, job.seed
                    )
            except BaseException:
                pool.shutdown(cancel_futures=True)  # finished runs stay for a restart
                raise

    return backend


def run_study(
    study: StudyConfig,
    out: Path,
    *,
    backend: Backend = run_sequential,
    force: bool = False,
    quiet: bool = False,
    command: str | None = None,
) -> dict[str, Any]:
    """Run what is missing, then write study.json, study.md and the plot; returns the result."""
    started = time.perf_counter()
    out = Path(out)
    check_out(out, STUDY_CONFIG, "study", force=force)
    jobs = plan(study, out)
    pending = unfinished(jobs, force=force)
    log.info(
        "study: %d runs planned, %d reused, %d to run",
        len(jobs),
        len(jobs) - len(pending),
        len(pending),
    )
    lock.acquire(out)  # validated: held from the first write to the process's end
    rundir.write_json(out / STUDY_CONFIG, study.model_dump(mode="json"))
    if pending:
        backend(pending, quiet)
    result = aggregate.aggregate([job.out for job in jobs], root=out)
    result = {
        "study": study.model_dump(mode="json"),
        "command": command,
        "machine": aggregate.machine(),
        "wall_seconds": time.perf_counter() - started,
        "ran": len(pending),
        "reused": len(jobs) - len(pending),
        **result,
    }
    return aggregate.write_study(out, result)
