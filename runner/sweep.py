"""Sweeps: a grid of comparisons run on a local process pool or on a Ray cluster.

A sweep is teachers x presets x variations x seeds. Every cell is one ``compare`` run in
``OUT/runs/<preset>/<teacher>[/<key>=<value>,...]/seed-<n>/``: the study's planning
(`study.plan`) builds and validates each cell's config, the study's reuse rule
(`study.is_done`) decides which cells are finished, `study.run_job` runs one, and
`aggregate` writes the same ``study.json`` / ``study.md`` as ``runner study``.

The grid comes from flags or from a TOML file (`load_spec`). ``set`` holds fixed
`RunConfig` values (dotted keys reach nested ones: ``dqn.eval_every``); ``vary`` holds
lists of values, and every combination of them is one more axis of the grid.

Executors take the pending cells and a `Progress` to report to. ``local`` runs them in
this process (1 worker) or in a pool of fresh processes; ``ray`` (`sweep_ray`, imported
only then) runs each cell as a Ray task. A failing cell is recorded and the others go
on; the failures are listed in ``study.json``, ``study.md`` and on the command line.
"""

from __future__ import annotations

import ipaddress
import itertools
import json
import logging
import multiprocessing
import os
import re
import time
import tomllib
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from . import aggregate, lock, rundir, study
from .errors import UsageError
from .progress import CellBar
from .study import Job, StudyConfig

log = logging.getLogger(__name__)

#: Marks a directory as a sweep's: the grid and executor of the last invocation.
SWEEP_CONFIG = "sweep_config.json"
#: Written by the driver while the sweep runs: finished, failed and running cells.
STATUS = "sweep_status.json"
#: Set by the grid's own axes, so neither ``set`` nor ``vary`` may name them.
AXES = frozenset({"preset", "teacher", "teacher_options", "baseline", "baseline_options", "seed"})


class MissingExtraError(UsageError):
    """The command needs an optional dependency that is not installed."""


class SweepGrid(BaseModel):
    """What a sweep runs: every teacher, preset, variation and seed against one baseline."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    teachers: tuple[str, ...] = Field(min_length=1)
    baseline: str = "random"
    presets: tuple[str, ...] = Field(("paper-50k",), min_length=1)
    seeds: tuple[int, ...] = Field((0, 1, 2, 3, 4), min_length=1)
    overrides: dict[str, Any] = Field(
        default_factory=dict,
        alias="set",
        description="RunConfig values of every cell; dotted keys set nested ones",
    )
    vary: dict[str, tuple[Any, ...]] = Field(
        default_factory=dict, description="dotted RunConfig key -> values, one axis each"
    )
    teacher_options: dict[str, dict[str, Any]] = Field(default_factory=dict)
    baseline_options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("seeds", mode="before")
    @classmethod
    def _seed_text(cls, value: Any) -> Any:
        return study.parse_seeds(value) if isinstance(value, str) else value

    @field_validator("overrides", mode="before")
    @classmethod
    def _nest_set(cls, value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        _refuse_axes("set", flatten(value))
        return nest(flatten(value))

    @field_validator("vary", mode="before")
    @classmethod
    def _flat_vary(cls, value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        flat = flatten(value)
        _refuse_axes("vary", flat)
        for key, values in flat.items():
            if not isinstance(values, list | tuple) or not values:
                raise ValueError(f"vary.{key}: expected a non-empty list of values")
            if len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
                raise ValueError(f"vary.{key}: a value is listed twice")
        return flat


class ExecutorSpec(BaseModel):
    """Where the cells run; not part of a cell's identity (a restart may change it)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["local", "ray"] = "local"
    workers: int = Field(1, ge=1, description="local: processes; ray: CPUs of a local Ray")
    threads: int = Field(1, ge=1, description="local: torch threads per cell")
    address: str | None = Field(None, description="ray: cluster address (none: start one)")
    num_cpus: float = Field(1.0, gt=0, description="ray: CPUs per cell (also its threads)")
    max_retries: int = Field(3, ge=0, description="ray: reruns of a cell whose worker died")


def _refuse_axes(table: str, flat: dict[str, Any]) -> None:
    for key in flat:
        if key.split(".")[0] in AXES:
            raise ValueError(
                f"{table}.{key}: {key.split('.')[0]} is an axis of the sweep "
                f"(use teachers, presets, seeds, teacher_options, baseline...)"
            )


def flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"dqn": {"lr": 1}}`` -> ``{"dqn.lr": 1}`` (a list is a leaf)."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def nest(flat: dict[str, Any]) -> dict[str, Any]:
    """``{"dqn.lr": 1}`` -> ``{"dqn": {"lr": 1}}``."""
    tree: dict[str, Any] = {}
    for key, value in flat.items():
        *parents, leaf = key.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"{key}: {part} is set both as a value and as a table")
        node[leaf] = value
    return tree


def load_spec(path: Path) -> tuple[SweepGrid, dict[str, Any]]:
    """The grid and the ``[executor]`` table of a TOML sweep file."""
    try:
        with Path(path).open("rb") as fh:
            data = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"--spec {path}: {getattr(exc, 'strerror', None) or exc}") from None
    executor = data.pop("executor", {})
    if not isinstance(executor, dict):
        raise UsageError(f"{path}: executor must be a table")
    return SweepGrid.model_validate(data), executor


def variants(vary: dict[str, tuple[Any, ...]]) -> list[dict[str, Any]]:
    """Every combination of the ``vary`` values, as flat dotted-key dicts."""
    keys = sorted(vary)
    return [
        dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(vary[k] for k in keys))
    ]


def _slug(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", text)


def cell_name(preset: str, teacher: str, variant: dict[str, Any], seed: int) -> str:
    """``smoke/rules/steps_per_env=500/seed-0``: the cell's directory below ``runs/``."""
    parts = [preset, teacher]
    if variant:
        parts.append(",".join(f"{k}={_slug(v)}" for k, v in sorted(variant.items())))
    return "/".join([*parts, f"seed-{seed}"])


def plan(grid: SweepGrid, out: Path) -> list[Job]:
    """Every cell, validated (by the study's planner) before anything runs."""
    jobs: list[Job] = []
    for preset in grid.presets:
        for variant in variants(grid.vary):
            overrides = nest({**flatten(grid.overrides), **variant})
            config = StudyConfig(
                preset=preset,
                teachers=grid.teachers,
                baseline=grid.baseline,
                seeds=grid.seeds,
                overrides=overrides,
                teacher_options=grid.teacher_options,
                baseline_options=grid.baseline_options,
            )
            for job in study.plan(config, out):
                name = cell_name(preset, job.teacher, variant, job.seed)
                jobs.append(replace(job, out=Path(out) / "runs" / name))
    names = [job.out for job in jobs]
    if len(set(names)) != len(names):
        raise UsageError(
            "two cells of the sweep get the same directory name: make the "
            "vary values differ in letters, digits or . _ + -"
        )
    return jobs


class Progress:
    """What executors report to: a bar over cells and ``sweep_status.json``.

    ``attempts`` holds, per cell, where each try ran (executors that know it: Ray reports
    the worker's pid and node when a task starts, so a retried cell has two entries).
    """

    def __init__(self, out: Path, total: int, reused: int, *, quiet: bool) -> None:
        self.out = out
        self.total, self.reused = total, reused
        self.done: list[str] = []
        self.failed: dict[str, dict[str, str]] = {}
        self.attempts: dict[str, list[dict[str, Any]]] = {}
        self.bar = CellBar(total, reused, desc="sweep", quiet=quiet)
        self._write()

    def name(self, job: Job) -> str:
        return job.out.relative_to(self.out).as_posix()

    def attempts_seen(self, attempts: dict[str, list[dict[str, Any]]]) -> None:
        """Executors that know where cells run: cell name -> its tries so far."""
        if attempts != self.attempts:
            self.attempts = {k: list(v) for k, v in attempts.items()}
            self._write()

    def finished(self, job: Job, error: BaseException | None = None) -> None:
        name = self.name(job)
        if error is None:
            self.done.append(name)
        else:
            self.failed[name] = {
                "error": _one_line(error),
                "traceback": "".join(traceback.format_exception(error)),
            }
            log.error("cell %s failed: %s", name, self.failed[name]["error"])
        self.bar.finished(failed=error is not None)
        self._write()

    def running(self) -> list[str]:
        over = set(self.done) | set(self.failed)
        return [name for name in self.attempts if name not in over]

    def _write(self) -> None:
        rundir.write_json(
            self.out / STATUS,
            {
                "cells": self.total,
                "reused": self.reused,
                "done": self.done,
                "failed": {k: v["error"] for k, v in self.failed.items()},
                "running": self.running(),
                "attempts": self.attempts,
            },
        )

    def close(self) -> None:
        self.bar.close()


def _one_line(error: BaseException) -> str:
    cause = getattr(error, "cause", None)  # Ray wraps a task's exception
    shown = cause if isinstance(cause, BaseException) else error
    text = str(shown).strip().splitlines()
    return f"{type(shown).__name__}: {text[0] if text else ''}".rstrip(": ")


#: Runs the pending cells, reporting each to the `Progress`; a cell's error is reported,
#: not raised.
Executor = Callable[[Sequence[Job], ExecutorSpec, Progress], None]


def run_local(jobs: Sequence[Job], spec: ExecutorSpec, progress: Progress) -> None:
    """In this process (``workers=1``) or in ``workers`` fresh processes.

    A worker process that dies breaks a process pool: the cells not finished then are
    reported failed, and the next invocation runs them again.
    """
    if spec.workers == 1:
        for job in jobs:
            try:
                study.run_job(job, True, spec.threads)
            except Exception as exc:  # one failing cell does not stop the sweep
                progress.finished(job, exc)
            else:
                progress.finished(job)
        return
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=spec.workers, mp_context=ctx) as pool:
        futures = {pool.submit(study.run_job, job, True, spec.threads): job for job in jobs}
        try:
            for future in as_completed(futures):
                progress.finished(futures[future], future.exception())
        except BaseException:
            pool.shutdown(cancel_futures=True)  # finished cells stay for a restart
            raise


