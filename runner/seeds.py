"""One comparison over many seeds: seeds trained together, spread over CPU cores.

``compare_seeds`` splits the seeds into one group per worker process; each worker
runs `compare_many` on its group (all Model 1 runs of the group side by side, then
all Model 2 runs) and writes ``OUT/seed-S/`` as `compare` would. The parent then
writes ``OUT/summary.json`` and ``OUT/report.md``: per-seed results and the mean with
a 95 % t-interval of each model and of the paired difference, and beside them the robust
statistics of `stats.compare_arms` (``robust``: IQM, P(improvement), power) with the
performance profiles in ``OUT/profile.png``.

`batched_backend` is the same idea as a `runner study` backend: the study's jobs that
differ only in their seed train together, spread over the worker processes.
"""

from __future__ import annotations

import multiprocessing
import shutil
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from . import lock, rundir, stats_report, teacher_warnings
from .aggregate import mean_interval
from .compare import compare_many
from .config import RunConfig
from .errors import UsageError
from .progress import CellBar
from .report import MODELS
from .stats import compare_arms
from .study import Backend, Job, parse_seeds

__all__ = ["batched_backend", "compare_seeds", "parse_seeds", "summarize_seeds"]


#: The performance profiles of both models, beside report.md.
PROFILE_PNG = "profile.png"


def seed_dir(out: Path, seed: int) -> Path:
    return out / f"seed-{seed}"


