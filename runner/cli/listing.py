"""``runner list``: the installed teachers, learners, env families and presets."""

from __future__ import annotations

import argparse
from typing import Any

from acl_llm.envs import FAMILIES
from acl_llm.runner.experiment.presets import PRESETS
from acl_llm.runner.experiment.registry import LEARNERS
from acl_llm.teachers import TEACHERS


def add_parsers(sub: Any) -> None:
    p = sub.add_parser("list", help="installed teachers, learners, env families and presets")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(run=cmd_list)


def _first_line(text: str | None) -> str:
    return (text or "").strip().split("\n", 1)[0].strip()


def listing() -> list[str]:
    """One line per installed teacher, learner, env family and preset."""
    lines = []
    for name in TEACHERS.names():
        cls = TEACHERS.get(name)
        lines.append(f"teacher  {name:<18} {cls.decides:<7} {_first_line(cls.__doc__)}")
    for name in LEARNERS.names():
        lines.append(f"learner  {name:<18} {_first_line(LEARNERS.get(name).__doc__)}")
    for name in FAMILIES.names():
        fam = FAMILIES.get(name)
        params = ", ".join(f"{s.name} {s.interval()}" for s in fam.space.specs)
        lines.append(f"env      {name:<18} {params}; solved at {fam.solved_return:g}")
    for name, values in PRESETS.items():
        env = values.get("env", "lunar-lander")
        lines.append(
            f"preset   {name:<18} {env}: P_feedback {values['steps_per_env']:,}, "
            f"N_envs {values['n_envs']}, T {values['total_steps']:,}"
        )
    return lines


def cmd_list(args: argparse.Namespace) -> int:
    print("\n".join(listing()))
    return 0
