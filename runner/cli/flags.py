"""The flags commands share, each defined once: run settings generated from `RunConfig`,
KEY=JSON option pairs, name lists, and the process flags."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acl_llm.envs import FAMILIES, Registry
from acl_llm.runner.experiment.config import RunConfig, UsageError
from acl_llm.runner.experiment.presets import PRESETS
from acl_llm.runner.experiment.registry import LEARNERS

#: `RunConfig` fields that are flags of every run command (``--steps-per-env`` ...),
#: their help texts the fields' descriptions.
RUN_FLAGS = (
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
)


def names(registry: Registry[Any]) -> str:
    """A registry's names, for help texts."""
    return ", ".join(registry.names())


def family_names() -> str:
    """The installed env families, for help texts."""
    return names(FAMILIES)


def add_run_flags(p: argparse.ArgumentParser) -> None:
    """``--preset``, ``--out``, ``--force``, the `RUN_FLAGS` and the learner's flags."""
    p.add_argument("--preset", default="paper-50k", help=f"one of {', '.join(PRESETS)}")
    p.add_argument("--out", type=Path, required=True, help="run directory to write")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    extra = {"env": f" ({family_names()})", "learner": f" ({names(LEARNERS)})"}
    for name in RUN_FLAGS:
        field = RunConfig.model_fields[name]
        kind = str if field.annotation is str else int
        p.add_argument(
            "--" + name.replace("_", "-"),
            type=kind,
            help=f"{field.description}{extra.get(name, '')}",
        )
    p.add_argument("--eval-every", type=int, help="T_eval: steps between evaluations")
    add_option_flag(p, "--learner-option", "a learner hyperparameter, e.g. learning_rate=0.0005")
    p.epilog = "Run settings left unset (--seed to --learner-option) take the --preset's values."
    add_process_flags(p)


def add_process_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bars, warnings only")
    p.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")


def add_option_flag(
    p: argparse.ArgumentParser | Any, flag: str, help: str, metavar: str = "KEY=JSON"
) -> None:
    """A repeatable ``KEY=JSON`` flag (``--teacher-option``, ``--baseline-option`` ...)."""
    p.add_argument(flag, action="append", default=[], metavar=metavar, help=f"{help} (repeatable)")


def options(pairs: Sequence[str], flag: str = "--teacher-option") -> dict[str, Any]:
    """``["k=1", "s=text"]`` -> ``{"k": 1, "s": "text"}`` (JSON where it parses)."""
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


def run_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The `RunConfig` values the run flags give (unset ones: None)."""
    values = {k: getattr(args, k) for k in RUN_FLAGS}
    if args.eval_every is not None:
        values["dqn"] = {"eval_every": args.eval_every}
    if args.learner_option:
        values["learner_options"] = options(args.learner_option, "--learner-option")
    return values


def name_list(text: str) -> tuple[str, ...]:
    """``"rules, dr"`` -> ``("rules", "dr")``."""
    return tuple(t.strip() for t in text.split(",") if t.strip())


def teacher_options(pairs: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``["alp-gmm.fit_every=100"]`` -> ``{"alp-gmm": {"fit_every": 100}}``."""
    per_teacher: dict[str, dict[str, Any]] = {}
    for pair in pairs:
        name, dot, rest = pair.partition(".")
        if not dot or not name:
            raise UsageError(f"--teacher-option {pair!r}: expected TEACHER.KEY=VALUE")
        per_teacher.setdefault(name, {}).update(options([rest]))
    return per_teacher


def vary(pairs: Sequence[str]) -> dict[str, list[Any]]:
    """``KEY=[1,2]`` (a JSON list) or ``KEY=1,2`` (each item JSON, else a string)."""
    out: dict[str, list[Any]] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise UsageError(f"--vary {pair!r}: expected KEY=V1,V2 or KEY=[JSON, ...]")
        whole = options([pair], "--vary")[key]
        out[key] = (
            whole
            if isinstance(whole, list)
            else [options([f"v={item}"], "--vary")["v"] for item in value.split(",")]
        )
    return out
