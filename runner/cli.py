"""The ``runner`` command: compare, train, evaluate.

Only this module (with runner/errors.py) turns errors into messages and exit codes.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from acl_llm.envs import get_family
from acl_llm.teachers import TEACHERS

from . import (
    aggregate,
    lock,
    probe,
    report,
    rundir,
    stats_report,
    studyfiles,
    teacher_warnings,
    tensorboard,
)
from .cli_extra import add_list, add_train_params, cmd_list, family_names, fixed_params, names
from .compare import ModelSpec, build_teacher, compare, evaluate_model, train_model
from .config import PRESETS, RunConfig, load_run_config, resolve
from .errors import USAGE_ERRORS, UsageError, resume_command, run_command  # noqa: F401
from .guards import refuse_unfinished, say_if_finished
from .llm_flags import DefaultsFormatter, add_llm_flags, llm_options
from .registry import LEARNERS

log = logging.getLogger("acl_llm")


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="paper-50k", help=f"one of {', '.join(PRESETS)}")
    p.add_argument("--out", type=Path, required=True, help="run directory to write")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--seed", type=int)
    p.add_argument("--env", help=f"env family: {family_names()} (default: the preset's)")
    p.add_argument("--steps-per-env", type=int, help="P_feedback")
    p.add_argument("--n-envs", type=int, help="N_envs")
    p.add_argument("--total-steps", type=int, help="T")
    p.add_argument("--eval-episodes", type=int, help="episodes per evaluation point")
    p.add_argument("--eval-every", type=int, help="T_eval: steps between evaluations")
    p.add_argument("--test-envs", type=int)
    p.add_argument("--test-episodes", type=int)
    p.add_argument("--test-seed", type=int)
    p.add_argument(
        "--default-env-episodes",
        type=int,
        help="also evaluate on the family's default environment (0: not)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        help="checkpoint every N steps too (always at environment switches)",
    )
    p.add_argument("--learner", help=f"{names(LEARNERS)} (default fast-dqn)")
    p.add_argument(
        "--learner-option",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="a learner hyperparameter, e.g. learning_rate=0.0005 (repeatable)",
    )
    p.epilog = "Run settings left unset (--seed to --learner) take the --preset's values."
    _add_process(p)


def _add_process(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bars, warnings only")
    p.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="runner", description="Automatic curriculum learning runs.")
    sub = ap.add_subparsers(dest="command", required=True)
    c = sub.add_parser("compare", help="Model 1 (teacher) against Model 2 (baseline)")
    _add_common(c)
    c.add_argument("--teacher", default="rules", help=f"teacher of Model 1: {names(TEACHERS)}")
    c.add_argument(
        "--teacher-option",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="a teacher setting, e.g. harder_step=0.2 (repeatable)",
    )
    c.add_argument(
        "--baseline",
        default="random",
        help="Model 2: random (Model 1's environments in random order) or a teacher",
    )
    c.add_argument("--baseline-budget", choices=["same", "fixed"])
    c.add_argument("--curriculum", type=Path, help="curriculum.json for --teacher replay")
    add_llm_flags(c)
    c.add_argument(
        "--seeds",
        help="several seeds trained together, e.g. 0-4 or 1,3,7: "
        "OUT/seed-S/ per seed, OUT/summary.json with 95 %% intervals",
    )
    c.add_argument("--workers", type=int, help="processes for --seeds (default: CPU cores)")
    t = sub.add_parser("train", help="train one model on one fixed environment")
    _add_common(t)
    add_train_params(t)
    t.add_argument("--steps", type=int, help="training steps (default: P_feedback)")
    c.add_argument(
        "--baseline-option",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="a setting of a teacher used as --baseline (repeatable)",
    )
    s = sub.add_parser("study", help="every teacher against the baseline, over several seeds")
    _add_common(s)
    s.add_argument("--teachers", required=True, help="comma-separated teacher names")
    s.add_argument("--seeds", default="0-4", help="e.g. 0-4 or 0,3,7 (default 0-4)")
    s.add_argument("--baseline", default="random")
    s.add_argument("--baseline-budget", choices=["same", "fixed"])
    s.add_argument(
        "--teacher-option",
        action="append",
        default=[],
        metavar="TEACHER.KEY=JSON",
        help="a setting of one teacher, e.g. alp-gmm.fit_every=100 (repeatable)",
    )
    s.add_argument("--baseline-option", action="append", default=[], metavar="KEY=JSON")
    s.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes; the seeds of a teacher train together (default 1: in this process)",
    )
    _add_sweep(sub)
    studyfiles.add_parser(sub)
    b = sub.add_parser("bench", help="training and evaluation speed, side by side")
    b.add_argument("--quick", action="store_true", help="smaller sizes (about a minute)")
    b.add_argument("--env", help=f"env family: {family_names()} (default lunar-lander)")
    b.add_argument("--steps", type=int, help="measured steps of each single-run row")
    b.add_argument("--runs", type=int, help="K: runs trained together")
    b.add_argument("--batched-steps", type=int, help="measured steps of each batched run")
    b.add_argument("--workers", type=int, help="processes of the batched rows (default 2)")
    b.add_argument("--eval-envs", type=int)
    b.add_argument("--eval-episodes", type=int)
    b.add_argument("--no-sb3", action="store_true", help="leave Stable-Baselines3 out")
    b.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    b.add_argument("--quiet", action="store_true")
    e = sub.add_parser("evaluate", help="evaluate the models of a run on its test set")
    e.add_argument("run_dir", type=Path)
    e.add_argument("--out", type=Path, help="where to write (default: the run directory)")
    e.add_argument("--test-envs", type=int)
    e.add_argument("--test-episodes", type=int)
    e.add_argument("--quiet", action="store_true")
    probe.add_parser(sub)
    r = sub.add_parser("resume", help="continue a compare run that was stopped or killed")
    r.add_argument("run_dir", type=Path)
    _add_process(r)
    add_list(sub)
    for command in sub.choices.values():
        command.formatter_class = DefaultsFormatter
        command.add_argument("--debug", action="store_true", help="tracebacks of errors")
    return ap


def _add_sweep(sub: Any) -> None:
    w = sub.add_parser("sweep", help="a grid of comparisons on a process pool or on Ray")
    w.add_argument("--out", type=Path, required=True, help="sweep directory to write")
    w.add_argument("--spec", type=Path, help="TOML file holding the grid (instead of its flags)")
    grid = w.add_argument_group("the grid (or --spec FILE)")
    grid.add_argument("--teachers", help="comma-separated teacher names")
    grid.add_argument("--baseline", help="'random' (default) or a teacher")
    grid.add_argument("--presets", help="comma-separated presets (default paper-50k)")
    grid.add_argument("--seeds", help="e.g. 0-9 or 0,3,7 (default 0-4)")
    grid.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="a config value of every cell, e.g. dqn.eval_every=500 (repeatable)",
    )
    grid.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="one more axis: each value a cell, e.g. steps_per_env=500,1000",
    )
    grid.add_argument("--teacher-option", action="append", default=[], metavar="TEACHER.KEY=JSON")
    grid.add_argument("--baseline-option", action="append", default=[], metavar="KEY=JSON")
    ex = w.add_argument_group("where cells run (overrides the spec's [executor] table)")
    ex.add_argument("--executor", choices=["local", "ray"])
    ex.add_argument("--workers", type=int, help="local: processes at once (default 1)")
    ex.add_argument("--threads", type=int, help="local: torch threads per cell (default 1)")
    ex.add_argument("--address", help="ray: the cluster to join (default: start a local Ray)")
    ex.add_argument("--num-cpus", type=float, help="ray: CPUs per cell (default 1)")
    ex.add_argument("--max-retries", type=int, help="ray: reruns of a cell whose worker died")
    w.add_argument("--force", action="store_true", help="redo cells run with other settings")
    w.add_argument("--quiet", action="store_true", help="no progress bar, warnings only")
    w.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")


def _options(pairs: Sequence[str], flag: str = "--teacher-option") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise UsageError(f"{flag} {pair!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    keys = [
        "seed",
        "env",
        "steps_per_env",
        "n_envs",
        "total_steps",
        "eval_episodes",
        "test_envs",
        "test_episodes",
        "test_seed",
        "checkpoint_every",
        "learner",
        "default_env_episodes",
    ]
    values = {k: getattr(args, k) for k in keys}
    if args.eval_every is not None:
        values["dqn"] = {"eval_every": args.eval_every}
    if args.learner_option:
        values["learner_options"] = _options(args.learner_option, "--learner-option")
    return values


def cmd_compare(args: argparse.Namespace) -> int:
    overrides = _overrides(args)
    options = _options(args.teacher_option)
    if args.curriculum is not None:
        options["curriculum"] = str(args.curriculum)
    options.update(llm_options(args))
    overrides.update(
        teacher=args.teacher,
        teacher_options=options,
        baseline=args.baseline,
        baseline_budget=args.baseline_budget,
        baseline_options=_options(args.baseline_option),
    )
    config = resolve(args.preset, overrides)
    if args.seeds is not None:
        return _compare_seeds(args, config)
    out = rundir.prepare(args.out, force=args.force)
    with GracefulStop() as stop:
        summary = compare(
            config,
            out,
            quiet=args.quiet,
            stop_requested=stop.requested,
            eval_workers=os.cpu_count() or 1,
        )
    _print_summary(config, summary, out)
    return 0


def _print_summary(config: RunConfig, summary: dict[str, Any], out: Path) -> None:
    m1, m2 = summary["model1"]["mean_return"], summary["model2"]["mean_return"]
    print(
        f"model1 ({config.teacher}): {m1:.2f}  model2 ({config.baseline}): {m2:.2f}  "
        f"{teacher_warnings.delta_text(summary)}",
        *filter(None, map(report.llm_line, (summary["model1"], summary["model2"]))),
        sep="  ",
    )
    print(
        "teacher wait: "
        + ", ".join(f"{m} {summary[m].get('teacher_wait_s', 0):.1f} s" for m in report.MODELS)
    )
    print(f"report: {out / 'report.md'}")
    teacher_warnings.print_warnings(summary)


def _run_config(run_dir: Path) -> RunConfig:
    """The configuration a run directory was written with."""
    try:
        return load_run_config(rundir.read_json(run_dir / "config.json"))
    except FileNotFoundError:
        raise rundir.RunDirError(f"{run_dir} holds no config.json: not a run directory") from None


def cmd_resume(args: argparse.Namespace) -> int:
    run_dir: Path = args.run_dir
    config = _run_config(run_dir)
    if say_if_finished(run_dir):  # nothing is changed
        return 0
    rundir.prepare(run_dir, force=True)  # writable, before any training
    with GracefulStop() as stop:
        summary = compare(
            config,
            run_dir,
            quiet=args.quiet,
            resume=True,
            stop_requested=stop.requested,
            eval_workers=os.cpu_count() or 1,
        )
    _print_summary(config, summary, run_dir)
    return 0


class GracefulStop:
    """The first Ctrl-C asks the run to stop at its next safe point (it checkpoints);
    a second one interrupts at once."""

    def __init__(self) -> None:
        self._asked = False
        self._previous: Any = None

    def requested(self) -> bool:
        return self._asked

    def _handle(self, signum: int, frame: Any) -> None:
        if self._asked:
            raise KeyboardInterrupt
        self._asked = True
        print("stopping at the next safe point (Ctrl-C again to abort now)...", file=sys.stderr)

    def __enter__(self) -> GracefulStop:
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        signal.signal(signal.SIGINT, self._previous)


def _compare_seeds(args: argparse.Namespace, config: RunConfig) -> int:
    from .seeds import compare_seeds, parse_seeds

    seeds = parse_seeds(args.seeds)
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be at least 1 (got {args.workers})")
    out = rundir.prepare(args.out, force=args.force)
    summary = compare_seeds(config, seeds, out, workers=args.workers, quiet=args.quiet)
    for key, label in (("model1", config.teacher), ("model2", config.baseline)):
        ci = summary[key]["ci95"]
        interval = f"  95% CI [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else ""
        print(f"{key} ({label}): {summary[key]['mean_return']:.2f}{interval}")
    ci = summary["delta"]["ci95"]
    interval = f"  95% CI [{ci[0]:+.2f}, {ci[1]:+.2f}]" if ci else ""
    print(f"delta: {summary['delta_mean_return']:+.2f}{interval}  ({len(seeds)} seeds)")
    print(stats_report.short(summary["robust"]))
    print(f"report: {out / 'report.md'}")
    teacher_warnings.print_warnings(summary)
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    overrides = _overrides(args)
    base = resolve(args.preset, overrides)
    params = fixed_params(args, base.env)
    steps = args.steps or base.steps_per_env
    stage = {"params": params, "steps": steps}
    config = resolve(
        args.preset,
        {
            **overrides,
            "teacher": "replay",
            "baseline": "none",
            "teacher_options": {"stages": [stage]},
            "steps_per_env": min(steps, base.steps_per_env),
            "total_steps": steps,
            "n_envs": 1,
        },
    )
    out = rundir.prepare(args.out, force=args.force)
    family = get_family(config.env)
    teacher = build_teacher(family, "replay", config.teacher_options, config.seeds()["teacher"])
    lock.acquire(out)  # until the command ends
    rundir.write_json(out / "config.json", config.model_dump(mode="json"))
    spec = ModelSpec("model", "fixed environment", teacher, 1, steps)
    model = train_model(config, family, spec, out, quiet=args.quiet)
    evaluate_model(config, family, model.learner, out)
    mean = sum(e["mean_return"] for e in rundir.read_json(out / "eval.json")) / config.test_envs
    print(f"mean test return: {mean:.2f}  ({out / 'eval.json'})")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    run_dir: Path = args.run_dir
    config = _run_config(run_dir)
    updates = {
        k: v
        for k, v in (("test_envs", args.test_envs), ("test_episodes", args.test_episodes))
        if v is not None
    }
    config = config.model_copy(update=updates)
    out = args.out or run_dir
    refuse_unfinished(run_dir)
    for folder in {run_dir, out}:
        lock.acquire(folder)
    family = get_family(config.env)
    models = [m for m in report.MODELS if (run_dir / m / "model.pt").exists()]
    if not models and (run_dir / "model.pt").exists():
        models = ["."]
    if not models:
        raise rundir.RunDirError(f"{run_dir} holds no model.pt")
    from .registry import make_learner

    sample = family.make(family.params(family.default_params), 0)
    for name in models:
        learner = make_learner(config, sample)
        learner.load(run_dir / name / "model.pt")
        evaluate_model(config, family, learner, Path(out) / name, os.cpu_count() or 1)
    if models != ["."]:
        summary = report.summarize(Path(out))
        print(
            json.dumps(
                {k: v for k, v in summary.items() if k != "model1" and k != "model2"}
                | {m: summary[m]["mean_return"] for m in models}
            )
        )
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from .seeds import batched_backend
    from .study import StudyConfig, parse_seeds, run_study

    if args.seed is not None:
        raise UsageError("runner study takes --seeds (e.g. 0-4), not --seed")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1 (got {args.workers})")
    overrides = {k: v for k, v in _overrides(args).items() if k != "seed" and v is not None}
    if args.baseline_budget is not None:
        overrides["baseline_budget"] = args.baseline_budget
    study = StudyConfig(
        preset=args.preset,
        teachers=_names(args.teachers),
        baseline=args.baseline,
        seeds=parse_seeds(args.seeds),
        overrides=overrides,
        teacher_options=_teacher_options(args.teacher_option),
        baseline_options=_options(args.baseline_option),
    )
    backend = batched_backend(args.workers)  # seeds of one teacher train together
    result = run_study(
        study,
        args.out,
        backend=backend,
        force=args.force,
        quiet=args.quiet,
        command="runner " + shlex.join(args.argv),
    )
    for g in result["groups"]:
        print(aggregate.group_line(g))
    print(f"ran {result['ran']}, reused {result['reused']}; report: {args.out / 'study.md'}")
    return 0


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _teacher_options(pairs: Sequence[str]) -> dict[str, dict[str, Any]]:
    per_teacher: dict[str, dict[str, Any]] = {}
    for pair in pairs:
        name, dot, rest = pair.partition(".")
        if not dot or not name:
            raise UsageError(f"--teacher-option {pair!r}: expected TEACHER.KEY=VALUE")
        per_teacher.setdefault(name, {}).update(_options([rest]))
    return per_teacher


def _vary(pairs: Sequence[str]) -> dict[str, list[Any]]:
    """``KEY=[1,2]`` (a JSON list) or ``KEY=1,2`` (each item JSON, else a string)."""
    out: dict[str, list[Any]] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise UsageError(f"--vary {pair!r}: expected KEY=V1,V2 or KEY=[JSON, ...]")
        whole = _options([pair], "--vary")[key]
        out[key] = (
            whole
            if isinstance(whole, list)
            else [_options([f"v={item}"], "--vary")["v"] for item in value.split(",")]
        )
    return out


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import ExecutorSpec, SweepGrid, load_spec, run_sweep

    grid_flags = {
        "--teachers": args.teachers,
        "--baseline": args.baseline,
        "--presets": args.presets,
        "--seeds": args.seeds,
        "--set": args.set,
        "--vary": args.vary,
        "--teacher-option": args.teacher_option,
        "--baseline-option": args.baseline_option,
    }
    executor: dict[str, Any] = {}
    if args.spec is not None:
        given = [flag for flag, value in grid_flags.items() if value]
        if given:
            raise UsageError(f"--spec {args.spec} holds the grid: drop {', '.join(given)}")
        grid, executor = load_spec(args.spec)
    else:
        if not args.teachers:
            raise UsageError("runner sweep needs --teachers (or --spec FILE)")
        values: dict[str, Any] = {
            "teachers": _names(args.teachers),
            "set": _options(args.set, "--set"),
            "vary": _vary(args.vary),
            "teacher_options": _teacher_options(args.teacher_option),
            "baseline_options": _options(args.baseline_option, "--baseline-option"),
        }
        for key in ("baseline", "seeds"):
            if getattr(args, key) is not None:
                values[key] = getattr(args, key)
        if args.presets is not None:
            values["presets"] = _names(args.presets)
        grid = SweepGrid.model_validate(values)
    flags = {
        "kind": args.executor,
        "workers": args.workers,
        "threads": args.threads,
        "address": args.address,
        "num_cpus": args.num_cpus,
        "max_retries": args.max_retries,
    }
    spec = ExecutorSpec.model_validate(
        {**executor, **{k: v for k, v in flags.items() if v is not None}}
    )
    result = run_sweep(
        grid,
        spec,
        args.out,
        force=args.force,
        quiet=args.quiet,
        command="runner " + shlex.join(args.argv),
    )
    for g in result["groups"]:
        print(aggregate.group_line(g))
    print(
        f"{result['cells']} cells: ran {result['ran']}, reused {result['reused']}, "
        f"failed {len(result['failed'])}; report: {args.out / 'study.md'}"
    )
    for failure in result["failed"]:
        print(f"failed: {failure['run']}: {failure['error']}")
    return 1 if result["failed"] else 0


def cmd_bench(args: argparse.Namespace) -> int:
    from acl_llm.learners.batch_replay import BatchReplay

    from .bench import QUICK, BenchConfig, format_table, rows_json, run_bench

    values: dict[str, Any] = dict(QUICK) if args.quick else {}
    for key in ("env", "steps", "runs", "batched_steps", "workers", "eval_envs", "eval_episodes"):
        if getattr(args, key) is not None:
            values[key] = getattr(args, key)
    if args.no_sb3:
        values["sb3"] = False
    config = BenchConfig.model_validate(values)
    load = os.getloadavg()
    rows = run_bench(config, progress=lambda what: log.info("measuring %s", what))
    print(format_table(rows))
    memory = BatchReplay(1, 1_000_000, 8).nbytes / 1e6
    print(f"\nreplay memory, 1M LunarLander transitions preallocated: {memory:.0f} MB")
    print(
        f"{os.cpu_count()} CPUs; load average before / after: {load[0]:.2f} / "
        f"{os.getloadavg()[0]:.2f}"
    )
    if args.json is not None:
        rundir.write_json(
            args.json,
            {
                **rows_json(rows, config),
                "replay_1m_mb": memory,
                "load_before": load[0],
                "load_after": os.getloadavg()[0],
            },
        )
    return 0


COMMANDS = {
    "compare": cmd_compare,
    "train": cmd_train,
    "evaluate": cmd_evaluate,
    "study": cmd_study,
    "resume": cmd_resume,
    "sweep": cmd_sweep,
    "bench": cmd_bench,
    "list": cmd_list,
    "probe": probe.cmd_probe,
    "study-files": studyfiles.cmd_study_files,
}


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=logging.WARNING if args.quiet else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if getattr(args, "threads", None):
        torch.set_num_threads(args.threads)
    started = time.perf_counter()
    with tensorboard.turned_off(getattr(args, "no_tensorboard", False)):
        code = run_command(args, lambda: COMMANDS[args.command](args))
    if code:
        return code
    log.info("%s finished in %.1f s", args.command, time.perf_counter() - started)
    return code


if __name__ == "__main__":
    sys.exit(main())