def compare_seeds(
    config: RunConfig,
    seeds: Sequence[int],
    out: Path,
    *,
    workers: int | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    """Compare Model 1 and Model 2 for every seed; write per-seed dirs and the summary."""
    if not seeds:
        raise UsageError("no seeds to run")
    started = time.perf_counter()
    workers = max(1, min(workers or default_workers(), len(seeds)))
    configs = [config.model_copy(update={"seed": s}) for s in seeds]
    groups = [list(g) for g in np.array_split(np.arange(len(seeds)), workers)]
    lock.acquire(out)  # validated: held from the first write to the process's end
    rundir.write_json(
        out / "sweep.json",
        {"seeds": list(seeds), "workers": workers, "config": config.model_dump(mode="json")},
    )
    jobs = [([configs[i] for i in g], [seed_dir(out, seeds[i]) for i in g]) for g in groups]
    with CellBar(len(seeds), desc="seeds", quiet=quiet) as cells:
        if workers == 1:
            with cells.track(len(seeds)):
                _run_group(*jobs[0], quiet, eval_workers=default_workers())
        else:
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                futures = {
                    pool.submit(_run_group, c, o, quiet or n > 0): len(c)
                    for n, (c, o) in enumerate(jobs)
                }
                for future in as_completed(futures):
                    cells.finished(futures[future], failed=future.exception() is not None)
                    future.result()
    summary = summarize_seeds(out, seeds)
    write_seeds_report(out, config, summary, workers, time.perf_counter() - started)
    return summary


def default_workers() -> int:
    """Worker processes by default: one per CPU core."""
    return multiprocessing.cpu_count()


def _run_group(
    configs: list[RunConfig], outs: list[Path], quiet: bool, eval_workers: int = 1
) -> None:
    """A worker: one torch thread, the group's seeds trained together."""
    import torch

    torch.set_num_threads(1)
    compare_many(configs, outs, quiet=quiet, eval_workers=eval_workers)


def batched_backend(workers: int = 1) -> Backend:
    """A `runner study` backend: jobs differing only in their seed train together.

    Jobs are grouped by `Job.batch_key`; a group is cut into as many pieces as there
    are workers to spare, and each piece runs as one `compare_many` in a worker process
    (in this process when ``workers`` is 1). Each run's ``timing.json`` holds its share
    of its piece's wall time.
    """

    def backend(jobs: Sequence[Job], quiet: bool) -> None:
        groups: dict[str, list[Job]] = {}
        for job in jobs:
            groups.setdefault(job.batch_key, []).append(job)
        cuts = max(1, -(-workers // len(groups)))  # ceil(workers / groups)
        pieces = [
            [group[i] for i in part]
            for group in groups.values()
            for part in np.array_split(np.arange(len(group)), min(cuts, len(group)))
        ]
        with CellBar(len(jobs), desc="study runs", quiet=quiet) as cells:
            if workers == 1:
                for piece in pieces:
                    with cells.track(len(piece)):
                        _run_jobs(piece, quiet)
                return
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                futures = {pool.submit(_run_jobs, piece, True): len(piece) for piece in pieces}
                try:
                    for future in as_completed(futures):
                        cells.finished(futures[future], failed=future.exception() is not None)
                        future.result()
                except BaseException:
                    pool.shutdown(cancel_futures=True)  # finished runs stay for a restart
                    raise

    return backend


def _run_jobs(jobs: list[Job], quiet: bool) -> None:
    """Study jobs of one batch, from scratch, with ``timing.json`` for each."""
    for job in jobs:
        if job.out.exists():
            lock.check_free(job.out)  # not a cell another process is resuming
            shutil.rmtree(job.out)
    started = time.perf_counter()
    _run_group([j.config for j in jobs], [rundir.create(j.out) for j in jobs], quiet)
    wall = time.perf_counter() - started
    for job in jobs:
        rundir.write_json(
            job.out / "timing.json",
            {
                "wall_seconds": wall / len(jobs),
                "batch_wall_seconds": wall,
                "runs_in_batch": len(jobs),
            },
        )


def summarize_seeds(out: Path, seeds: Sequence[int]) -> dict[str, Any]:
    """``OUT/summary.json`` from every ``OUT/seed-S/summary.json``; returns it."""
    per_seed, per_env = [], []
    for seed in seeds:
        s = rundir.read_json(seed_dir(out, seed) / "summary.json")
        per_seed.append(
            {
                "seed": seed,
                **{m: s[m]["mean_return"] for m in MODELS},
                "delta": s["delta_mean_return"],
                "teacher_warnings": s.get("teacher_warnings", []),
                "model2_is_model1": bool(s.get("model2_is_model1")),
            }
        )
        per_env.append([[e["mean_return"] for e in s[m]["per_env"]] for m in MODELS])
    summary: dict[str, Any] = {
        "seeds": list(seeds),
        "per_seed": per_seed,
    }
    for m in MODELS:
        stat = mean_interval([p[m] for p in per_seed])
        summary[m] = {"mean_return": stat.pop("mean"), **stat}
    delta = mean_interval([p["delta"] for p in per_seed])  # paired: same seed, same test set
    summary["delta_mean_return"] = delta.pop("mean")
    summary["delta"] = delta
    summary["robust"] = compare_arms(
        [p["model1"] for p in per_seed],
        [p["model2"] for p in per_seed],
        [e[0] for e in per_env],
        [e[1] for e in per_env],
    )
    rundir.write_json(out / "summary.json", summary)
    return summary


def _fmt(mean: float, stat: dict[str, Any]) -> str:
    if stat["ci95"] is None:
        return f"{mean:.2f} (one seed: no interval)"
    lo, hi = stat["ci95"]
    return f"{mean:.2f} [{lo:.2f}, {hi:.2f}]"


def write_seeds_report(
    out: Path, config: RunConfig, summary: dict[str, Any], workers: int, wall_seconds: float
) -> Path:
    """``OUT/report.md``: the mean and 95 % interval of each model and of the difference."""
    n = len(summary["seeds"])
    lines = [
        "# Curriculum comparison over seeds",
        "",
        f"Preset `{config.preset}`, env `{config.env}`, teacher `{config.teacher}` against "
        f"baseline `{config.baseline}`, learner `{config.learner}`; {n} seeds "
        f"({', '.join(map(str, summary['seeds']))}), {workers} worker process(es), "
        f"wall time {wall_seconds:.1f} s. Each seed's full run is in `seed-S/`.",
        "",
        "Mean test return over seeds, with the 95 % t-interval of the mean "
        f"({n - 1} degrees of freedom); the difference is paired by seed.",
        "",
        "| | mean test return [95 % CI] | std over seeds |",
        "|---|---:|---:|",
    ]
    rows = (
        ("model1", f"model1 ({config.teacher})", summary["model1"]["mean_return"]),
        ("model2", f"model2 ({config.baseline})", summary["model2"]["mean_return"]),
        ("delta", "model1 - model2", summary["delta_mean_return"]),
    )
    for key, label, mean in rows:
        stat = summary[key]
        std = "" if stat["std"] is None else f"{stat['std']:.2f}"
        lines.append(f"| {label} | {_fmt(mean, stat)} | {std} |")
    arms = [(f"model1 ({config.teacher})", f"model2 ({config.baseline})", summary["robust"])]
    stats_report.plot_profiles(out / PROFILE_PNG, arms)
    lines += ["", *stats_report.markdown(arms, PROFILE_PNG)]
    lines += ["| seed | model1 | model2 | model1 - model2 | report |", "|---:|---:|---:|---:|---|"]
    for p in summary["per_seed"]:
        delta = teacher_warnings.SAME_RUN if p["model2_is_model1"] else f"{p['delta']:+.2f}"
        lines.append(
            f"| {p['seed']} | {p['model1']:.2f} | {p['model2']:.2f} | {delta} | "
            f"[seed-{p['seed']}](seed-{p['seed']}/report.md) |"
        )
    lines += teacher_warnings.warning_lines(summary)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
