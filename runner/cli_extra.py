"""Pieces of the ``runner`` command kept out of cli.py: ``runner list`` and the
environment parameters of ``runner train`` (any family's, by name)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from acl_llm.envs import FAMILIES, Registry, get_family
from acl_llm.teachers import TEACHERS

from .config import PRESETS
from .errors import UsageError
from .guards import params_file
from .registry import LEARNERS

#: ``runner train`` flags kept from when LunarLander was the only family.
LUNAR_FLAGS = ("gravity", "wind_power", "turbulence_power")


def family_names() -> str:
    """The installed env families, for help texts."""
    return names(FAMILIES)


def names(registry: Registry[Any]) -> str:
    """A registry's names, for help texts."""
    return ", ".join(registry.names())


def add_train_params(p: argparse.ArgumentParser) -> None:
    """The environment flags of ``runner train``."""
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an environment parameter, e.g. force=0.002 (repeatable; unset "
        "ones take the family's defaults)",
    )
    p.add_argument("--params", type=Path, help="JSON file of environment parameters")
    for name in LUNAR_FLAGS:
        p.add_argument(
            "--" + name.replace("_", "-"),
            type=float,
            help=f"lunar-lander: same as --param {name}=VALUE",
        )


def fixed_params(args: argparse.Namespace, family_name: str) -> dict[str, Any]:
    """The family's defaults, then ``--params FILE``, the LunarLander flags and ``--param``."""
    family = get_family(family_name)
    values: dict[str, Any] = dict(family.default_params)
    if args.params is not None:
        values = params_file(args.params)
    for key in LUNAR_FLAGS:
        if getattr(args, key) is not None:
            values[key] = getattr(args, key)
    for pair in args.param:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise UsageError(f"--param {pair!r}: expected KEY=VALUE")
        try:
            values[key] = float(value)
        except ValueError:
            raise UsageError(f"--param {pair!r}: {value!r} is not a number") from None
    return family.params(values).as_dict()


def add_list(sub: Any) -> None:
    p = sub.add_parser("list", help="installed teachers, learners, env families and presets")
    p.add_argument("--quiet", action="store_true")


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
