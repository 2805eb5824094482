"""Where a grid's cells run: in this process, in a process pool, batched, or on Ray.

An executor takes the pending cells and a `Progress` to report each finished (or failed)
cell to. Every cell ends as a normal ``compare`` run directory with a ``timing.json``:

* ``local``: one cell after the other in this process (``workers=1``) or one cell per
  task in a pool of ``workers`` fresh processes of ``threads`` torch threads;
* ``batched``: cells that differ only in their seed (`Cell.batch_key`) train together
  (`experiment.compare.compare_many`), the groups cut into pieces over ``workers``
  processes (``runner compare --seeds`` and ``runner study``);
* ``ray``: each cell a Ray task (`sweep_ray`, imported by `run.EXECUTORS` only then).

A `Progress` built with ``keep_going`` records a failed cell and lets the others go on
(``runner sweep``); without it the first failure cancels what has not started and is
raised (``runner study``, ``runner compare --seeds``): finished runs stay for a restart.
"""

from __future__ import annotations

import ipaddress
import logging
import multiprocessing
import shutil
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from acl_llm.runner.artifacts import lock, rundir
from acl_llm.runner.experiment.compare import compare_many
from acl_llm.runner.experiment.progress import CellBar
from acl_llm.runner.grid.plan import Cell

log = logging.getLogger(__name__)

#: Written by the driver while a sweep runs: finished, failed and running cells.
STATUS = "sweep_status.json"


class ExecutorSpec(BaseModel):
    """Where the cells run; not part of a cell's identity (a restart may change it)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["local", "batched", "ray"] = "local"
    workers: int = Field(1, ge=1, description="local, batched: processes; ray: CPUs of a local Ray")
    threads: int = Field(1, ge=1, description="local: torch threads per cell")
    address: str | None = Field(None, description="ray: cluster address (none: start one)")
    num_cpus: float = Field(1.0, gt=0, description="ray: CPUs per cell (also its threads)")
    max_retries: int = Field(3, ge=0, description="ray: reruns of a cell whose worker died")


class Progress:
    """What executors report to: a bar over cells and, for a sweep, ``sweep_status.json``.

    ``attempts`` holds, per cell, where each try ran (executors that know it: Ray reports
    the worker's pid and node when a task starts, so a retried cell has two entries).
    """

    def __init__(
        self,
        out: Path,
        total: int,
        reused: int,
        *,
        quiet: bool,
        keep_going: bool = False,
        status: bool = False,
        desc: str = "sweep",
    ) -> None:
        self.out = out
        self.total, self.reused = total, reused
        self.keep_going, self.status = keep_going, status
        self.done: list[str] = []
        self.failed: dict[str, dict[str, str]] = {}
        self.attempts: dict[str, list[dict[str, Any]]] = {}
        self.bar = CellBar(total, reused, desc=desc, quiet=quiet)
        self._write()

    def name(self, cell: Cell) -> str:
        return cell.out.relative_to(self.out).as_posix()

    def attempts_seen(self, attempts: dict[str, list[dict[str, Any]]]) -> None:
        """Executors that know where cells run: cell name -> its tries so far."""
        if attempts != self.attempts:
            self.attempts = {k: list(v) for k, v in attempts.items()}
            self._write()

    def finished(self, cell: Cell, error: BaseException | None = None) -> None:
        """One cell ended; without ``keep_going`` its error is raised here."""
        name = self.name(cell)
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
        if error is not None and not self.keep_going:
            raise error

    def running(self) -> list[str]:
        over = set(self.done) | set(self.failed)
        return [name for name in self.attempts if name not in over]

    def _write(self) -> None:
        if not self.status:
            return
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


#: Runs the pending cells, reporting each to the `Progress`.
Executor = Callable[[Sequence[Cell], ExecutorSpec, Progress], None]


def _fresh(cells: Sequence[Cell]) -> list[Path]:
    """Each cell's directory, emptied (an unfinished run is redone from scratch)."""
    for cell in cells:
        if cell.out.exists():
            lock.check_free(cell.out)  # not a cell another process is resuming
            shutil.rmtree(cell.out)
    return [rundir.create(cell.out) for cell in cells]


def run_cells(cells: Sequence[Cell], threads: int = 1, eval_workers: int = 1) -> None:
    """Cells trained together in this process (one when they differ in more than the
    seed), from scratch, each with ``timing.json`` (its share of the wall time)."""
    import torch

    torch.set_num_threads(threads)
    outs = _fresh(cells)
    started = time.perf_counter()
    compare_many([c.config for c in cells], outs, quiet=True, eval_workers=eval_workers)
    wall = time.perf_counter() - started
    for cell in cells:
        rundir.write_json(
            cell.out / "timing.json",
            {
                "wall_seconds": wall / len(cells),
                "batch_wall_seconds": wall,
                "runs_in_batch": len(cells),
            },
        )


def run_cell(cell: Cell, threads: int = 1) -> None:
    """One cell from scratch in this process (what a pool or a Ray task runs)."""
    run_cells([cell], threads)


def _in_pool(
    pieces: Sequence[Sequence[Cell]],
    workers: int,
    progress: Progress,
    task: Callable[..., None],
    *args: Any,
) -> None:
    """Each piece a task of ``workers`` fresh processes; every cell reported when its
    piece ends. A worker that dies breaks the pool: the cells not finished then fail."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures: dict[Future[None], Sequence[Cell]] = {
            pool.submit(task, piece, *args): piece for piece in pieces
        }
        try:
            for future in as_completed(futures):
                for cell in futures[future]:
                    progress.finished(cell, future.exception())
        except BaseException:
            pool.shutdown(cancel_futures=True)  # finished runs stay for a restart
            raise


def _each(pieces: Sequence[Sequence[Cell]], progress: Progress, **kwargs: Any) -> None:
    for piece in pieces:
        try:
            run_cells(piece, **kwargs)
        except Exception as exc:
            for cell in piece:
                progress.finished(cell, exc)
        else:
            for cell in piece:
                progress.finished(cell)


def run_local(cells: Sequence[Cell], spec: ExecutorSpec, progress: Progress) -> None:
    """One cell after another in this process, or one per task in a process pool."""
    pieces = [[cell] for cell in cells]
    if spec.workers == 1:
        _each(pieces, progress, threads=spec.threads)
    else:
        _in_pool(pieces, spec.workers, progress, run_cells, spec.threads)


def run_batched(cells: Sequence[Cell], spec: ExecutorSpec, progress: Progress) -> None:
    """Cells differing only in their seed train together, cut over ``workers``."""
    groups: dict[str, list[Cell]] = {}
    for cell in cells:
        groups.setdefault(cell.batch_key, []).append(cell)
    cuts = max(1, -(-spec.workers // len(groups)))  # ceil(workers / groups)
    pieces = [
        [group[i] for i in part]
        for group in groups.values()
        for part in np.array_split(np.arange(len(group)), min(cuts, len(group)))
    ]
    if spec.workers == 1:
        _each(pieces, progress, eval_workers=multiprocessing.cpu_count())
    else:
        _in_pool(pieces, spec.workers, progress, run_cells)


def is_loopback(address: str) -> bool:
    """True for a Ray address on this machine's loopback (127.x, ::1, localhost)."""
    host = address.removeprefix("ray://").rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