def ray_executor(spec: ExecutorSpec) -> Executor:
    """`sweep_ray.run`: each cell a Ray task. Raises `MissingExtraError` without Ray."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if not spec.address or is_loopback(spec.address):
        # Read when Ray is imported: a Ray on this machine only (started for the sweep, or
        # joined on the loopback) then stays on the loopback, not the network address.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        from . import sweep_ray
    except ImportError as exc:
        if exc.name is None or exc.name.split(".")[0] != "ray":
            raise
        raise MissingExtraError(
            "--executor ray needs Ray, which is not installed: "
            "pip install 'acl-llm[ray]' (or pip install -e '.[ray]' in a checkout)"
        ) from None
    return sweep_ray.run


def is_loopback(address: str) -> bool:
    """True for a Ray address on this machine's loopback (127.x, ::1, localhost)."""
    host = address.removeprefix("ray://").rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


#: Executor kind -> a function giving the executor (importing what it needs).
EXECUTORS: dict[str, Callable[[ExecutorSpec], Executor]] = {
    "local": lambda _: run_local,
    "ray": ray_executor,
}


def run_sweep(
    grid: SweepGrid,
    executor: ExecutorSpec,
    out: Path,
    *,
    force: bool = False,
    quiet: bool = False,
    command: str | None = None,
) -> dict[str, Any]:
    """Run the cells not finished yet, then write the aggregate; returns the result."""
    started = time.perf_counter()
    out = Path(out)
    study.check_out(out, SWEEP_CONFIG, "sweep", force=force)
    jobs = plan(grid, out)
    pending = study.unfinished(jobs, force=force)
    log.info(
        "sweep: %d cells, %d finished before, %d to run on %s",
        len(jobs),
        len(jobs) - len(pending),
        len(pending),
        executor.kind,
    )
    execute = EXECUTORS[executor.kind](executor) if pending else None  # a missing extra: now
    lock.acquire(out)  # validated: held from the first write to the process's end
    rundir.write_json(
        out / SWEEP_CONFIG,
        {
            "grid": grid.model_dump(mode="json", by_alias=True),
            "executor": executor.model_dump(mode="json"),
        },
    )
    progress = Progress(out, len(jobs), len(jobs) - len(pending), quiet=quiet)
    try:
        if execute is not None:
            execute(pending, executor, progress)
    finally:
        progress.close()
    finished = [job.out for job in jobs if aggregate.is_complete(job.out)]
    result = aggregate.aggregate(finished, root=out)
    for group in result["groups"]:  # the cell's directory without the seed names the group
        group["label"] = Path(group["runs"][0]).parent.relative_to("runs").as_posix()
    failed = [{"run": name, **info} for name, info in sorted(progress.failed.items())]
    result = {
        "sweep": grid.model_dump(mode="json", by_alias=True),
        "executor": executor.model_dump(mode="json"),
        "command": command,
        "machine": aggregate.machine(),
        "wall_seconds": time.perf_counter() - started,
        "cells": len(jobs),
        "ran": len(progress.done),
        "reused": len(jobs) - len(pending),
        "failed": failed,
        **result,
    }
    return aggregate.write_study(out, result)
